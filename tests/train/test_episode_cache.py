"""The shared expert episode store (vgai_train.episode_cache, VGAI_EPISODE_CACHE): a second run
of the same column takes its expert episodes from the store, bit for bit the first run's files,
and renders only its own DAgger round; another config, or a DAgger round, is never served."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

from vgai_train import episode_cache
from vgai_train.data import episode_path
from vgai_world.core.config import FlockConfig

ROOT = Path(__file__).resolve().parents[2]


def _train(out: Path, store: Path | None, *extra: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop(episode_cache.ENV, None)
    if store is not None:
        env[episode_cache.ENV] = str(store)
    return subprocess.run([sys.executable, "-m", "vgai", "train", "--preset", "ci",
                           "--updates", "5", "--dagger-updates", "5", "--no-eval",
                           "--out", str(out), *extra],
                          cwd=ROOT, capture_output=True, text=True, timeout=900, env=env)


def test_a_second_training_seed_takes_the_expert_episodes_from_the_store(tmp_path):
    store = tmp_path / "store"
    first = _train(tmp_path / "a", store, "--arch", "vis-grnn", "--seed", "0")
    assert first.returncode == 0, first.stderr[-2000:]
    keys = [p.name for p in store.iterdir()]
    assert len(keys) == 1
    filed = sorted(p.name for p in (store / keys[0]).iterdir())
    mine = sorted(p.name for p in (tmp_path / "a" / "data" / "round0").iterdir())
    assert filed == mine and len(filed) == 4  # round 0 only: the DAgger round is the learner's
    a0 = tmp_path / "a" / "data" / "round0" / filed[0]
    assert os.stat(a0).st_ino == os.stat(store / keys[0] / filed[0]).st_ino  # linked, not copied

    second = _train(tmp_path / "b", store, "--arch", "vis-dagnn", "--seed", "1")
    assert second.returncode == 0, second.stderr[-2000:]
    assert "round 0: 4 expert episodes from the episode store" in second.stderr
    assert "round 0: collecting" not in second.stderr
    assert "round 1: collecting 2/2 episodes (DAgger" in second.stderr
    for name in filed:
        b = (tmp_path / "b" / "data" / "round0" / name).read_bytes()
        assert b == (tmp_path / "a" / "data" / "round0" / name).read_bytes()
    assert sorted(p.name for p in (store / keys[0]).iterdir()) == filed

    again = tmp_path / "again"  # a run from before the store: adopt files it under its key
    assert episode_cache.main(["adopt", str(tmp_path / "a"), "--root", str(again)]) == 0
    assert [p.name for p in again.iterdir()] == keys


def test_the_key_follows_what_an_expert_episode_depends_on():
    cfg = FlockConfig()
    render = {"width": 64, "height": 36, "env": "plain", "gray": True, "degrade": "none",
              "degrade_seed": 0}
    key = episode_cache.cache_key(cfg, render, True)
    assert key == episode_cache.cache_key(FlockConfig.from_dict(cfg.to_dict()), dict(render), True)
    assert key != episode_cache.cache_key(dataclasses.replace(cfg, v_init=2.0), render, True)
    assert key != episode_cache.cache_key(cfg, dict(render, width=128), True)
    assert key != episode_cache.cache_key(cfg, render, False)
    # without images the render fields do not matter: a perfect-state run shares across them
    assert (episode_cache.cache_key(cfg, render, False)
            == episode_cache.cache_key(cfg, None, False))


def test_a_dagger_round_and_an_unset_store_are_never_served(tmp_path, monkeypatch):
    from vgai_train import data

    monkeypatch.delenv(episode_cache.ENV, raising=False)
    assert data._shared_store(FlockConfig(), 0, None, None, False) is None
    monkeypatch.setenv(episode_cache.ENV, str(tmp_path))
    assert data._shared_store(FlockConfig(), 0, None, None, False) is not None
    assert data._shared_store(FlockConfig(), 1, None, None, False) is None
    assert data._shared_store(FlockConfig(), 0, None, None, True) is None  # images, no render
    # a file the store lacks is not invented, and a run's own file is never overwritten
    p = episode_path(tmp_path / "run", 0, 3)
    assert episode_cache.fetch(tmp_path, "k", [3], [p]) == 0 and not p.exists()
    p.parent.mkdir(parents=True)
    p.write_bytes(b"mine")
    (tmp_path / "k").mkdir()
    (tmp_path / "k" / "ep000003.npz").write_bytes(b"theirs")
    assert episode_cache.fetch(tmp_path, "k", [3], [p]) == 0 and p.read_bytes() == b"mine"
