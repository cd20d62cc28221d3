"""``scripts/splice_rows.py``: later cells replace or join a published table, nothing else."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _splice(tmp: Path, *new: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "scripts/splice_rows.py"), "IX",
                           *map(str, new), "--results", str(tmp / "RESULTS.md"),
                           "--docs", str(tmp / "docs")], capture_output=True, text=True)


def test_a_new_row_joins_the_published_table_and_its_results_block(tmp_path):
    docs = tmp_path / "docs" / "paper"
    docs.mkdir(parents=True)
    shutil.copy(ROOT / "docs/experiments/paper/table-IX.json", docs)
    pub = json.loads((docs / "table-IX.json").read_text())
    pub["cells"] = [c for c in pub["cells"] if c["row"] != "local"]
    (docs / "table-IX.json").write_text(json.dumps(pub))
    heading = "#### Table IX: Front-end (DroNet, VGG, detector) × environment — setting `paper`"
    (tmp_path / "RESULTS.md").write_text(f"intro\n\n{heading}\n\nold block\n\n**Table IX.** kept\n")
    ours = {"normalized_mean": 4.5, "normalized_std": 0.25}
    new = tmp_path / "new.json"
    local = [{"row": "local", "comm": "disk", "value": v, "ours": ours, "paper": 3.97,
              "source": "no training"} for v in ("plain", "mountain")]
    new.write_text(json.dumps({"table": "IX", "dynamics": "paper", "seeds": pub["seeds"],
                               "cells": local}))

    got = _splice(tmp_path, new)
    assert got.returncode == 0, got.stderr
    cells = json.loads((docs / "table-IX.json").read_text())["cells"]
    for env in ("plain", "mountain"):  # in the table's row order, each column
        assert [c["row"] for c in cells if c["value"] == env][0] == "local"
    assert len(cells) == len(pub["cells"]) + 2
    results = (tmp_path / "RESULTS.md").read_text()
    assert "| Position-based | 4.50 ± 0.25 (3.97) | 4.50 ± 0.25 (3.97) | none |" in results
    assert results.startswith("intro\n") and results.endswith("**Table IX.** kept\n")

    new.write_text(json.dumps({"table": "IX", "dynamics": "paper", "seeds": pub["seeds"],
                               "cells": [{"row": "local", "comm": "knn", "value": "plain",
                                          "ours": ours}]}))
    before = (docs / "table-IX.json").read_text()
    got = _splice(tmp_path, new)
    assert got.returncode != 0 and "no cell local/knn/plain" in got.stderr
    assert (docs / "table-IX.json").read_text() == before


def test_repointing_a_table_moves_only_byte_identical_runs_to_their_shipped_cells(tmp_path):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from repoint_tables import repoint
    finally:
        sys.path.pop(0)
    for run, data in (("same", b"weights"), ("changed", b"trained on")):
        (tmp_path / "runs/experiments/paper" / run).mkdir(parents=True)
        (tmp_path / "runs/experiments/paper" / run / "model.pt").write_bytes(data)
        (tmp_path / "checkpoints/experiments/paper" / run).mkdir(parents=True)
    (tmp_path / "checkpoints/experiments/paper/same/model.pt").write_bytes(b"weights")
    (tmp_path / "checkpoints/experiments/paper/changed/model.pt").write_bytes(b"retrained")
    doc = {"dynamics": "paper", "cells": [
        {"row": "vis-grnn", "comm": "disk", "value": 3,
         "checkpoint": "runs/experiments/paper/same",
         "cnn_from": "runs/experiments/paper/changed/model.pt",
         "per_seed": [{"seed": 1, "checkpoint": "runs/experiments/paper/gone"},
                      {"seed": 0, "checkpoint": "runs/experiments/paper/same"}]}]}
    changed, left = repoint(doc, tmp_path)
    cell = doc["cells"][0]
    assert cell["checkpoint"] == "checkpoints/experiments/paper/same"
    assert cell["per_seed"][1]["checkpoint"] == "checkpoints/experiments/paper/same"
    assert cell["cnn_from"] == "runs/experiments/paper/changed/model.pt"  # other bytes
    assert cell["per_seed"][0]["checkpoint"] == "runs/experiments/paper/gone"  # unverifiable
    assert len(changed) == 2 and len(left) == 2
