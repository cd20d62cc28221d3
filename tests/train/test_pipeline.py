"""The training pipeline for real at the ci preset: data, DAgger, train, resume, eval."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from vgai.cli import main
from vgai_agent.learned import LearnedController, load_checkpoint
from vgai_agent.models.policy import build_policy
from vgai_agent.registry import make_controller
from vgai_train import trainer
from vgai_train.config import TrainConfig, preset
from vgai_train.data import collect_episode, mixed_action, round_seeds
from vgai_train.evaluate import evaluate
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.dynamics import saturate
from vgai_world.core.expert import centralized_action
from vgai_world.render import renderer  # noqa: F401  (hard import: a broken renderer fails here)

SEEDS = list(range(1000, 1006))


class ConstantLearner:
    name, needs_images, decentralized = "const", False, True

    def reset(self, n: int) -> None:
        pass

    def act(self, step) -> np.ndarray:
        return np.full((len(step.positions), 2), 50.0)  # saturates to 30


def test_dagger_mixing_uses_beta():
    cfg = FlockConfig(n=6, steps=8, seed=1)
    ep = collect_episode(cfg, 5, ConstantLearner(), beta=0.33)
    for t in range(cfg.steps):
        ue = centralized_action(ep.positions[t], ep.velocities[t], cfg.rho, cfg.potential)
        np.testing.assert_allclose(ep.expert[t], saturate(ue), rtol=1e-6)  # label on visited
        np.testing.assert_allclose(ep.applied[t], 0.33 * saturate(ue) + 0.67 * 30.0, rtol=1e-9)
    np.testing.assert_allclose(mixed_action(np.array([90.0]), np.array([-3.0]), 0.25),
                               [0.25 * 30 - 0.75 * 3])
    expert = collect_episode(cfg, 5)
    np.testing.assert_allclose(expert.applied, expert.expert, rtol=1e-6)


def test_round_seeds_are_disjoint():
    seen = [s for r in range(4) for s in round_seeds(0, 15, 5, r)]
    assert seen == list(range(30))


def test_ci_run_writes_checkpoint(ci_run: Path):
    for f in ("model.pt", "config.json", "curve.csv", "curve.png", "summary.json",
              "phase0.pt", "phase1.pt"):
        assert (ci_run / f).is_file(), f
    meta = json.loads((ci_run / "config.json").read_text())
    assert meta["train"]["arch"] == "dagnn" and meta["flock"]["n"] == 8
    assert len(list((ci_run / "data").rglob("*.npz"))) == 6  # 4 expert + 2 DAgger
    rows = (ci_run / "curve.csv").read_text().splitlines()
    assert rows[0] == "phase,update,step,loss,wall_s" and len(rows) > 5


def test_eval_command_runs_the_checkpoint(ci_run: Path, capsys):
    """`vgai eval --json` reports the same per-seed costs as evaluating in-process, and the
    trained ci DAGNN beats doing nothing (the zero controller) on the same seeds."""
    rc = main(["eval", "--controller", "centralized,zero,dagnn", "--checkpoint", str(ci_run),
               "--n", "8", "--steps", "30", "--seeds", "1000:1006", "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)["controllers"]
    flock = FlockConfig(n=8, steps=30)
    (want,) = evaluate(flock, [make_controller("dagnn", flock, ci_run)], SEEDS, progress=False)
    assert [r["cost"] for r in doc["dagnn"]["per_seed"]] == pytest.approx(
        [r.cost for r in want.per_seed], rel=1e-12)
    assert doc["dagnn"]["aggregate"]["normalized_mean"] < doc["zero"]["aggregate"][
        "normalized_mean"] - 0.2


def test_learned_beats_untrained(ci_run: Path):
    flock = FlockConfig(n=8, steps=30)
    meta = json.loads((ci_run / "config.json").read_text())
    trained = make_controller("dagnn", flock, ci_run)
    torch.manual_seed(0)
    fresh = build_policy("dagnn", TrainConfig(**meta["train"]).model_dict())
    fresh.load_state_dict({k: v for k, v in trained.policy.state_dict().items()
                           if k == "frontend.scale"}, strict=False)
    untrained = LearnedController(fresh, "untrained", flock.gso)
    res = {s.name: s.aggregate()["normalized_mean"]
           for s in evaluate(flock, [trained, untrained], SEEDS, progress=False)}
    assert res["dagnn"] < res["untrained"]
    assert res["dagnn"] < 3.0


def _interrupted_then_resumed(monkeypatch, out: Path, flock, train, at: int,
                              render: dict | None = None) -> None:
    """Train into ``out``, Ctrl-C'd at the ``at``-th update (the trainer saves and raises), then
    the same call again, which resumes."""
    real = trainer.window_loss
    calls = {"n": 0}

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] == at:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(trainer, "window_loss", flaky)
    with pytest.raises(KeyboardInterrupt):
        trainer.train_run(out, flock, train, render=render)
    monkeypatch.setattr(trainer, "window_loss", real)
    trainer.train_run(out, flock, train, render=render)


def test_resume_after_interruption_gives_the_same_weights(ci_run: Path, tmp_path, monkeypatch):
    flock, train, _ = preset("ci", "dagnn")
    _interrupted_then_resumed(monkeypatch, tmp_path / "r", flock, train, at=190)  # mid phase 1
    a, _ = load_checkpoint(ci_run)
    b, _ = load_checkpoint(tmp_path / "r")
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(va, vb), k


def test_existing_dir_with_other_config_is_refused(ci_run: Path):
    flock, train, _ = preset("ci", "dagnn")
    with pytest.raises(ConfigError, match="different config"):
        trainer.train_run(ci_run, flock, TrainConfig(**{**train.to_dict(), "lr": 5e-4}))


def test_grnn_ci_trains(tmp_path):
    out = tmp_path / "grnn"
    assert main(["train", "--arch", "grnn", "--preset", "ci", "--out", str(out),
                 "--updates", "40", "--eval-seeds", "2"]) == 0
    phase0 = [float(r.split(",")[3]) for r in (out / "curve.csv").read_text().splitlines()[1:]
              if r.startswith("0,")]
    assert len(phase0) >= 2 and phase0[-1] < phase0[0]  # the imitation loss went down
    summary = json.loads((out / "summary.json").read_text())
    flock = FlockConfig.from_dict(json.loads((out / "config.json").read_text())["flock"])
    seeds = [r["seed"] for r in summary["eval"]["grnn"]["per_seed"]]
    (again,) = evaluate(flock, [make_controller("grnn", flock, out)], seeds, progress=False)
    assert [r["cost"] for r in summary["eval"]["grnn"]["per_seed"]] == pytest.approx(
        [r.cost for r in again.per_seed], rel=1e-12)


def test_vision_ci_pipeline_end_to_end(tmp_path):
    from vgai_train.checkpoint import make_images
    from vgai_train.data import load_episode

    out = tmp_path / "vis"
    assert main(["train", "--arch", "vis-dagnn", "--preset", "ci", "--out", str(out),
                 "--updates", "30", "--eval-seeds", "0", "--n-expert", "2", "--n-dagger", "1"]
                ) == 0
    ep = load_episode(next((out / "data" / "round1").glob("*.npz")))
    assert ep.images is not None and ep.images.shape[:2] == (30, 8)
    flock = FlockConfig(n=8, steps=30)
    ctrl = make_controller("vis-dagnn", flock, out)
    assert ctrl.needs_images and ctrl.render_config["width"] == 16
    res = evaluate(flock, [ctrl], [1000], image_source=lambda: make_images(ctrl, flock),
                   progress=False)
    assert np.isfinite(res[0].aggregate()["normalized_mean"])
    assert ep.images.std() > 1  # rendered strips, not a blank stand-in
    phase0 = [float(r.split(",")[3]) for r in (out / "curve.csv").read_text().splitlines()[1:]
              if r.startswith("0,")]
    assert phase0[-1] < phase0[0]  # the CNN + GNN learned something from the expert


def test_plot_command_writes_png(ci_run: Path, tmp_path):
    out = tmp_path / "fig8.png"
    assert main(["plot", "--controller", "local,dagnn", "--checkpoint", str(ci_run),
                 "--instants", "0,15,30", "--out", str(out)]) == 0
    assert out.stat().st_size > 1000


def test_early_windows_take_the_stated_fraction():
    from vgai_train.trainer import sample_windows

    gen = torch.Generator().manual_seed(0)
    _, uniform = sample_windows(gen, 4000, 3, 100, 8, 0.0)
    _, biased = sample_windows(gen, 4000, 3, 100, 8, 0.5)
    assert 0 <= int(biased.min()) and int(biased.max()) <= 92
    early_uniform = float((uniform < 8).float().mean())  # 8 of 93 starts
    early_biased = float((biased < 8).float().mean())  # 0.5 + 0.5 * 8 / 93
    assert abs(early_uniform - 8 / 93) < 0.02
    assert abs(early_biased - (0.5 + 0.5 * 8 / 93)) < 0.03


def test_init_cnn_copies_the_front_end_only(tmp_path):
    model = {"cnn": "dronet", "features": 5, "taps": 3, "mlp": [16], "hidden": 8, "c_taps": 1,
             "readout": [], "frames": 2, "feature_norm": True}
    torch.manual_seed(0)
    donor = build_policy("vis-grnn", model, (12, 32))
    torch.save(donor.state_dict(), tmp_path / "phase0.pt")
    torch.manual_seed(1)
    policy = build_policy("vis-dagnn", model, (12, 32))
    mlp_before = [p.clone() for p in policy.gnn.parameters()]
    trainer.load_frontend(policy, tmp_path / "phase0.pt")
    for a, b in zip(policy.frontend.parameters(), donor.frontend.parameters(), strict=True):
        assert torch.equal(a, b)
    assert torch.equal(policy.feature_norm.weight, donor.feature_norm.weight)
    assert all(torch.equal(a, b) for a, b in zip(policy.gnn.parameters(), mlp_before,
                                                 strict=True))
    other = build_policy("vis-dagnn", {**model, "frames": 3}, (12, 32))
    with pytest.raises(ConfigError, match="does not fit"):
        trainer.load_frontend(other, tmp_path / "phase0.pt")
    with pytest.raises(ConfigError, match="no such weights file"):
        trainer.load_frontend(policy, tmp_path / "missing.pt")


def test_training_rollouts_see_the_radio_impairments():
    """DAgger's data comes from rollouts of the run's FlockConfig, so --loss and --link-model
    reach the delivered graphs a model is trained on (the expert flies the same states: it is
    centralized, so only the stored graphs differ)."""
    cfg = FlockConfig(n=8, steps=30)
    clean = collect_episode(cfg, 3)
    lossy = collect_episode(cfg.replace(loss=0.5), 3)
    collided = collect_episode(cfg.replace(link_model={"medium": {"enabled": True, "slots": 8}}),
                               3)
    np.testing.assert_array_equal(clean.positions, lossy.positions)
    links = clean.adj[1:].sum()
    assert links > 100
    for ep in (lossy, collided):
        assert not (ep.adj & ~clean.adj).any()  # impairments only remove links
        assert 0.05 < ep.adj[1:].sum() / links < 0.9


def test_init_policy_fine_tunes_the_whole_policy_and_keeps_its_scales(ci_run: Path, tmp_path):
    flock, train, _ = preset("ci", "dagnn")
    donor = torch.load(ci_run / "model.pt", weights_only=True)
    ft = TrainConfig(**{**train.to_dict(), "init_policy": str(ci_run / "model.pt"),
                        "updates": 5, "dagger_updates": 5, "eval_seeds": 0, "seed": 7})
    trainer.train_run(tmp_path / "ft", flock.replace(loss=0.3), ft)
    tuned = torch.load(tmp_path / "ft" / "model.pt", weights_only=True)
    # the front end's scales are the donor's, not the new (lossy) data's
    assert torch.equal(tuned["frontend.scale"], donor["frontend.scale"].float())
    moved = [k for k in donor if k != "frontend.scale" and not torch.equal(tuned[k],
                                                                           donor[k].float())]
    assert moved  # it trained ...
    far = max(float((tuned[k] - donor[k].float()).abs().max()) for k in moved)
    assert far < 0.05  # ... from the donor's weights (10 updates at lr 1e-3 move them a little)
    cfg = json.loads((tmp_path / "ft" / "config.json").read_text())
    assert cfg["train"]["init_policy"] == str(ci_run / "model.pt")
    assert cfg["flock"]["loss"] == 0.3
    with pytest.raises(ConfigError, match="does not fit"):
        other = TrainConfig(**{**ft.to_dict(), "taps": 2})
        trainer.train_run(tmp_path / "bad", flock, other)
    with pytest.raises(ConfigError, match="no such weights file"):
        missing = TrainConfig(**{**ft.to_dict(), "init_policy": str(tmp_path / "nope.pt")})
        trainer.train_run(tmp_path / "bad2", flock, missing)


def test_lr_schedule_warms_up_decays_and_is_checked():
    flock, train, _ = preset("ci", "dagnn")
    cos = TrainConfig(**{**train.to_dict(), "lr_schedule": "cosine", "warmup": 9})
    lrs = [cos.lr_at(u, 150) for u in range(150)]
    assert lrs[0] == pytest.approx(train.lr * 0.1, rel=1e-3)  # first warm-up step
    assert max(lrs) == pytest.approx(lrs[9]) and lrs[9] < train.lr  # peak after warm-up
    assert all(b < a for a, b in zip(lrs[9:], lrs[10:], strict=False))  # then only down
    assert lrs[-1] < train.lr * 1e-3
    assert all(train.lr_at(u, 150) == train.lr for u in (0, 77, 149))  # constant: the paper
    for bad in ({"lr_schedule": "step"}, {"warmup": 150}, {"warmup": -1}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            TrainConfig(**{**train.to_dict(), **bad})


def _resume_check(tmp_path: Path, other: str) -> tuple[list[str], bool]:
    """(the tensors where the resumed run ``r`` differs from the uninterrupted run ``whole``,
    whether ``other``, the same run without the feature under test, differs from ``whole``)."""
    a, _ = load_checkpoint(tmp_path / "whole")
    b, _ = load_checkpoint(tmp_path / "r")
    c, _ = load_checkpoint(tmp_path / other)
    off = [k for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values(),
                                    strict=True) if not torch.equal(va, vb)]
    return off, any(not torch.equal(va, vc) for va, vc in
                    zip(a.state_dict().values(), c.state_dict().values(), strict=True))


def test_cosine_run_resumes_to_the_uninterrupted_weights(tmp_path, monkeypatch):
    """The schedule is a function of the update count, so an interrupted run resumes on the
    same rates; and it is in effect: the weights differ from the constant-rate run's."""
    flock, train, _ = preset("ci", "dagnn")
    train = TrainConfig(**{**train.to_dict(), "updates": 60, "lr_schedule": "cosine",
                           "warmup": 10, "eval_seeds": 0})
    trainer.train_run(tmp_path / "whole", flock, train)
    _interrupted_then_resumed(monkeypatch, tmp_path / "r", flock, train, at=30)  # in the decay
    trainer.train_run(tmp_path / "const", flock,
                      TrainConfig(**{**train.to_dict(), "lr_schedule": "constant", "warmup": 0}))
    off, differs = _resume_check(tmp_path, "const")
    assert off == [] and differs


