"""bench/studies/radio_experiments.py at a tiny size: every sweep's rows, quantized variants on
the bus, resume, and --merge pooling disjoint seeds into the tables and the plot; rows as Ray
tasks (--workers) give the serial rows, and a resumed sweep on Ray computes only what is
missing."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("radio_experiments",
                                              ROOT / "bench" / "studies" / "radio_experiments.py")
rx = importlib.util.module_from_spec(spec)
sys.modules["radio_experiments"] = rx  # its dataclasses look their module up
spec.loader.exec_module(rx)

ARGS = ["--controllers", "local", "--n", "8", "--steps", "12", "--sweeps",
        "loss,delay,medium,dropout", "--levels", "loss=0,0.5", "--levels", "delay=1,3",
        "--levels", "medium=0,0.5", "--levels", "dropout=0.25", "--quant", "none,int8"]


def _rows(out: Path) -> dict[tuple, dict]:
    return {rx.row_key(r): r for r in json.loads((out / "results.json").read_text())["rows"]}


def test_sweeps_resume_and_merge(tmp_path):
    a, b, m = tmp_path / "a", tmp_path / "b", tmp_path / "m"
    assert rx.main([*ARGS, "--seeds", "0:2", "--out", str(a)]) == 0
    rows = _rows(a)
    # loss 2 + delay 2 + medium 2 x (none, int8) + dropout 1
    assert len(rows) == 9
    clean = rows[("loss", 0.0, "local", "none")]
    assert rows[("medium", 0.0, "local", "none")]["per_seed"] == clean["per_seed"]
    assert rows[("delay", 3.0, "local", "none")]["driver"] == "bus"
    q = rows[("medium", 0.5, "local", "int8")]
    assert q["driver"] == "bus" and q["bytes_per_agent_step"] == 4 + 6  # scale + 6 values
    assert rows[("medium", 0.5, "local", "none")]["bytes_per_agent_step"] == 48
    assert rows[("loss", 0.5, "local", "none")]["delivered_fraction"] < 0.7
    before = (a / "results.json").read_text()
    assert rx.main([*ARGS, "--seeds", "0:2", "--out", str(a)]) == 0  # resumes: nothing redone
    assert json.loads((a / "results.json").read_text()) == json.loads(before)
    assert rx.main([*ARGS, "--seeds", "2:3", "--out", str(b)]) == 0
    assert rx.main(["--merge", f"{a},{b}", "--out", str(m)]) == 0
    pooled = _rows(m)[("loss", 0.5, "local", "none")]
    parts = rows[("loss", 0.5, "local", "none")]["per_seed"] + \
        _rows(b)[("loss", 0.5, "local", "none")]["per_seed"]
    assert pooled["seeds"] == [0, 1, 2] and pooled["per_seed"] == parts
    assert pooled["normalized_mean"] == np.mean(parts)
    table = (m / "tables.md").read_text()
    assert "**medium**" in table and "local int8 (10 B)" in table and "3 seeds" in table
    img = cv2.imread(str(m / "radio_costs.png"))
    assert img is not None and img.shape[0] > 300 and (img < 200).any()


SMALL = ["--controllers", "local", "--n", "8", "--steps", "12", "--sweeps",
         "loss,medium,dropout", "--levels", "loss=0,0.5", "--levels", "medium=0,0.5",
         "--levels", "dropout=0,0.25", "--quant", "none,int8", "--seeds", "0:2"]


def _numbers(out: Path) -> list[dict]:
    """results.json's rows in file order, without their wall times."""
    return [{k: v for k, v in r.items() if k != "wall_s"}
            for r in json.loads((out / "results.json").read_text())["rows"]]


def test_rows_as_ray_tasks_are_the_serial_rows_and_a_resumed_sweep_skips_done_rows(
        tmp_path, caplog):
    import logging

    import pytest

    pytest.importorskip("ray", reason="Ray is not installed (the [cluster] extra)")
    s, p = tmp_path / "s", tmp_path / "p"
    assert rx.main([*SMALL, "--out", str(s)]) == 0
    assert rx.main([*SMALL, "--out", str(p), "--workers", "2"]) == 0
    # every number, in the serial order; medium=0 and dropout=0 reuse loss=0's clean run
    # there as the serial cache does, medium=0 int8 (the bus) is its own
    assert _numbers(p) == _numbers(s) and len(_numbers(s)) == 8
    assert (p / "tables.md").read_text() == (s / "tables.md").read_text()
    doc = json.loads((p / "results.json").read_text())
    gone = {("loss", 0.5, "local", "none"), ("medium", 0.5, "local", "int8")}
    doc["rows"] = [r for r in doc["rows"] if rx.row_key(r) not in gone]
    (p / "results.json").write_text(json.dumps(doc))
    with caplog.at_level(logging.INFO, logger="radio_experiments"):
        assert rx.main([*SMALL, "--out", str(p), "--workers", "2"]) == 0
    redone = [r.getMessage() for r in caplog.records if r.getMessage().startswith("[")]
    assert len(redone) == 2 and all(m.startswith(("[1/2]", "[2/2]")) for m in redone)
    assert sorted(map(str, _numbers(p))) == sorted(map(str, _numbers(s)))
