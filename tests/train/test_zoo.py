"""The model zoo (checkpoints/<name>/): every shipped checkpoint loads by name, flies, and
reproduces the first seed of its card; names resolve with clear errors; a deployed vision
controller reads no ground truth."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vgai_agent import zoo
from vgai_agent.architectures import is_vision
from vgai_agent.registry import make_controller
from vgai_train.evaluate import evaluate
from vgai_train.ship import machine
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.controller import StepInput

SHIPPED = zoo.shipped()


def _card(name: str) -> dict:
    return json.loads((SHIPPED[name] / "card.json").read_text())


def _sources(ctrls, cfg):
    from vgai_train.checkpoint import make_images

    return {c.name: (lambda c=c: make_images(c, cfg)) for c in ctrls if c.needs_images}


def test_the_zoo_ships_checkpoints():
    assert SHIPPED, f"no shipped checkpoints in {zoo.zoo_dir()}"
    for name, path in SHIPPED.items():
        card = _card(name)
        # <arch>-<comm>, or a variant of it (e.g. grnn-disk-loss50, fine-tuned under loss)
        base = f"{card['arch']}-{card['comm']}"
        assert card["name"] == name and (name == base or name.startswith(base + "-"))
        assert (path / "model.pt").stat().st_size <= 10 * 2**20
        assert "train_command" in card and card["eval"]["normalized_cost"][name]


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_checkpoint_flies_by_name_at_small_n(name):
    """Fast: one seed, N = 12 (KNN needs N > K_NN = 10), 20 steps, the controller named by its
    zoo name only."""
    meta = zoo.read_config(SHIPPED[name])
    cfg = FlockConfig.from_dict({**meta["flock"], "n": 12, "steps": 20})
    ctrls = [make_controller("zero", cfg), make_controller(name, cfg)]
    assert ctrls[1].name == name
    zero, learned = evaluate(cfg, ctrls, [1000], sources=_sources(ctrls, cfg), progress=False)
    r = learned.per_seed[0]
    assert math.isfinite(r.cost) and r.cost < zero.per_seed[0].cost


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_card_first_seed_reproduces(name):
    """``vgai eval`` on the card's first seed gives the card's normalized cost (the whole table:
    bench/tools/check_cards.py)."""
    card = _card(name)
    seed = card["eval"]["seeds"][0]
    cfg = FlockConfig.from_dict(zoo.read_config(SHIPPED[name])["flock"])
    ctrls = [make_controller("centralized", cfg), make_controller(name, cfg)]
    _, learned = evaluate(cfg, ctrls, [seed], sources=_sources(ctrls, cfg), progress=False)
    want = card["eval"]["normalized_cost"][name]["per_seed"][0]
    # On the CPU model that wrote the card: to 1e-4 (evaluate pins torch to 1 thread, the count
    # the cards were computed with; tests/train/test_eval_cmd.py checks the pin itself). On
    # another CPU the fp32 convolutions round differently and a flock amplifies that: the
    # vision cards moved by 0.05-0.7 % on an AMD EPYC (the perfect-state ones < 1e-4), so 2 %
    # there, the tolerance `vgai ship` allows fp16 weights (1/30 of the seed-to-seed spread).
    same_cpu = card.get("machine", {}).get("cpu") == machine()["cpu"]
    assert learned.per_seed[0].normalized == pytest.approx(want, rel=1e-4 if same_cpu else 0.02)


def test_learned_name_without_checkpoint_uses_the_shipped_default():
    arch = next(iter({_card(n)["arch"] for n in SHIPPED}))
    comm = next(_card(n)["comm"] for n in SHIPPED if _card(n)["arch"] == arch)
    cfg = FlockConfig(n=6, steps=5, comm=comm)
    ctrl = make_controller(arch, cfg)
    assert ctrl.arch == arch
    assert zoo.default_checkpoint(arch, comm) == SHIPPED[f"{arch}-{comm}"]


def test_unknown_names_are_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="no shipped checkpoint of that name"):
        zoo.resolve("vis-grnn-mars")
    with pytest.raises(ConfigError, match="no checkpoint 'grnn-nowhere' is shipped"):
        zoo.default_checkpoint("grnn", "nowhere")
    name = next(iter(SHIPPED))
    with pytest.raises(ConfigError, match="is a shipped checkpoint already"):
        make_controller(name, FlockConfig(n=6), checkpoint=SHIPPED[name])
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(ConfigError, match="unreadable"):
        zoo.read_config(tmp_path)


def test_trained_differently_names_the_settings():
    meta = {"flock": {"n": 50, "steps": 100, "comm": "disk", "radius": 1.5},
            "render": {"width": 64, "height": 36, "gray": True}}
    assert zoo.trained_differently(meta, {"n": 50, "steps": 100, "comm": "disk",
                                          "radius": 1.5}) == []
    diffs = zoo.trained_differently(meta, {"n": 75, "steps": 100, "comm": "knn", "k_nn": 10},
                                    {"width": 128, "height": 36})
    assert diffs == ["n: trained 50, now 75", "comm: trained 'disk', now 'knn'",
                     "render.width: trained 64, now 128"]


VISION = sorted(n for n in SHIPPED if is_vision(_card(n)["arch"]))


@pytest.mark.skipif(not VISION, reason="no vision checkpoint shipped")
def test_deployed_vision_controller_takes_no_ground_truth():
    """Privileged training targets exist only in the trainer: the deployed controller's action
    depends on its camera strips and the delivered links only, not on positions/velocities."""
    name = VISION[0]
    cfg = FlockConfig.from_dict({**zoo.read_config(SHIPPED[name])["flock"], "n": 6})
    ctrl = make_controller(name, cfg)
    rng = np.random.default_rng(0)
    shape = tuple(zoo.read_config(SHIPPED[name])["image_shape"])
    images = rng.integers(0, 256, (6, *shape), dtype=np.uint8)
    adj = rng.random((6, 6)) < 0.5
    np.fill_diagonal(adj, False)
    out = []
    for pos, vel in ((rng.normal(size=(6, 2)), rng.normal(size=(6, 2))),
                     (np.full((6, 2), np.nan), np.full((6, 2), np.nan))):
        ctrl.reset(6)
        out.append([ctrl.act(StepInput(t, pos, vel, adj, images)) for t in range(3)])
    np.testing.assert_array_equal(np.array(out[0]), np.array(out[1]))
    assert np.isfinite(np.array(out[0])).all()


def test_zoo_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(zoo.ENV, str(tmp_path))
    assert zoo.zoo_dir() == tmp_path and zoo.shipped() == {}
    monkeypatch.delenv(zoo.ENV)
    assert zoo.zoo_dir() == Path(zoo.__file__).resolve().parents[1] / "checkpoints"


def test_default_swarm_flies_the_shipped_vision_controller_and_checks():
    """`vgai swarm` with no --controller flies the shipped vision controller with the best
    validation cost (the CNN + DAGNN, F = 12) over real Zenoh: the world renders for its
    checkpoint, the agents exchange features, and the in-process batched run of the same
    weights gives the same trajectory."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-m", "vgai", "swarm", "--n", "4", "--steps", "12",
                          "--hosts", "2", "--check", "--json"], cwd=root, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    doc = json.loads(out.stdout)
    assert doc["controller"] == "vis-dagnn"
    assert Path(doc["checkpoint"]).name == "vis-dagnn-disk-f12"
    c = doc["counters"]
    assert c["sent"] == 4 * 12 and c["late"] == c["absent"] == 0
    assert doc["max_position_diff"] == 0.0