def test_a_run_written_before_a_field_existed_resumes(ci_run: Path, tmp_path):
    """config.json of an older run lacks the newer train fields: it resumes under their
    defaults instead of being refused as a different config."""
    import shutil

    flock, train, _ = preset("ci", "dagnn")
    run = tmp_path / "old"
    shutil.copytree(ci_run, run)
    meta = json.loads((run / "config.json").read_text())
    for k in ("lr_schedule", "warmup"):
        meta["train"].pop(k)
    (run / "config.json").write_text(json.dumps(meta))
    trainer.train_run(run, flock, train)  # finished: nothing to train, and no refusal
    with pytest.raises(ConfigError, match="train.lr_schedule"):
        trainer.train_run(run, flock, TrainConfig(**{**train.to_dict(), "lr_schedule": "cosine"}))


def test_an_augmented_vision_run_resumes_to_the_uninterrupted_weights(tmp_path, monkeypatch):
    """Image augmentation (``vgai_train.augment``) draws from the trainer's generator: an
    interrupted run resumes to the same weights, and they differ from the clean run's (the
    augmentation is in effect)."""
    flock, train, render = preset("ci", "vis-grnn")
    base = {**train.to_dict(), "updates": 20, "eval_seeds": 0, "n_expert": 2, "n_dagger": 1,
            "log_every": 5}
    aug = TrainConfig(**{**base, "augment": "noise,blur,brightness"})
    trainer.train_run(tmp_path / "whole", flock, aug, render=render)
    _interrupted_then_resumed(monkeypatch, tmp_path / "r", flock, aug, at=12, render=render)
    trainer.train_run(tmp_path / "clean", flock, TrainConfig(**base), render=render)
    off, differs = _resume_check(tmp_path, "clean")
    assert off == [] and differs


