"""One registry entry per front-end CNN (``register_cnn`` in vgai_agent/models/cnn.py): a toy one
registered from a module of its own is a ``--cnn``, trains through ``vgai train`` and flies in
an in-process vision rollout; a toy frozen one with fixed features gets the training config's
and the image tables' treatment of the detector from its entry alone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from vgai.cli import main
from vgai_agent.models.cnn import CNN_REGISTRY, DEFAULT_CNN, unregister_cnn
from vgai_agent.registry import make_controller
from vgai_train.checkpoint import make_images
from vgai_train.config import TrainConfig
from vgai_train.evaluate import evaluate
from vgai_world.core.config import ConfigError, FlockConfig

TOY = '''
import torch
from torch import nn

from vgai_agent.models.cnn import register_cnn, to_input


@register_cnn("toy-cnn")
class ToyCNN(nn.Module):
    """One strided convolution, pooled, one linear layer."""

    def __init__(self, image_shape, out_features=24, frames=1):
        super().__init__()
        self.frames = frames
        cin = frames * (1 if len(image_shape) == 2 else image_shape[2])
        self.conv = nn.Conv2d(cin, 4, 3, stride=2, padding=1)
        self.fc = nn.Linear(4, out_features)

    def forward(self, images):
        return self.fc(torch.relu(self.conv(to_input(images, self.frames))).mean(dim=(2, 3)))


@register_cnn("toy-frozen", trainable=False, features_per_frame=3)
class ToyFrozen(nn.Module):
    """Fixed features: each frame's mean, max and min pixel; nothing to learn."""

    def __init__(self, image_shape, out_features=3, frames=1):
        super().__init__()
        self.frames = frames

    def forward(self, images):
        x = images.float().reshape(len(images), self.frames, -1) / 255.0
        return torch.cat([x.mean(-1), x.amax(-1), x.amin(-1)], dim=1)
'''


@pytest.fixture
def toy(toy_module):
    toy_module("toy_cnn", TOY)
    yield "toy-cnn"
    for name in ("toy-cnn", "toy-frozen"):
        unregister_cnn(name)


def test_a_toy_cnn_trains_and_flies_end_to_end_through_the_registry(toy: str, tmp_path: Path
                                                                    ) -> None:
    assert CNN_REGISTRY[toy].trainable and CNN_REGISTRY[toy].features(5) is None
    out = tmp_path / "run"
    assert main(["train", "--arch", "vis-grnn", "--cnn", toy, "--preset", "ci", "--out",
                 str(out), "--n", "4", "--steps", "6", "--n-expert", "1", "--n-dagger", "1",
                 "--updates", "2", "--log-every", "1", "--eval-seeds", "0", "--threads", "1"]
                ) == 0
    meta = json.loads((out / "config.json").read_text())
    assert meta["train"]["cnn"] == toy and meta["train"]["rounds"] == 1
    flock = FlockConfig(n=4, steps=6)
    ctrl = make_controller("vis-grnn", flock, out)
    assert ctrl.needs_images and type(ctrl.policy.frontend).__name__ == "ToyCNN"
    # trained: two updates in each phase, and the expert phase moved the toy CNN's weights
    rows = [r.split(",") for r in (out / "curve.csv").read_text().splitlines()[1:]]
    assert [(int(r[0]), int(r[1])) for r in rows] == [(0, 1), (0, 2), (1, 1), (1, 2)]
    key = "frontend.conv.weight"
    phase0 = torch.load(out / "phase0.pt", map_location="cpu", weights_only=True)
    final = torch.load(out / "model.pt", map_location="cpu", weights_only=True)
    (k0,), (k1,) = ([k for k in d if k.endswith(key)] for d in (phase0, final))
    assert not torch.equal(phase0[k0], final[k1])  # the DAgger phase trained the CNN
    assert torch.equal(ctrl.policy.frontend.conv.weight.detach(), final[k1])
    (summary,) = evaluate(flock, [ctrl], [1000], image_source=lambda: make_images(ctrl, flock),
                          progress=False)
    assert np.isfinite(summary.aggregate()["normalized_mean"])


def test_a_frozen_front_end_is_checked_and_recipied_by_its_entry(toy: str) -> None:
    from vgai_train.experiments import TABLES, image_tables, row_name, sees_images
    from vgai_train.experiments.tables import FrontEndRow, Table

    entry = CNN_REGISTRY["toy-frozen"]
    assert not entry.trainable and entry.features(2) == 6
    assert TrainConfig(arch="vis-grnn", cnn="toy-frozen", features=6, frames=2).features == 6
    with pytest.raises(ConfigError, match="--features 6"):
        TrainConfig(arch="vis-grnn", cnn="toy-frozen", features=24, frames=2)
    with pytest.raises(ConfigError, match="frozen"):
        TrainConfig(arch="vis-grnn", cnn="toy-frozen", features=6, frames=2, center=True)
    TrainConfig(arch="vis-grnn", cnn=toy, features=24, frames=2, center=True)  # a learned one
    # an image table's row of the frozen front-end gets the detector rows' recipe from the
    # entry alone
    row = FrontEndRow("toy-frozen", "vis-grnn", "VGAI (toy frozen + GRNN)")
    table = Table("TOYIMG", "toy", "environment", ("plain",), ("disk",), ("toy-row",),
                  {"disk": {"toy-row": (None,)}}, render_param="env",
                  frontend_rows={"toy-row": row})
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(TABLES, table.name, table)
        assert row_name("toy-row") == row.label and sees_images("toy-row")
        _, train, _ = image_tables.recipe("toy-row", "disk", "plain", "paper")
        assert image_tables._cnn_from("toy-row") is None  # fixed features: no CNN warm start
    assert train.cnn == "toy-frozen" and train.arch == "vis-grnn"
    assert train.features == 3 * train.frames
    assert train.feature_norm and not (train.center or train.init_cnn or train.aux_state)


def test_the_default_front_end_is_the_training_configs() -> None:
    assert TrainConfig().cnn == DEFAULT_CNN and DEFAULT_CNN in CNN_REGISTRY
