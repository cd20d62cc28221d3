"""The lying-drones study (``python -m bench lies``, issue 32) on a small flock: one episode per
(cell, seed) in the ``--log``, a rerun on that log runs nothing and prints the same table, and
``--from-log`` tabulates it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _lies(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench", "lies", "--controllers",
                           "local,grnn-disk", "--n", "8", "--seeds", "3:5", "--ks", "1",
                           "--lies", "toward,registers", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def _table(out: str) -> list[str]:
    return [line for line in out.splitlines() if line.startswith("|")]


def test_the_study_logs_every_episode_resumes_and_tabulates(tmp_path):
    log = tmp_path / "lies.jsonl"
    first = _lies("--workers", "2", "--log", str(log))
    assert first.returncode == 0, first.stderr[-3000:]
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    # local: honest, toward (none, plaus); grnn-disk: honest (none, trim, clip), toward (all
    # four), registers (all but plaus, which equals no defence): 13 cells x 2 seeds
    assert len(rows) == 26 and {r["seed"] for r in rows} == {3, 4}
    assert not [r for r in rows if r["lie"] == "registers" and r["defence"] == "plaus"]
    table = _table(first.stdout)
    registers = next(line for line in table if "| registers |" in line).split(" | ")
    assert registers[3] == registers[4]  # the check's cell is the no-defence cell
    again = _lies("--log", str(log))  # every episode logged: nothing runs, the same table
    assert again.returncode == 0 and _table(again.stdout) == table
    assert len(log.read_text().splitlines()) == 26
    assert _table(_lies("--from-log", str(log)).stdout) == table
