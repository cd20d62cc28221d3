"""Named training recipes of the vision cells (``vgai experiment --recipe``).

A recipe is a set of TrainConfig overrides applied to every VGAI cell a table trains, on top
of the paper preset and the column's value. The perfect-state rows already match the paper
with its recipe, so recipes leave them alone. A cell trained under a recipe other than
``paper`` has the recipe's name in its run folder (``experiments.cell_key``), so the runs of
two recipes sit side by side and a table can be written for either.

Which recipe each table uses, and the measurements behind the choice: docs/LEARNING.md,
"Recipes".
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vgai_train.config import TrainConfig
from vgai_world.core.config import ConfigError


@dataclass(frozen=True)
class Recipe:
    name: str
    summary: str
    train: dict[str, Any] = field(default_factory=dict)
    """TrainConfig overrides of a vision cell."""
    frontend: str = ""
    """A shared front-end, ``<zoo>/frontends/<frontend>/`` (a vision run's config.json and
    model.pt): every vision cell whose CNN it fits starts its CNN and feature norm from it
    (``init_cnn``), in place of its column's CNN + GRNN cell. Empty: no shared front-end."""
    curriculum: tuple[float, ...] = ()
    """Stages of a curriculum over v_init (m/s), easiest first: a vision cell whose v_init is
    above the lowest stage starts its whole policy (``init_policy``) from the same cell
    trained at the highest stage below its v_init, that one from the stage below, and so on
    (``CellRuns.curriculum_start``); the lowest stage is ``curriculum_base``'s cell. Empty: no
    curriculum."""
    curriculum_base: str = ""
    """The recipe whose cell is the curriculum's lowest stage (its run is shared with that
    recipe's tables rather than trained again)."""

    def frontend_for(self, train: TrainConfig, render: dict[str, Any]) -> Path | None:
        """The shared front-end's weights file when this recipe has one and it fits a cell
        trained with ``train`` on images ``render``; else None (the cell then starts as the
        paper recipe's does)."""
        if not self.frontend or not train.vision:
            return None
        folder = frontend_dir(self.frontend)
        meta = json.loads((folder / "config.json").read_text())
        theirs, r = meta["train"], meta.get("render") or {}
        same = all(theirs.get(k) == getattr(train, k)
                   for k in ("cnn", "features", "frames", "feature_norm", "center"))
        same = same and all(r.get(k) == render.get(k) for k in ("width", "height", "gray"))
        return folder / "model.pt" if same else None

    def apply(self, train: TrainConfig) -> TrainConfig:
        """``train`` under this recipe (unchanged for a perfect-state cell)."""
        if not train.vision or not self.train:
            return train
        return dataclasses.replace(train, **self.train)


