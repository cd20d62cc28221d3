"""Independent tasks (evaluation seeds, experiment cells) on Ray, when asked.

    vgai eval ... --workers 2                    # a local Ray runtime of 2 worker processes
    vgai eval ... --ray-address HOST:6379        # an existing cluster (or RAY_ADDRESS=...)
    vgai eval ...                                # no flag: the serial path, unchanged

Contract of a task function: a module-level function of one picklable argument whose result
depends on that argument only (a seed, a config, checkpoint *paths*: large inputs travel as
files every node can read, or through Ray's object store, never pickled per task). So the
serial path and any number of workers give the same results bit for bit, and ``run_tasks``
returns them in the order of the inputs, whatever the order they complete in.

Faults: a task whose worker dies is retried (``MAX_RETRIES`` times; Ray resubmits it), so a
killed worker costs its task's time, not the sweep. Progress is one bar over all tasks.
"""

from __future__ import annotations

import argparse
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from vgai_train.progress import Progress
from vgai_world.core.config import ConfigError

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

MAX_RETRIES = 3
"""Times Ray resubmits a task whose worker died (a crash, the OOM killer, a lost node)."""
INSTALL = ("--workers / --ray-address need Ray, which is not installed: pip install "
           "'vgai[cluster]' (the dev install has it)")


@dataclass(frozen=True)
class Cluster:
    """Where tasks run: ``workers`` local Ray workers, or the cluster at ``address``; neither:
    serially in this process."""

    workers: int | None = None
    address: str | None = None

    @property
    def enabled(self) -> bool:
        return self.workers is not None or self.address is not None


def add_cluster_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("parallel (Ray)")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="run the independent tasks on a local Ray runtime of N workers "
                        "(same results as serial, bit for bit)")
    g.add_argument("--ray-address", default=None, metavar="HOST:PORT",
                   help="run them on this Ray cluster instead (default: $RAY_ADDRESS if set "
                        "and --workers is not)")


def cluster_from_args(args: argparse.Namespace) -> Cluster:
    workers, address = args.workers, args.ray_address
    if workers is not None and address is not None:
        raise ConfigError("--workers starts a local Ray runtime, --ray-address joins a cluster: "
                          "give one of them")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers}: give at least 1")
    if workers is None and address is None and os.environ.get("RAY_ADDRESS"):
        address = os.environ["RAY_ADDRESS"]
    return Cluster(workers, address)


@contextmanager
def ray_runtime(cluster: Cluster) -> Iterator[Any]:
    """``ray`` initialised for ``cluster`` (shut down at exit)."""
    try:
        import ray
    except ImportError:
        raise ConfigError(INSTALL) from None
    # a task has one CPU: torch (Ray sets OMP_NUM_THREADS=1) and llvmpipe (raster in the
    # drawing thread: its default 2 raster threads per worker oversubscribe the cores)
    # keep to it
    env = {"runtime_env": {"env_vars": {"LP_NUM_THREADS": "0"}}}
    if cluster.address is not None:
        ray.init(address=cluster.address, logging_level=logging.WARNING,
                 log_to_driver=True, **env)
    else:
        # address="local": a fresh runtime here even where RAY_ADDRESS names a cluster
        ray.init(address="local", num_cpus=cluster.workers, include_dashboard=False,
                 logging_level=logging.WARNING, log_to_driver=True, **env)
    try:
        yield ray
    finally:
        ray.shutdown()


def run_tasks(fn: Callable[[T], R], items: Sequence[T], cluster: Cluster, label: str,
              progress: bool | None = None, cpus: int = 1) -> list[R]:
    """``[fn(x) for x in items]``, serially or as Ray tasks of ``cpus`` CPUs each (module
    docstring)."""
    if not cluster.enabled:
        return [fn(x) for x in Progress(list(items), label, enabled=progress)]
    with ray_runtime(cluster) as ray:
        remote = ray.remote(num_cpus=cpus, max_retries=MAX_RETRIES)(fn)
        refs = [remote.remote(x) for x in items]
        index = {r.hex(): k for k, r in enumerate(refs)}
        out: list[Any] = [None] * len(refs)
        bar = Progress([], label, total=len(refs), enabled=progress)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                out[index[r.hex()]] = ray.get(r)
                bar.advance()
        bar.finish()
        return out


__all__ = ["INSTALL", "MAX_RETRIES", "Cluster", "add_cluster_args", "cluster_from_args",
           "ray_runtime", "run_tasks"]
