"""``vgai scoreboard``: the bands, what counts, and the command on tables' JSON files."""

from __future__ import annotations

import json

import pytest

from vgai.cli import main
from vgai_train.experiments import sees_images
from vgai_train.scoreboard import count, load, to_markdown
from vgai_world.core.config import ConfigError


def _cell(row, value, ours, paper, seeds=1, comm="disk"):
    agg = None if ours is None else {"normalized_mean": ours, "train_seeds": seeds}
    return {"row": row, "comm": comm, "value": value, "ours": agg, "paper": paper}


DOC = {"table": "II", "cells": [
    _cell("local", 1, 18.0, 4.13),                # left out: no learning
    _cell("vis-grnn", 1, 2.0, 2.55),              # below
    _cell("vis-grnn", 2, 2.33, 2.33, seeds=3),    # within (equal counts as within)
    _cell("vis-grnn", 3, 2.24 * 1.15, 2.24),      # within, at the bar
    _cell("vis-dagnn", 1, 3.4, 2.67),             # above
    _cell("vgg-dagnn", 1, 9.0, "> 4"),            # a bound, not a number: left out
    _cell("vis-dagnn", 2, None, 2.46),            # not scored: left out
    _cell("dagnn", 1, 1.5, 2.14)]}                # perfect state, below


def test_bands_kinds_and_what_is_left_out():
    ix = {"table": "IX", "cells": [_cell("det-grnn", "plain", 20, 2.0)]}
    vision, det = count([DOC, ix])[:2]
    assert (vision.table, vision.kind, vision.below, vision.within, vision.above) == (
        "II", "vision", 1, 2, 1)
    assert sorted(vision.seeds) == [1, 1, 1, 3]
    assert vision.worst == (pytest.approx(3.4 / 2.67), "vis-dagnn disk 1")
    lines = count([DOC])
    assert [(ln.kind, ln.cells) for ln in lines] == [("vision", 4), ("state", 1)]
    assert (det.table, det.kind, det.above) == ("IX", "vision", 1)  # a detector row sees images
    md = to_markdown(count([DOC]))
    assert "| II | VGAI | 4 | 1 | 2 | 1 | 1–3 (1 cells > 1) |" in md
    assert "| **all** | perfect state | 1 | 1 | 0 | 0 | 1 |" in md


def test_the_command_reads_a_folder_and_refuses_one_without_tables(tmp_path, capsys):
    (tmp_path / "table-II.json").write_text(json.dumps(DOC))
    assert main(["scoreboard", "--dir", str(tmp_path)]) == 0
    assert "| II | VGAI | 4 | 1 | 2 | 1 |" in capsys.readouterr().out
    assert main(["scoreboard", "--dir", str(tmp_path / "none")]) == 2
    assert "no table-<T>.json" in capsys.readouterr().err
    (tmp_path / "table-III.json").write_text("{trunc")
    with pytest.raises(ConfigError, match="table-III.json: not a table's JSON"):
        load(tmp_path)


def test_the_shipped_tables_count_every_vision_cell_with_a_paper_number():
    """docs/experiments/paper as shipped: each table's count equals its cells that have both
    numbers (so a change to the JSON layout cannot silently empty the board)."""
    from pathlib import Path

    docs = load(Path("docs/experiments/paper"))
    want = sum(1 for d in docs for c in d["cells"]
               if sees_images(c["row"]) and c["ours"]
               and isinstance(c["paper"], int | float))
    got = sum(ln.cells for ln in count(docs) if ln.kind == "vision")
    assert got == want > 50
