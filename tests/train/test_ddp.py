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


def test_a_killed_rank_resumes_from_the_last_state(tmp_path):
    """Rank 1 is SIGKILLed after a saved state: torchrun stops the run; the same command
    resumes it from train_state.pt and ends on the uninterrupted run's curve."""
    import signal
    import time

    import psutil

    one, two = tmp_path / "p1", tmp_path / "p2"
    assert _train(one).returncode == 0
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "vgai", "train", *SMALL, "--out", str(two), "--ddp", "2"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    state = two / "train_state.pt"
    t_end = time.monotonic() + 300
    while not state.exists():  # the first saved state (update 10 of phase 0)
        assert proc.poll() is None, "the run ended before saving a state"
        assert time.monotonic() < t_end, "no train_state.pt within 300 s"
        time.sleep(0.1)  # poll a file with a deadline
    rank1 = [p for p in psutil.Process(proc.pid).children(recursive=True)
             if p.environ().get("RANK") == "1"]
    assert len(rank1) == 1
    rank1[0].send_signal(signal.SIGKILL)
    assert proc.wait(timeout=120) != 0  # torchrun reports the dead rank and stops
    assert not (two / "model.pt").exists()
    again = _train(two, "--ddp", "2")
    assert again.returncode == 0, again.stderr[-2000:]
    assert _losses(two) == pytest.approx(_losses(one), rel=1e-5)
