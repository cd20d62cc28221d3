"""Data-parallel training (vgai_train.ddp): `vgai train --ddp 2` runs two ranks under torchrun
with DistributedDataParallel (gloo on CPU) and, with the same global batch, follows the loss
curve of one process and ends at the same weights, up to the order of float sums."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--arch", "grnn", "--preset", "ci", "--updates", "40", "--log-every", "10", "--no-eval"]


def _train(out: Path, *extra: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "vgai", "train", *SMALL, "--out", str(out),
                           *extra], cwd=ROOT, capture_output=True, text=True, timeout=900,
                          env=env)


def _losses(out: Path) -> list[float]:
    with open(out / "curve.csv") as f:
        return [float(r["loss"]) for r in csv.DictReader(f)]


def test_two_ranks_follow_one_process(tmp_path):
    one, two = tmp_path / "p1", tmp_path / "p2"
    r1, r2 = _train(one), _train(two, "--ddp", "2")
    assert r1.returncode == 0, r1.stderr[-2000:]
    assert r2.returncode == 0, r2.stderr[-2000:]
    a, b = _losses(one), _losses(two)
    assert len(a) == len(b) == 8  # 2 phases x 40 updates, a row every 10
    assert b == pytest.approx(a, rel=1e-5)  # the global loss, logged by rank 0
    wa = torch.load(one / "model.pt", weights_only=True)
    wb = torch.load(two / "model.pt", weights_only=True)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.allclose(wa[k], wb[k], rtol=1e-4, atol=1e-6), k
    # rank 0 alone wrote: one config, one curve, one lock released
    assert (two / "config.json").is_file() and not (two / ".lock").exists()


def test_configs_without_an_exact_sharding_are_refused(tmp_path):
    r = _train(tmp_path / "odd", "--batch", "3", "--ddp", "2")
    assert r.returncode == 2 and "multiple of 2" in r.stderr and "Traceback" not in r.stderr
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "vgai", "train", "--arch", "dagnn", "--preset",
                        "ci", "--max-rows", "64", "--out", str(tmp_path / "d"), "--ddp", "2"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 2 and "--max-rows 0" in r.stderr and "Traceback" not in r.stderr
