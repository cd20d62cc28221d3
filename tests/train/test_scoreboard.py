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


def test_gaps_split_a_vision_cell_into_its_twins_cost_and_the_perception_excess(capsys):
    """Each vision cell above the band beside the same GNN with perfect state: the same
    column's twin, or the perfect-state row's only column (Table III's F); cells within the
    band, and rows without a twin, as the command prints them."""
    from vgai_train.scoreboard import gaps, gaps_markdown

    doc = {"table": "III", "cells": [
        _cell("grnn", 6, 1.5, 1.6), _cell("dagnn", 6, 1.7, 1.7), _cell("dagnn", 12, 1.2, 1.6),
        _cell("vis-grnn", 6, 2.5, 2.0),      # above; twin grnn 6: excess 1.0 against 0.4
        _cell("vis-grnn", 24, 3.1, 2.2),     # above; grnn has one column: that one
        _cell("vis-dagnn", 6, 2.0, 2.0),     # within: not a gap
        _cell("vis-dagnn", 24, 3.0, 2.0),    # above; dagnn has two columns, none at 24
        _cell("vgg-grnn", 6, 2.6, 2.0, comm="knn")]}  # no knn perfect-state row
    found = gaps([doc])
    assert [g.where for g in found] == ["vis-dagnn disk 24", "vis-grnn disk 24",
                                        "vgg-grnn knn 6", "vis-grnn disk 6"]
    by = {g.where: g for g in found}
    assert by["vis-grnn disk 6"].excess == (pytest.approx(1.0), pytest.approx(0.4))
    assert by["vis-grnn disk 24"].excess == (pytest.approx(1.6), pytest.approx(0.6))
    assert by["vis-dagnn disk 24"].excess is None and by["vgg-grnn knn 6"].excess is None
    md = gaps_markdown(found)
    assert "| III | vis-grnn disk 6 | 2.50 / 2.00 | 1.25 | 1.50 / 1.60 | 1.00 / 0.40 | 2.5× |" in md
    assert "4 vision cells above the band; 2 have a perfect-state twin, and in 2 of them" in md
    assert main(["scoreboard", "--gaps"]) == 0  # the shipped tables
    assert "perception excess" in capsys.readouterr().out
