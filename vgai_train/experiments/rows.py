"""The tables' rows: their names, which of them are learned architectures, and whose CNN a
row's cell starts from."""

from __future__ import annotations

from vgai_agent.architectures import architecture, is_vision, learned_names
from vgai_train.experiments.tables import frontend_rows

REFERENCE_ROW = "local"
"""The position-based controller: the row every table has that needs no training."""


def learned_rows() -> tuple[str, ...]:
    """Rows that are learned architectures (``vgai_agent.architectures``): trained per cell."""
    return learned_names()


def row_names() -> dict[str, str]:
    """Row -> its name in the tables: the position-based one, every learned architecture (its
    entry's label), then the image tables' swapped front-ends (``Table.frontend_rows``: Table
    IX's; its DroNet rows are the vis-* rows, DroNet being the default CNN)."""
    learned = {name: architecture(name).label for name in learned_names()}
    swapped = {row: fr.label for row, fr in frontend_rows().items()}
    return {REFERENCE_ROW: "Position-based", **learned, **swapped}


def sees_images(row: str) -> bool:
    """True for a row whose controller sees camera strips: a vision architecture's, or one of
    Table IX's other front-ends."""
    return is_vision(row) or row in frontend_rows()


def row_name(row: str) -> str:
    """The name of ``row`` in the tables."""
    return row_names()[row]


CNN_FROM = {"vis-dagnn": "vis-grnn", "vgg-dagnn": "vgg-grnn"}
"""Row -> the row of the same column whose CNN (and feature norm) a cell starts from
(``init_cnn``), in Tables II-VI and IX (there the DroNet CNN + DAGNN's plain column is the
shipped privileged recipe, which learns from scratch, so Table IX warm-starts only where
``image_tables`` says). A CNN + DAGNN trained end to end from scratch never learns: its 4 x
1024 ReLU MLP dies in the first ~300 updates while the CNN has nothing to offer yet
(RESULTS.md, "why the first runs collapsed"); started from the CNN + GRNN's CNN it trains end
to end as the paper's does. The paper trains each from scratch; this warm start is our
deviation, named in the cell's config (``init_cnn``)."""



__all__ = ["CNN_FROM", "REFERENCE_ROW", "learned_rows", "row_name",
           "row_names", "sees_images"]
