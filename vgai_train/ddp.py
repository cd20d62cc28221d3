"""Data-parallel training under torchrun: ``vgai train ... --ddp P`` (a shortcut for
``torchrun --standalone --nproc-per-node P -m vgai train ...``), DistributedDataParallel with
gloo on CPU and nccl on GPU.

The contract (docs/CLUSTER.md, "Training on several processes"):

- **Global batch and learning rate.** An update takes ``TrainConfig.batch`` windows, whatever
  P: every rank draws the same global batch from the same generator (same seed, same calls),
  so the ranks stay in step without talking, and rank r trains on windows r, r + P, ...
  (``batch`` must be a multiple of P). A rank's loss is its windows' error *sum* over the
  global batch's element count / P, so DDP's mean of the ranks' gradients is exactly the
  global batch's mean gradient: ``TrainConfig.lr`` needs no scaling, and P = 2 follows P = 1's
  loss curve up to the order of float sums (tested). The logged loss is the global one.
- **Rank 0 alone** generates the data (DAgger rollouts included: every rank holds the same
  weights) and writes config.json, checkpoints, the curve and the summary; the others wait at
  a barrier, then read the same files.
- **DAGNN's ``max_rows``** (a random subset of a batch's rows, a global draw) has no exact
  sharded form: DDP asks for ``max_rows = 0`` (every row, as the vision presets train anyway).
- **A rank that dies** stops the others (torchrun); the same command (or torchrun's
  ``--max-restarts``) resumes from the last ``train_state.pt``, as a single process does.
"""

from __future__ import annotations

import datetime
import logging
import os
from dataclasses import dataclass
from typing import Any

import torch

from vgai_world.core.config import ConfigError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Ranks:
    """This process's place in a data-parallel run (``world`` = 1: a plain run)."""

    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def parallel(self) -> bool:
        return self.world > 1


SINGLE = Ranks()


def from_env() -> Ranks:
    """The ranks torchrun set (``RANK``, ``WORLD_SIZE``), with the process group initialised
    (gloo on CPU, nccl where CUDA is); ``SINGLE`` outside torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return SINGLE
    import torch.distributed as dist

    if not dist.is_initialized():  # rank 0 may render data for long: a generous timeout
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo",
                                timeout=datetime.timedelta(hours=6))
    return Ranks(dist.get_rank(), dist.get_world_size())


def check(ranks: Ranks, batch: int, arch_is_dagnn: bool, max_rows: int) -> None:
    """ConfigError for a config that cannot be sharded exactly (module docstring)."""
    if not ranks.parallel:
        return
    if batch % ranks.world:
        raise ConfigError(f"batch={batch} windows cannot be split over {ranks.world} ranks: "
                          f"use a multiple of {ranks.world} (--batch), or another --ddp")
    if arch_is_dagnn and max_rows:
        raise ConfigError(f"max_rows={max_rows}: DAGNN's random row subset is one draw over the "
                          f"whole batch and has no exact sharded form; train with --max-rows 0")


def barrier(ranks: Ranks) -> None:
    if ranks.parallel:
        import torch.distributed as dist

        dist.barrier()


def broadcast(ranks: Ranks, obj: Any) -> Any:
    """Rank 0's ``obj`` on every rank."""
    if not ranks.parallel:
        return obj
    import torch.distributed as dist

    box = [obj if ranks.main else None]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def mean(ranks: Ranks, value: torch.Tensor) -> float:
    """The ranks' mean of a scalar (the global loss from the ranks' scaled ones)."""
    if not ranks.parallel:
        return float(value.detach())
    import torch.distributed as dist

    v = value.detach().clone().reshape(1)
    dist.all_reduce(v)
    return float(v) / ranks.world


def wrap(module: torch.nn.Module, ranks: Ranks) -> torch.nn.Module:
    """``module`` in DistributedDataParallel (gradients averaged over the ranks at
    ``backward``), or itself in a plain run."""
    if not ranks.parallel:
        return module
    from torch.nn.parallel import DistributedDataParallel

    # some parameters (e.g. a frozen or unused head) may get no gradient in an update
    return DistributedDataParallel(module, find_unused_parameters=True)


def shutdown(ranks: Ranks) -> None:
    if ranks.parallel:
        import torch.distributed as dist

        if dist.is_initialized():
            dist.destroy_process_group()


__all__ = ["SINGLE", "Ranks", "barrier", "broadcast", "check", "from_env", "mean", "shutdown",
           "wrap"]
