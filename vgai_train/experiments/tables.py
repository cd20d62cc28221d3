"""The paper's Tables II-IX as data: per table its swept parameter (what a column sets),
columns, link models, rows and the paper's numbers (``TABLES``). A new table is one
``Table(...)`` here, or ``register_table`` from a module of its own; the how-to, publishing
with ``scripts/splice_rows.py`` included, is docs/LEARNING.md "Adding a paper table"."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from vgai_agent.architectures import is_vision
from vgai_world.core.config import ConfigError
from vgai_world.core.topology import DISK, KNN

Sweep = Callable[[Any, str], tuple[dict[str, Any], dict[str, Any]]]
"""What a parameter table's column sets: (column value, row) -> (FlockConfig, TrainConfig)
overrides of that cell, on the paper preset."""


def flock_sweep(name: str, cast: Callable[[Any], Any] = float) -> Sweep:
    """A column that sets FlockConfig field ``name`` to its value (``cast``), in every row."""
    return lambda value, row: ({name: cast(value)}, {})


def _exchanges(value: Any, row: str) -> tuple[dict[str, Any], dict[str, Any]]:
    return {}, {"taps": int(value) + 1}  # K - 1 exchanges: K taps


def _features(value: Any, row: str) -> tuple[dict[str, Any], dict[str, Any]]:
    return {}, ({"features": int(value)} if is_vision(row) else {})  # perfect state: always 6


@dataclass(frozen=True)
class FrontEndRow:
    """An image table's row that is a vision architecture with another front-end than the
    default CNN (Table IX's VGG and detector rows): its cells train the row's recipe
    (``image_tables.recipe``) with ``cnn`` swapped in."""

    cnn: str
    """The front-end (``vgai_agent.models.cnn.CNN_REGISTRY``)."""
    arch: str
    """The vision architecture (``vgai_agent.architectures``) it is trained as."""
    label: str
    """Its name in the tables."""


@dataclass(frozen=True)
class Table:
    """One of the paper's tables: a swept parameter, its values, the link models it has and
    the paper's numbers (row -> one number per value, None where the paper has '---')."""

    name: str
    title: str
    param: str
    """Column label, as the paper writes it."""
    values: tuple[float | str, ...]
    comms: tuple[str, ...]
    rows: tuple[str, ...]
    paper: dict[str, dict[str, tuple[float | str | None, ...]]]
    """comm -> row -> the paper's normalized costs, one per value."""
    applies_to: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Row -> the values where the row exists (default: all); e.g. Table III's perfect-state
    rows only at F = 6."""
    note: str = ""
    eval_only: bool = False
    """The swept value is a test-time condition (Table VII's N'): learned cells are trained in
    the paper preset's config and only evaluated at the column's value."""
    render_param: str = ""
    """A RenderConfig field the columns set (Tables VIII 'degrade', IX 'env'): an
    image-condition table, run by ``vgai_train.experiments.image_tables``."""
    labels: dict[Any, str] = field(default_factory=dict)
    """Column value -> header (default: 'param = value')."""
    fixed: dict[str, str] = field(default_factory=dict)
    """Row -> the shipped checkpoint (``<name>-<comm>``) every column uses (Table VIII)."""
    sweep: Sweep | None = None
    """What a column sets (a parameter table; e.g. ``flock_sweep("v_init")``); None for an
    image-condition table, whose column is ``render_param``."""
    frontend_rows: dict[str, FrontEndRow] = field(default_factory=dict)
    """An image table's rows with a swapped front-end (Table IX's VGG and detector rows)."""

    def overrides(self, value: float, row: str) -> tuple[dict[str, Any], dict[str, Any]]:
        """(flock, train) overrides of a cell of column ``value``."""
        if self.sweep is not None:
            return self.sweep(value, row)
        if self.render_param:  # image tables: the column is a rendering condition
            return {}, {}
        raise ConfigError(f"table {self.name}: no parameter mapping (give it a sweep)")

    def has(self, row: str, value: float | str) -> bool:
        return value in self.applies_to.get(row, self.values)

    def render(self, value: float | str) -> dict[str, Any]:
        """RenderConfig overrides of column ``value`` ({} for a clean, plain column)."""
        if not self.render_param or value in ("none", "plain"):
            return {}
        return {self.render_param: value}

    def only(self, text: str) -> Table:
        """This table restricted to the columns a comma list names (``--columns``: '2',
        '1,2', 'mountain'), the paper's numbers with them; a ConfigError names the columns
        there are when one is not."""
        picked = []
        for s in (s.strip() for s in text.split(",") if s.strip()):
            match = [v for v in self.values if str(v) == s or (
                not isinstance(v, str) and _is_number(s) and float(v) == float(s))]
            if not match:
                raise ConfigError(f"--columns {text!r}: table {self.name} has no column {s!r}; "
                                  f"its columns are {', '.join(map(str, self.values))}")
            picked += [v for v in match if v not in picked]
        if not picked:
            raise ConfigError(f"--columns {text!r}: name at least one of "
                              f"{', '.join(map(str, self.values))}")
        keep = [j for j, v in enumerate(self.values) if v in picked]
        paper = {c: {r: tuple(nums[j] for j in keep) for r, nums in rows.items()}
                 for c, rows in self.paper.items()}
        return dataclasses.replace(self, values=tuple(self.values[j] for j in keep),
                                   paper=paper)

    def label(self, value: float | str) -> str:
        return self.labels.get(value) or (f"{self.param} = {value:g}"
                                          if isinstance(value, float | int) else str(value))


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _same(*xs: float) -> tuple[float, ...]:
    return tuple(xs)


_STATE_NOTE = ("The position-based and perfect-state rows see no images, so one score (the "
               "setting's default cell, evaluated without rendering) stands in every column.")

TABLES: dict[str, Table] = {t.name: t for t in (
    Table("II", "Number of communication exchanges K - 1 (F = 24, v_init = 3 m/s)", "K - 1",
          (1, 2, 3), (DISK, KNN), ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {DISK: {"local": _same(4.13, 4.13, 4.13), "dagnn": (2.14, 1.82, 1.70),
                  "grnn": (1.99, 1.79, 1.66), "vis-dagnn": (2.67, 2.46, 2.26),
                  "vis-grnn": (2.55, 2.33, 2.24)},
           KNN: {"local": _same(4.13, 4.13, 4.13), "dagnn": (2.15, 1.88, 1.61),
                 "grnn": (2.13, 1.78, 1.55), "vis-dagnn": (2.66, 2.40, 2.24),
                 "vis-grnn": (2.46, 2.33, 2.21)}},
          sweep=_exchanges,
          note="The paper gives one position-based cost, 4.13, for every K (its caption)."),
    Table("III", "Feature size F (K = 4)", "F", (6, 12, 24), (DISK, KNN),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {DISK: {"local": _same(3.97, 3.97, 3.97), "dagnn": (1.70, None, None),
                  "grnn": (1.66, None, None), "vis-dagnn": (2.37, 2.38, 2.26),
                  "vis-grnn": (2.31, 2.26, 2.24)},
           KNN: {"local": _same(3.97, 3.97, 3.97), "dagnn": (1.61, None, None),
                 "grnn": (1.55, None, None), "vis-dagnn": (2.29, 2.26, 2.24),
                 "vis-grnn": (2.23, 2.23, 2.21)}},
          applies_to={"dagnn": (6,), "grnn": (6,)}, sweep=_features,
          note="Perfect-state controllers always see the 6 exact features (the paper's F = 6 "
               "column); the position-based cost is the caption's 3.97."),
    Table("IV", "Maximum initial velocity v_init (m/s)", "v_init", (1.0, 2.0, 3.0),
          (DISK, KNN), ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {DISK: {"local": (3.36, 3.57, 4.32), "dagnn": (1.58, 1.63, 1.70),
                  "grnn": (1.55, 1.61, 1.66), "vis-dagnn": (1.97, 2.10, 2.26),
                  "vis-grnn": (1.98, 2.08, 2.24)},
           KNN: {"local": (3.36, 3.57, 4.32), "dagnn": (1.54, 1.61, 1.61),
                 "grnn": (1.48, 1.52, 1.55), "vis-dagnn": (1.88, 2.11, 2.24),
                 "vis-grnn": (1.86, 2.04, 2.21)}},
          sweep=flock_sweep("v_init"),
          note="Learned controllers are trained at the column's v_init."),
    Table("V", "Disk radius R (m)", "R", (1.0, 1.5, 2.0), (DISK,),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {DISK: {"local": (4.58, 3.93, 2.57), "dagnn": (1.95, 1.70, 1.59),
                  "grnn": (1.90, 1.61, 1.54), "vis-dagnn": (2.65, 2.26, 1.77),
                  "vis-grnn": (2.51, 2.24, 1.67)}}, sweep=flock_sweep("radius")),
    Table("VI", "Number of KNN neighbours K_NN", "K_NN", (7, 10, 15), (KNN,),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {KNN: {"local": (4.58, 3.93, 2.57), "dagnn": (1.82, 1.61, 1.49),
                 "grnn": (1.79, 1.55, 1.40), "vis-dagnn": (2.49, 2.24, 1.73),
                 "vis-grnn": (2.44, 2.21, 1.59)}},
          sweep=flock_sweep("k_nn", int),
          note="The paper's position-based row repeats Table V's numbers."),
    Table("VII", "Generalization to larger teams N' (trained at N = 50)", "N'", (50, 60, 75),
          (DISK,), ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {DISK: {"local": (None,) * 3, "dagnn": (None,) * 3, "grnn": (None,) * 3,
                  "vis-dagnn": (2.24, 2.28, 2.41), "vis-grnn": (2.26, 2.42, 2.66)}},
          eval_only=True, sweep=flock_sweep("n", int),
          note="The paper gives only the VGAI rows; every learned cell is the N = 50 one."),
    Table("VIII", "Visual degradation at test time (trained on clean images)", "input",
          ("none", "noise", "blur", "blur_scaled"), (DISK,),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {DISK: {"local": (None,) * 4, "dagnn": (None,) * 4, "grnn": (None,) * 4,
                  "vis-dagnn": (2.26, 2.36, 2.54, 2.54),
                  "vis-grnn": (2.24, 2.33, 2.61, 2.61)}},
          eval_only=True, render_param="degrade", fixed={"vis-dagnn": "vis-dagnn",
                                                          "vis-grnn": "vis-grnn"},
          labels={"none": "clean", "noise": "noise N(0, 100)", "blur": "blur 5 × 5 px",
                  "blur_scaled": "blur scaled to the view"},
          note="The shipped VGAI checkpoints (`vis-dagnn-disk`: privileged-feature recipe, "
               "`vis-grnn-disk`: the paper's), trained on clean images. The paper's blur is a "
               "5 × 5 box on 144 × 256 cameras; at our 36 × 64 the same box spans 4× more of "
               "the view, so `blur_scaled` (the box's standard deviation × 36 / 144) is the "
               "column comparable with the paper's, whose number is shown under both. "
               + _STATE_NOTE),
    Table("IX", "Front-end (DroNet, VGG, detector) × environment", "environment",
          ("plain", "mountain"), (DISK,),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn", "vgg-dagnn", "vgg-grnn",
           "det-dagnn", "det-grnn"),
          {DISK: {"local": _same(3.97, 3.97), "dagnn": (None, None), "grnn": (None, None),
                  "vis-dagnn": (2.26, "> 4"), "vis-grnn": (2.24, "> 4"),
                  "vgg-dagnn": (2.29, "> 4"), "vgg-grnn": (2.23, "> 4"),
                  "det-dagnn": (2.13, 2.89), "det-grnn": (2.07, 2.77)}},
          render_param="env", labels={"plain": "plain sky", "mountain": "mountain landscape"},
          frontend_rows={
              "vgg-dagnn": FrontEndRow("vgg", "vis-dagnn", "VGAI (VGG + DAGNN)"),
              "vgg-grnn": FrontEndRow("vgg", "vis-grnn", "VGAI (VGG + GRNN)"),
              "det-dagnn": FrontEndRow("detector", "vis-dagnn", "VGAI (detector + DAGNN)"),
              "det-grnn": FrontEndRow("detector", "vis-grnn", "VGAI (detector + GRNN)")},
          note="The CNN rows are DroNet, the default CNN. The paper gives '> 4' (no number) "
               "for DroNet and VGG in the mountains, and 3.97 for the position-based "
               "controller. A VGAI cell is trained in its column's environment "
               "(`--train-vision`); where only the shipped plain-trained DroNet checkpoint "
               "exists its mountain cell is that checkpoint tested in the mountains (a "
               "transfer, marked). The detector rows' front-end is the frozen "
               "detector of `checkpoints/detector/` (docs/RENDERING.md). " + _STATE_NOTE),
)}


def register_table(table: Table) -> None:
    """Add (or replace) a table; its name is then a ``vgai experiment`` (and
    ``scripts/splice_rows.py``) argument. Register before the command's parser is built."""
    TABLES[table.name] = table


def unregister_table(name: str) -> None:
    """Remove a table (a test's toy one)."""
    TABLES.pop(name, None)


def frontend_rows() -> dict[str, FrontEndRow]:
    """Every table's swapped-front-end rows, by row name (a row means one thing everywhere)."""
    return {row: fr for t in TABLES.values() for row, fr in t.frontend_rows.items()}


__all__ = ["TABLES", "FrontEndRow", "Sweep", "Table", "flock_sweep", "frontend_rows",
           "register_table", "unregister_table"]
