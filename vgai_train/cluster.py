"""Independent tasks (evaluation seeds, experiment cells, training episodes, radio sweep rows)
on Ray, when asked.

    vgai eval ... --workers 2                    # a local Ray runtime of 2 worker processes
    vgai eval ... --ray-address HOST:6379        # an existing cluster (or RAY_ADDRESS=...)
    vgai eval ...                                # no flag: the serial path, unchanged

Contract of a task function: a module-level function of one picklable argument whose result
depends on that argument only (a seed, a config, checkpoint *paths*: large inputs travel as
files every node can read, or through Ray's object store, never pickled per task). So the
serial path and any number of workers give the same results bit for bit, and ``run_tasks``
returns them in the order of the inputs, whatever the order they complete in.

One object every task needs (a round's learner weights) is ``shared``: put in the object
store once per call, each node fetches it once, and a worker unpickles it once (``_shared``),
not once per task.

Faults: a task whose worker dies is retried (``MAX_RETRIES`` times; Ray resubmits it), so a
killed worker costs its task's time, not the sweep. Progress is one bar over all tasks;
``on_result`` sees each result as it completes (a sweep saves what is done, so a killed
driver resumes where it stood).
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


def add_cluster_args(p: argparse.ArgumentParser, what: str | None = None) -> None:
    """``--workers N`` / ``--ray-address HOST:PORT``; ``what``: the help of --workers."""
    g = p.add_argument_group("parallel (Ray)")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help=what or "run the independent tasks on a local Ray runtime of N "
                                "workers (same results as serial, bit for bit)")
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
    """``ray`` initialised for ``cluster`` (shut down at exit); inside another
    ``ray_runtime`` block, that one's runtime (a training's rounds share one runtime, and its
    workers keep their renderers)."""
    try:
        import ray
    except ImportError:
        raise ConfigError(INSTALL) from None
    if ray.is_initialized():
        yield ray
        return
    # a task has one CPU: torch (Ray sets OMP_NUM_THREADS=1), llvmpipe (raster in the
    # drawing thread: its default 2 raster threads per worker oversubscribe the cores) and a
    # learned controller's CNN row chunks (one per core by default; the chunking changes no
    # bit, LearnedController._features) keep to it
    env = {"runtime_env": {"env_vars": {"LP_NUM_THREADS": "0", "VGAI_CNN_THREADS": "1"}}}
    if cluster.address is not None:
        ray.init(address=cluster.address, logging_level=logging.WARNING,
                 log_to_driver=True, **env)
    else:
        # a local runtime's tasks are this command's work: they run at its priority, not at
        # Ray's default worker niceness of 15, which hands the cores to any other process (a
        # shared machine: 2 workers below one serial process)
        os.environ.setdefault("RAY_worker_niceness", "0")
        # address="local": a fresh runtime here even where RAY_ADDRESS names a cluster
        ray.init(address="local", num_cpus=cluster.workers, include_dashboard=False,
                 logging_level=logging.WARNING, log_to_driver=True, **env)
    try:
        yield ray
    finally:
        ray.shutdown()


_NONE = object()
_SHARED: dict[str, Any] = {}
"""A worker's unpickled ``shared`` object of the last call it served, by object id."""


def _shared(fn: Callable[..., R], x: Any, box: tuple[Any]) -> R:
    """A task of ``run_tasks(..., shared=...)``: ``fn(x, shared)``, the shared object read
    from the store once per worker. The ref travels inside a tuple so Ray does not resolve
    (and unpickle) it for every task."""
    import ray

    ref = box[0]
    if _SHARED.get("id") != ref.hex():
        _SHARED.clear()  # the previous round's weights go
        _SHARED.update(id=ref.hex(), value=ray.get(ref))
    return fn(x, _SHARED["value"])


_MEMO: dict[str, tuple[Any, Any]] = {}


def worker_memo(name: str, key: Any, build: Callable[[], T]) -> T:
    """``build()`` once per process for the latest ``key`` under ``name`` (a task's
    controllers and renderers, reused by the worker's later tasks of the same sweep); the
    value it replaces is closed if it has ``close``. Kept here, in an importable module,
    because a task function pickled by value (a script's) gets fresh globals."""
    old = _MEMO.get(name)
    if old is not None and old[0] == key:
        return old[1]
    if old is not None and hasattr(old[1], "close"):
        old[1].close()
    value = build()
    _MEMO[name] = (key, value)
    return value


def run_tasks(fn: Callable[..., R], items: Sequence[T], cluster: Cluster, label: str,
              progress: bool | None = None, cpus: int = 1, shared: Any = _NONE,
              on_result: Callable[[int, R], None] | None = None) -> list[R]:
    """``[fn(x) for x in items]`` (``fn(x, shared)`` when ``shared`` is given), serially or
    as Ray tasks of ``cpus`` CPUs each, in the order of ``items``; ``on_result(k, result)``
    as each completes (module docstring)."""
    extra = () if shared is _NONE else (shared,)
    if not cluster.enabled:
        out = []
        for k, x in enumerate(Progress(list(items), label, enabled=progress)):
            out.append(fn(x, *extra))
            if on_result is not None:
                on_result(k, out[-1])
        return out
    with ray_runtime(cluster) as ray:
        if shared is _NONE:
            remote = ray.remote(num_cpus=cpus, max_retries=MAX_RETRIES)(fn)
            refs = [remote.remote(x) for x in items]
        else:
            remote = ray.remote(num_cpus=cpus, max_retries=MAX_RETRIES)(_shared)
            box = (ray.put(shared),)
            refs = [remote.remote(fn, x, box) for x in items]
        index = {r.hex(): k for k, r in enumerate(refs)}
        out: list[Any] = [None] * len(refs)
        bar = Progress([], label, total=len(refs), enabled=progress)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                k = index[r.hex()]
                out[k] = ray.get(r)
                if on_result is not None:
                    on_result(k, out[k])
                bar.advance()
        bar.finish()
        return out


__all__ = ["INSTALL", "MAX_RETRIES", "Cluster", "add_cluster_args", "cluster_from_args",
           "ray_runtime", "run_tasks", "worker_memo"]
