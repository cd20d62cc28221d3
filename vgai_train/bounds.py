"""Write a trained controller's ``register_bounds.json``: the range of the messages it sent on
its training episodes (issue 32: "for learned features, bound the values to the range seen in
training"; ``vgai_agent.register_bounds``).

    .venv/bin/python -m vgai_train.bounds checkpoints/grnn-disk checkpoints/dagnn-disk
    .venv/bin/python -m vgai_train.bounds checkpoints/vis-grnn-disk   # its first 3 seeds

For each checkpoint DIR (a ``vgai train`` output or a shipped one): the controller its
model.pt + config.json hold, rolled out in-process in its training flock config on its training
seeds (``data.round_seeds`` of every round: ``data_seed`` .. ``data_seed + n_expert + rounds *
n_dagger``, never the validation or test seeds; a vision controller's first ``VISION_SEEDS``,
on the strips it was trained on); per register the min and max of what the team sent,
widened by ``MARGIN`` of each register's range on either side, and tightened by the
architecture's bound (tanh taps). The trainer calls ``write_bounds`` when a run finishes. A
receiver applies the file only when asked (``clip_registers=True``, ``--clip-registers`` of
``vgai eval/plot/swarm/agent/replay``).

The learner's own episodes stand in for the training data: a DAgger run trains on states the
learner visited under a mixture with the expert, and a shipped checkpoint keeps no data/.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from vgai_agent.register_bounds import BOUNDS_FILE, RegisterBounds, calibrate
from vgai_train.config import TrainConfig
from vgai_train.data import round_seeds
from vgai_world.core.config import ConfigError, FlockConfig

log = logging.getLogger(__name__)

MARGIN = 0.1
"""Fraction of each register's calibrated range added on either side: an honest flock on
unseen initial states goes a little past what 20 training episodes showed, and clipping it
there would change honest runs. Chosen a priori, not on any evaluation seed."""


VISION_SEEDS = 3
"""How many of its first training seeds a vision controller is calibrated on by default: each
episode renders 50 cameras a step (~30 s on two busy cores), so all 20 would add ~10 min to a
~20 min training run; a perfect-state one takes all of them (~0.1-1 s an episode)."""


def training_seeds(train: TrainConfig) -> list[int]:
    """Every episode seed a run with ``train`` trained on, in order (all DAgger rounds)."""
    return [s for rnd in range(train.rounds + 1)
            for s in round_seeds(train.data_seed, train.n_expert, train.n_dagger, rnd)]


def calibration_seeds(train: TrainConfig) -> list[int]:
    """The training seeds ``bounds_of`` calibrates on by default: all of them, the first
    ``VISION_SEEDS`` for a vision controller."""
    seeds = training_seeds(train)
    return seeds[:VISION_SEEDS] if train.vision else seeds


def bounds_of(checkpoint: Path, seeds: Sequence[int] | None = None, margin: float = MARGIN
              ) -> RegisterBounds:
    """The calibrated ``RegisterBounds`` of ``checkpoint`` (module docstring); ``seeds``
    default to ``calibration_seeds``. ConfigError for a directory that is no checkpoint."""
    from vgai_agent.learned import learned_controller
    from vgai_agent.register_bounds import architectural_bounds
    from vgai_agent.zoo import read_config

    checkpoint = Path(checkpoint)
    meta = read_config(checkpoint)
    train = TrainConfig.from_dict(meta["train"])
    flock = FlockConfig.from_dict({k: v for k, v in meta["flock"].items() if k != "seed"})
    seeds = calibration_seeds(train) if seeds is None else list(seeds)
    ctrl = learned_controller(train.arch, flock, checkpoint)
    images = None
    if ctrl.needs_images:
        from vgai_train.checkpoint import make_images

        images = make_images(ctrl, flock)
    got = calibrate(ctrl, flock, seeds, images=images, margin=margin)
    arch = architectural_bounds(ctrl.policy.gnn, ctrl.gso)
    first, last = seeds[0], seeds[-1]
    span = f"{first}:{last + 1}" if seeds == list(range(first, last + 1)) else str(seeds)
    return RegisterBounds(np.maximum(got.lo, arch.lo), np.minimum(got.hi, arch.hi),
                          f"calibrated: training seeds {span}, {flock.n} agents, "
                          f"margin {margin}")


def write_bounds(checkpoint: Path, seeds: Sequence[int] | None = None, margin: float = MARGIN
                 ) -> Path:
    """``bounds_of(checkpoint)`` saved as ``checkpoint/register_bounds.json``; its path."""
    return bounds_of(checkpoint, seeds, margin).save(Path(checkpoint))


def _seeds(checkpoint: Path, spec: str | None) -> list[int] | None:
    """``--seeds`` of ``checkpoint``: None (all its training seeds) or those of ``spec``,
    which must be training seeds (ConfigError otherwise: never a validation or test seed)."""
    if spec is None:
        return None
    from vgai_agent.zoo import read_config
    from vgai_world.core.config import parse_index_list

    try:
        seeds = parse_index_list(spec, "seeds", "START:STOP, e.g. 0:5")
    except ValueError as e:
        raise ConfigError(str(e)) from None
    train = TrainConfig.from_dict(read_config(checkpoint)["train"])
    if outside := sorted(set(seeds) - set(training_seeds(train))):
        raise ConfigError(f"--seeds {spec}: {outside[:5]} are not training seeds of "
                          f"{checkpoint}; calibrate on the range seen in training only")
    return seeds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", type=Path, nargs="+", metavar="DIR",
                   help=f"checkpoint directories; each gets DIR/{BOUNDS_FILE}")
    p.add_argument("--seeds", default=None, metavar="START:STOP",
                   help=f"calibrate on these of each checkpoint's training seeds only (default: "
                        f"all of them, a vision controller's first {VISION_SEEDS}: a vision "
                        f"episode renders 50 cameras a step)")
    p.add_argument("--margin", type=float, default=MARGIN,
                   help=f"fraction of each register's range added on either side "
                        f"(default {MARGIN})")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    if not args.margin >= 0:
        p.error(f"--margin {args.margin}: give a number >= 0")
    torch.set_num_threads(1)  # as every agent process: the registers' float32 bits
    for ckpt in args.checkpoints:
        t0 = time.perf_counter()
        try:
            path = write_bounds(ckpt, _seeds(ckpt, args.seeds), margin=args.margin)
        except ConfigError as e:
            p.error(str(e))
        doc = json.loads(path.read_text())
        log.info("%s: %d registers (%s), %.0f s", path, len(doc["lo"]), doc["source"],
                 time.perf_counter() - t0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
