"""Training data on Ray (vgai_train.data.generate_round with a cluster, `vgai train --workers`):
the episodes, and so the trained weights, are the serial ones bit for bit, whatever order the
tasks complete in, and an episode whose worker dies mid-write is retried, not lost."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from vgai_train import data
from vgai_train.cluster import Cluster
from vgai_train.config import preset
from vgai_train.trainer import image_source, resolve_render

ROOT = Path(__file__).resolve().parents[2]
ray = pytest.importorskip("ray", reason="Ray is not installed (the [cluster] extra)")


def _vgai(*argv: str, timeout: float = 900) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("RAY_ADDRESS", None)  # the serial run must be serial
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def _assert_same_files(a: Path, b: Path) -> int:
    """Every episode file under ``a`` is under ``b`` with equal arrays, and nothing more;
    the number of files."""
    fa = sorted(p.relative_to(a) for p in a.rglob("*.npz"))
    assert fa == sorted(p.relative_to(b) for p in b.rglob("*.npz"))
    for f in fa:
        with np.load(a / f) as x, np.load(b / f) as y:
            assert x.files == y.files, f
            for k in x.files:
                assert np.array_equal(x[k], y[k]), (f, k)
    return len(fa)


def test_train_on_two_workers_gives_the_serial_data_and_weights(tmp_path):
    argv = ["train", "--arch", "vis-grnn", "--preset", "ci", "--updates", "20",
            "--dagger-updates", "20", "--no-eval"]
    serial = _vgai(*argv, "--out", str(tmp_path / "s"))
    assert serial.returncode == 0, serial.stderr[-2000:]
    parallel = _vgai(*argv, "--out", str(tmp_path / "p"), "--workers", "2")
    assert parallel.returncode == 0, parallel.stderr[-2000:]
    assert "round 1: collecting 2/2 episodes (DAgger" in parallel.stderr
    # the expert round and the DAgger round (rolled out by the learner whose weights went to
    # the workers through the object store): 4 + 2 episodes with their camera strips
    assert _assert_same_files(tmp_path / "s" / "data", tmp_path / "p" / "data") == 6
    a = torch.load(tmp_path / "s" / "model.pt", weights_only=True)
    b = torch.load(tmp_path / "p" / "model.pt", weights_only=True)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    again = _vgai(*argv, "--out", str(tmp_path / "p"), "--workers", "2")  # all on disk
    assert again.returncode == 0 and "collecting" not in again.stderr


DOOMED = 2


def _dies_mid_write(job: tuple[data.EpisodeSpec, int], policy: object) -> str:
    """``episode_task``, except that episode DOOMED's first attempt rolls out, starts its file
    and kills its worker process outright half-way through writing it."""
    spec, seed = job
    marker = Path(spec.data_dir) / "died"
    if seed == DOOMED and not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text("died once")

        def half_written(path: Path, ep: data.Episode) -> None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.with_suffix(f".{os.getpid()}.tmp.npz").write_bytes(b"PK\x03\x04 half")
            os._exit(1)

        data.save_episode = half_written  # in the worker that is about to die
    return data.episode_task(job, policy)


def test_episodes_come_back_in_any_order_and_a_killed_worker_is_retried(tmp_path,
                                                                         monkeypatch):
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers lack tests/
    flock, train, render = preset("ci", "vis-grnn")
    render = resolve_render(render)
    seeds = [0, 1, 2, 3]
    serial = data.generate_round(tmp_path / "s", flock, seeds, 0, None, 1.0,
                                 image_source(flock, render), keep_images=True)
    monkeypatch.setattr(data, "episode_task", _dies_mid_write)
    paths = data.generate_round(tmp_path / "p", flock, seeds[::-1], 0, None, 1.0, None,
                                keep_images=True, cluster=Cluster(workers=2), render=render,
                                threads=train.threads)
    assert (tmp_path / "p" / "died").exists()  # the worker did die, mid-file
    assert paths == [data.episode_path(tmp_path / "p", 0, s) for s in seeds[::-1]]
    assert [p.relative_to(tmp_path / "s") for p in serial] == \
        [p.relative_to(tmp_path / "p") for p in paths[::-1]]
    assert _assert_same_files(tmp_path / "s", tmp_path / "p") == 4  # no half file left
    assert data.load_episode(paths[0]).images.shape[:2] == (flock.steps, flock.n)
