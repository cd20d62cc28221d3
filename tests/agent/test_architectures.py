"""One registry entry per learned architecture (vgai_agent.architectures): a toy one registered
from a module of its own is a controller, a trainable arch and a table row, and flies."""

from __future__ import annotations

import dataclasses
import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

from vgai_agent.architectures import architecture, is_vision, learned_names
from vgai_agent.registry import known_controllers, make_controller
from vgai_agent.train_keys import TRAIN_KEYS
from vgai_train.checkpoint import untrained_checkpoint
from vgai_train.config import TrainConfig
from vgai_train.evaluate import evaluate
from vgai_world.core.config import FlockConfig

TOY = '''
from vgai_agent.architectures import Architecture, register_architecture

register_architecture(Architecture("toy-grnn", gnn="grnn", vision=False, label="Toy GRNN"))
'''


@pytest.fixture
def toy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    (tmp_path / "toy_arch.py").write_text(TOY)
    monkeypatch.syspath_prepend(str(tmp_path))
    from vgai_agent.architectures import unregister_architecture

    importlib.import_module("toy_arch")
    yield "toy-grnn"
    unregister_architecture("toy-grnn")
    sys.modules.pop("toy_arch", None)


def test_a_toy_architecture_runs_end_to_end_through_the_registry(toy: str, tmp_path: Path
                                                                 ) -> None:
    from vgai_train.experiments import learned_rows, row_name

    assert toy in learned_names() and toy in known_controllers()
    assert not is_vision(toy) and architecture(toy).gnn == "grnn"
    assert toy in learned_rows() and row_name(toy) == "Toy GRNN"  # its table row
    ckpt = untrained_checkpoint(toy, tmp_path / "ckpt")  # TrainConfig takes the new arch
    cfg = FlockConfig(n=4, steps=5)
    ctrl = make_controller(toy, cfg, checkpoint=ckpt)
    assert ctrl.arch == toy and not ctrl.needs_images
    (summary,) = evaluate(cfg, [ctrl], [0], progress=False)
    assert np.isfinite(summary.aggregate()["normalized_mean"])


def test_the_built_in_architectures_are_the_four_of_the_paper() -> None:
    assert learned_names()[:4] == ("dagnn", "grnn", "vis-dagnn", "vis-grnn")
    assert [is_vision(a) for a in learned_names()[:4]] == [False, False, True, True]
    assert not is_vision("local") and not is_vision("vis-grnn-disk")


def test_the_checkpoint_format_lists_exactly_the_training_config() -> None:
    assert {f.name for f in dataclasses.fields(TrainConfig)} == TRAIN_KEYS
