"""Shared flags of the runtime commands (world, agent, swarm): config files and runtime options."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from vgai.cli_config import _bool, config_from_args
from vgai_world.core.config import ConfigError, FlockConfig, field_docs
from vgai_world.runtime.runtime_config import RuntimeConfig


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


def run_bytes(cfg: FlockConfig) -> int:
    """Bytes the world holds for a run of ``cfg``: the dense per-step (N, N) link status and
    reach matrices for every step (``core.episode.Episode``) plus the radio's per-step (N, N)
    float64 distance work arrays (a few of them)."""
    n, steps = cfg.n, cfg.steps
    return 2 * steps * n * n + 4 * 8 * n * n


def check_run_size(cfg: FlockConfig, fraction: float = 0.5) -> None:
    """ConfigError if the run's dense arrays need more than ``fraction`` of this machine's RAM
    (the world would swap or be killed by the OOM killer hours into the run)."""
    import os

    try:
        ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):  # not a POSIX system: no bound rather than a wrong one
        return
    need = run_bytes(cfg)
    if need > fraction * ram:
        n_max = int(((fraction * ram) / (2 * cfg.steps + 32)) ** 0.5)
        raise ConfigError(f"--n {cfg.n} with --steps {cfg.steps} needs ~{need / 2**30:.1f} GiB of "
                          f"(N, N) link matrices, more than half of this machine's "
                          f"{ram / 2**30:.1f} GiB; use --n {n_max} or fewer, or fewer --steps")
