"""Checkpoints in the layout ``vgai train`` writes (config.json + model.pt): the images a
loaded vision checkpoint needs (``make_images``), and checkpoints made without training, for
tests and benchmarks whose result must not depend on the weights (the two drivers agree,
replay reproduces, timing)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from vgai_agent.learned import LearnedController
from vgai_agent.models.policy import build_policy
from vgai_train.config import preset
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.init import sample_initial_state
from vgai_world.render.renderer import RenderConfig, SwarmImageSource, make_image_source


def untrained_checkpoint(arch: str, out: Path, preset_name: str = "ci", seed: int = 0) -> Path:
    """Write a checkpoint of ``arch`` in ``preset_name``'s shapes with weights drawn from
    ``seed``; returns ``out``."""
    flock, train, render = preset(preset_name, arch)
    shape = None
    if train.vision:
        with make_image_source(flock, RenderConfig(**render)) as images:
            shape = list(images(sample_initial_state(flock, 0).positions).shape[1:])
    torch.manual_seed(seed)
    policy = build_policy(arch, train.model_dict(), tuple(shape) if shape else None)
    out.mkdir(parents=True)
    (out / "config.json").write_text(json.dumps(
        {"flock": flock.to_dict(), "train": train.to_dict(), "render": render,
         "image_shape": shape}))
    torch.save(policy.state_dict(), out / "model.pt")
    return out


def render_config(source: Path | Mapping[str, Any] | LearnedController | None = None,
                  **overrides: Any) -> RenderConfig:
    """The one answer to "which renderer does this checkpoint need": the RenderConfig its
    training run saved (``config.json``'s ``render`` section of a checkpoint directory, a
    loaded controller's ``render_config``, or that section as a mapping), with ``overrides``
    (e.g. env='mountain', degrade='noise') on top; the defaults where there is none."""
    if isinstance(source, Path):
        try:
            fields = dict(json.loads((source / "config.json").read_text()).get("render") or {})
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"checkpoint {source}: cannot read config.json ({e})") from None
    elif isinstance(source, Mapping):
        fields = dict(source)
    elif source is not None:
        fields = dict(getattr(source, "render_config", None) or {})
    else:
        fields = {}
    fields.update(overrides)
    return RenderConfig(**fields)


def make_images(controller: LearnedController | Path | None, cfg: FlockConfig,
                **render_overrides: Any) -> SwarmImageSource:
    """An ImageSource rendering the strips a vision checkpoint was trained on (``env=``,
    ``gray=`` ... override RenderConfig fields, e.g. env='mountain' for Section VI-F)."""
    return make_image_source(cfg, render_config(controller, **render_overrides))


def image_sources(cfg: FlockConfig, controllers: list, env: str | None, degrade: str | None,
                  keep_images: bool) -> dict:
    """One renderer factory per controller that needs images: a vision checkpoint renders the
    strips it was trained on (size, gray) in the requested environment and degradation; with
    --images every controller's trajectory keeps the default preset's strips."""
    overrides = {k: v for k, v in (("env", env), ("degrade", degrade)) if v is not None}
    out = {}
    for c in controllers:
        if not (c.needs_images or keep_images):
            continue
        rc = render_config(c if c.needs_images else None, **overrides)
        out[c.name] = (lambda rc=rc: make_image_source(cfg, rc))
    return out