def test_a_dataset_holds_each_episode_as_it_was_and_refuses_a_mismatched_one():
    """build_dataset writes the episodes into tensors allocated once: each episode's images,
    shift operators, labels and perfect-state features are those it was built from; an
    episode of another size is one clear error, not a broadcast."""
    from vgai_train.data import Episode, build_dataset
    from vgai_world.core.expert import relative_features
    from vgai_world.core.graph import shift_operator

    rng = np.random.default_rng(0)

    def episode(seed: int, n: int = 4, t: int = 3, h: int = 2) -> Episode:
        adj = rng.random((t, n, n)) < 0.5
        return Episode(rng.normal(size=(t + 1, n, 2)), rng.normal(size=(t + 1, n, 2)), adj,
                       rng.normal(size=(t, n, 2)).astype(np.float32), rng.normal(size=(t, n, 2)),
                       rng.integers(0, 255, (t, n, h, 5), dtype=np.uint8), seed, 0, 1.0)

    eps = {Path(f"ep{i}"): episode(i) for i in range(3)}
    data = build_dataset(list(eps), "mean", vision=True, loader=eps.__getitem__,
                         with_state=True)
    assert data.episodes == 3 and data.steps == 3 and data.obs.dtype == torch.uint8
    for i, ep in enumerate(eps.values()):
        assert torch.equal(data.obs[i], torch.from_numpy(ep.images))
        assert torch.equal(data.expert[i], torch.from_numpy(ep.expert))
        assert torch.allclose(data.gso[i], torch.from_numpy(
            np.stack([shift_operator(a, "mean") for a in ep.adj])).float())
        assert torch.allclose(data.state[i, 1], torch.from_numpy(
            relative_features(ep.positions[1], ep.velocities[1], ep.adj[1])).float())
    eps[Path("odd")] = episode(9, h=3)
    with pytest.raises(ValueError, match="odd: its obs has shape .* the same N, T and image"):
        build_dataset(list(eps), "mean", vision=True, loader=eps.__getitem__)
