"""Shared flags of the runtime commands (world, agent, swarm, record): config files, runtime
options, checkpoints by name, and holding a finished process until its supervisor stops it."""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import signal
import threading
from pathlib import Path

from vgai.cli_config import _bool, config_from_args
from vgai_world.core.config import ConfigError, FlockConfig, field_docs
from vgai_world.runtime.runtime_config import RuntimeConfig

log = logging.getLogger(__name__)

CHECKPOINTS_ENV = "VGAI_CHECKPOINTS"
"""Directories (os.pathsep-separated) searched for a checkpoint given by name; default
``checkpoints`` (the repository's shipped controllers, from its root; /app/checkpoints in the
image)."""


def add_config_file_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None, metavar="JSON",
                   help="FlockConfig JSON (e.g. a run's config.json); flags override its values. "
                        "`vgai agent --config world` asks the world for it (world/config)")


def flock_config(args: argparse.Namespace, base: dict | None = None) -> FlockConfig:
    """FlockConfig from ``base`` or --config JSON (if any) with explicit flags on top."""
    if base is not None:
        base = FlockConfig.from_dict(base).to_dict()
    elif getattr(args, "config", None) is not None:
        try:
            base = json.loads(Path(args.config).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"--config {args.config}: cannot read it as JSON ({e})") from None
        base = FlockConfig.from_dict(base).to_dict()
    else:
        base = {}
    return config_from_args(args, FlockConfig, **{k: v for k, v in base.items()
                                                  if getattr(args, k, None) is None})


def add_runtime_args(p: argparse.ArgumentParser, skip: tuple[str, ...] = ()) -> None:
    """One --flag per RuntimeConfig field, help from its docstring."""
    docs = field_docs(RuntimeConfig)
    g = p.add_argument_group("RuntimeConfig")
    for f in dataclasses.fields(RuntimeConfig):
        if f.name in skip:
            continue
        typ = {"int": int, "float": float, "str": str, "bool": _bool}[str(f.type)]
        g.add_argument(f"--{f.name.replace('_', '-')}", dest=f.name, type=typ, default=None,
                       help=f"{docs.get(f.name, '')} (default: {f.default})")


def runtime_config(args: argparse.Namespace, **overrides: object) -> RuntimeConfig:
    return config_from_args(args, RuntimeConfig, **overrides)


def runtime_argv(rcfg: RuntimeConfig) -> list[str]:
    """The flags that reproduce ``rcfg`` on another process's command line."""
    out: list[str] = []
    for k, v in rcfg.to_dict().items():
        out += [f"--{k.replace('_', '-')}", str(v).lower() if isinstance(v, bool) else str(v)]
    return out


def checkpoint_arg(spec: str) -> Path | None:
    """--checkpoint's type: a checkpoint DIR, or the name of a shipped one (``vis-grnn-disk``:
    the first ``<d>/vis-grnn-disk`` over the directories of $VGAI_CHECKPOINTS, default
    ``checkpoints``); '' means none (compose passes an unset knob that way)."""
    if not spec:
        return None
    path = Path(spec)
    if path.is_dir():
        return path
    dirs = [Path(d) for d in os.environ.get(CHECKPOINTS_ENV, "checkpoints").split(os.pathsep) if d]
    if "/" not in spec:
        for d in dirs:
            if (d / spec).is_dir():
                return d / spec
    names = sorted({c.name for d in dirs if d.is_dir() for c in d.iterdir()
                    if (c / "config.json").is_file()})
    raise argparse.ArgumentTypeError(
        f"{spec!r} is neither a checkpoint directory nor a shipped checkpoint in "
        f"{[str(d) for d in dirs]} (${CHECKPOINTS_ENV}); shipped: {names or 'none'}")


def add_exit_delay_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--exit-delay", type=float, default=0.0, metavar="SECONDS",
                   help="once the run is over, stay up this long or until SIGTERM / SIGINT "
                        "before exiting (status unchanged), so that under `docker compose up "
                        "--exit-code-from world` the world exits first and decides the run's "
                        "status (default 0)")


def catch_stop_signals(stop: threading.Event) -> None:
    """From now on SIGTERM and SIGINT set ``stop`` instead of ending the process (main thread
    only): what is left to do (finishing a file, closing a session) is not cut short."""
    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, lambda *_: stop.set())


def hold(seconds: float, stop: threading.Event) -> None:
    """--exit-delay: wait up to ``seconds``, or until ``stop`` is set (a stop signal)."""
    if seconds > 0 and not stop.is_set():
        log.info("run over; waiting up to %g s to be stopped (--exit-delay)", seconds)
        stop.wait(seconds)
