"""A paper table is one entry (``Table(...)`` with its ``sweep``, ``register_table`` from any
module): a toy one registered from a module of its own is a ``vgai experiment`` argument, is
listed by ``--dry-run``, is filled in for real (a perfect-state cell trained at a tiny budget,
the position-based one scored) and is published by ``scripts/splice_rows.py``."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

from vgai.cli import main

TOY = '''
from vgai_train.experiments.tables import Table, register_table


def _team(value, row):
    """The column is the team size N; the training run is cut to one expert and one DAgger
    trajectory of 8 steps and a small MLP, so the toy trains in seconds."""
    return ({"n": int(value), "steps": 8},
            {"n_expert": 1, "n_dagger": 1, "mlp": (16,)} if row != "local" else {})


register_table(Table("TOY", "Toy: team size N", "N", (4,), ("disk",), ("local", "dagnn"),
                     {"disk": {"local": (None,), "dagnn": (2.5,)}}, sweep=_team,
                     note="A toy table of the tests."))
'''

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def toy(toy_module):
    from vgai_train.experiments.tables import unregister_table

    toy_module("toy_table", TOY)
    yield "TOY"
    unregister_table("TOY")


def _splice(monkeypatch: pytest.MonkeyPatch, argv: list[str]) -> int:
    spec = importlib.util.spec_from_file_location("splice_rows", ROOT / "scripts" /
                                                  "splice_rows.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(sys, "argv", ["splice_rows.py", *argv])
    return module.main()


def test_a_toy_table_runs_end_to_end_through_the_registry(toy: str, tmp_path: Path, capsys,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    out = tmp_path / "experiments"
    common = ["experiment", toy, "--budget", "2", "--seeds", "1000:1002", "--out", str(out)]
    assert main([*common, "--dry-run"]) == 0
    dry = capsys.readouterr().out
    assert "Table TOY: Toy: team size N" in dry and "would train" in dry
    assert not out.exists()  # a dry run writes nothing

    assert main(common) == 0
    capsys.readouterr()
    doc = json.loads((out / "paper" / "table-TOY.json").read_text())
    cells = {c["row"]: c for c in doc["cells"]}
    assert set(cells) == {"local", "dagnn"} and doc["param"] == "N"
    assert cells["local"]["source"] == "no training"
    assert cells["dagnn"]["source"].startswith("trained") and cells["dagnn"]["budget"] == 2
    run = Path(cells["dagnn"]["checkpoint"])
    assert out in run.parents  # trained under --out (tmp_path), never runs/experiments
    trained = json.loads((run / "config.json").read_text())
    assert trained["flock"]["n"] == 4 and trained["flock"]["steps"] == 8
    assert trained["train"]["n_expert"] == 1 and trained["train"]["updates"] == 2
    for c in cells.values():
        assert math.isfinite(c["ours"]["normalized_mean"])

    # publishing: splice a later call's cells into the published copy and RESULTS.md's block
    docs = tmp_path / "docs"
    (docs / "paper").mkdir(parents=True)
    (docs / "paper" / "table-TOY.json").write_text(json.dumps(doc))
    md = (out / "paper" / "table-TOY.md").read_text()
    results = tmp_path / "RESULTS.md"
    results.write_text("# Results\n\n#" + md + "\n#### Table X: the next one\n")
    stale = {**doc, "cells": [{**c, "ours": {**c["ours"], "normalized_mean": 9.99}}
                              if c["row"] == "local" else c for c in doc["cells"]]}
    (docs / "paper" / "table-TOY.json").write_text(json.dumps(stale))
    results.write_text(results.read_text().replace(
        f"{cells['local']['ours']['normalized_mean']:.2f}", "9.99", 1))
    assert "9.99" in results.read_text()
    assert main([*common, "--rows", "local"]) == 0  # re-score one row: the eval cache's
    assert _splice(monkeypatch, [toy, str(out / "paper" / "table-TOY.json"), "--docs",
                                 str(docs), "--results", str(results)]) == 0
    spliced = json.loads((docs / "paper" / "table-TOY.json").read_text())
    got = {c["row"]: c["ours"]["normalized_mean"] for c in spliced["cells"]}
    assert got == {r: c["ours"]["normalized_mean"] for r, c in cells.items()}
    text = results.read_text()
    assert "9.99" not in text and text.endswith("#### Table X: the next one\n")

    # a later call scored on other seeds is refused, and the published copy is left as it was
    other = tmp_path / "other-seeds.json"
    other.write_text(json.dumps({**doc, "seeds": [1000]}))
    with pytest.raises(SystemExit, match="scored other seeds"):
        _splice(monkeypatch, [toy, str(other), "--docs", str(docs), "--results", str(results)])
    assert json.loads((docs / "paper" / "table-TOY.json").read_text()) == spliced
    assert results.read_text() == text