RECIPES: dict[str, Recipe] = {r.name: r for r in (
    Recipe("paper", "the paper's: end-to-end L1 imitation with Adam at a constant 1e-3, 15 "
                    "expert + 5 DAgger episodes (beta = 0.33); a CNN + DAGNN starts its CNN "
                    "from its column's CNN + GRNN cell (experiments.CNN_FROM)"),
    Recipe("cosine", "the paper's, with the learning rate of each phase warmed up over 50 "
                     "updates and decayed to 0 by a cosine (TrainConfig.lr_schedule), so a "
                     "phase ends in a settled minimum rather than wherever its last noisy "
                     "updates left the weights",
           {"lr_schedule": "cosine", "warmup": 50}),
    Recipe("pretrained", "the cosine recipe, with every vision cell whose CNN fits (DroNet, "
                         "F = 24, 5 frames, 36 x 64 gray) starting its CNN from one shared "
                         "front-end, pretrained once and long (frontends/dronet-f24: a CNN + "
                         "GRNN of the default column, 2000 + 1000 + 1000 updates over 2 DAgger "
                         "rounds), instead of from its column's 500 + 500 CNN + GRNN cell",
           {"lr_schedule": "cosine", "warmup": 50}, frontend="dronet-f24"),
    Recipe("pretrained-dagger", "the pretrained recipe with three DAgger rounds instead of "
                                "one (5 episodes each at beta = 0.33, each followed by its own "
                                "phase of updates): the states a learner drifts into at high "
                                "v_init are where one round leaves the data thin",
           {"lr_schedule": "cosine", "warmup": 50, "rounds": 3}, frontend="dronet-f24"),
    Recipe("pretrained-augment", "the pretrained recipe with image augmentation in training "
                                 "(noise, blur and brightness, each on half the (window, "
                                 "drone) views, vgai_train.augment): a controller that "
                                 "meets Table VIII's degradations at test time has seen "
                                 "their like",
           {"lr_schedule": "cosine", "warmup": 50, "augment": "noise,blur,brightness",
            "augment_p": 0.5}, frontend="dronet-f24"),
    Recipe("pretrained-data", "the pretrained recipe on four times the paper's episodes: 60 "
                              "expert + 20 DAgger (beta = 0.33) instead of 15 + 5, at the same "
                              "updates: the shipped CNN + GRNN scores 2.35 from its own "
                              "training episodes' initial states and 3.13 on validation, so it "
                              "fits the 15 draws it saw better than it generalises",
           {"lr_schedule": "cosine", "warmup": 50, "n_expert": 60, "n_dagger": 20},
           frontend="dronet-f24"),
    Recipe("pretrained-data-augment", "the two levers together: pretrained-data's 60 + 20 "
                                      "episodes with pretrained-augment's augmentation (more "
                                      "clean episodes alone leave the noise row where it was)",
           {"lr_schedule": "cosine", "warmup": 50, "n_expert": 60, "n_dagger": 20,
            "augment": "noise,blur,brightness", "augment_p": 0.5}, frontend="dronet-f24"),
    Recipe("pretrained-data-augment-noise", "pretrained-data-augment with the training noise's "
                                            "sigma drawn up to 20 grey levels instead of 14, "
                                            "so the test's sigma = 10 is the median noisy view "
                                            "rather than its top two sevenths: at 14 the noise "
                                            "row stays 0.20 above the clean one",
           {"lr_schedule": "cosine", "warmup": 50, "n_expert": 60, "n_dagger": 20,
            "augment": "noise,blur,brightness", "augment_p": 0.5, "augment_noise": 20.0},
           frontend="dronet-f24"),
    Recipe("pretrained-curriculum", "the pretrained recipe as a curriculum over v_init: the "
                                    "v_init = 1 cell is the pretrained recipe's (which meets "
                                    "the paper), the v_init = 2 cell starts its whole policy "
                                    "from it, and a v_init = 3 cell from that one; each trains "
                                    "its own 500 + 500 cosine updates at its own v_init",
           {"lr_schedule": "cosine", "warmup": 50}, frontend="dronet-f24",
           # Table IV's columns: v_init = 1 is the cell the pretrained recipe already brings
           # within the paper's number, so the harder speeds start from what it learned
           curriculum=(1.0, 2.0), curriculum_base="pretrained"),
)}
"""Recipe name -> recipe; ``paper`` is the default."""
FRONTENDS = "frontends"
"""Subfolder of the zoo (``checkpoints/``) holding the shared front-ends."""


def frontend_dir(name: str) -> Path:
    """``<zoo>/frontends/<name>/``, the first zoo folder that has it."""
    from vgai_agent import zoo

    for root in zoo.zoo_dirs():
        folder = root / FRONTENDS / name
        if (folder / "model.pt").is_file() and (folder / "config.json").is_file():
            return folder
    raise ConfigError(f"front-end {name!r}: no {FRONTENDS}/{name}/ with model.pt and "
                      f"config.json in {[str(d) for d in zoo.zoo_dirs()]}; its README in "
                      f"checkpoints/{FRONTENDS}/ gives the command that trains it")


def get_recipe(name: str) -> Recipe:
    if name not in RECIPES:
        raise ConfigError(f"recipe {name!r}: use one of {', '.join(RECIPES)}")
    return RECIPES[name]


__all__ = ["FRONTENDS", "RECIPES", "Recipe", "frontend_dir", "get_recipe"]
