"""The command lines of ``vgai`` child processes, spelt in one place.

    vgai_command("world", "--verbose", configs=[rcfg], config=out / "config.json",
                 listen="tcp/127.0.0.1:7447", controller="local")
    -> [sys.executable, "-m", "vgai", "world", "--verbose", "--config", ".../config.json",
        "--listen", "tcp/127.0.0.1:7447", "--controller", "local", "--run", "vgai", ...]

An option ``name=value`` becomes ``--name value`` with ``_`` spelt ``-`` (``flag``), the spelling
``vgai.cli_config`` gives every flag it generates from a config dataclass field: ``True`` /
``False`` become ``--name`` / ``--no-name``, ``None`` is left out, a list repeats the flag once
per item (``connect=[a, b]``), a tuple is one comma list (``mlp=(64, 64)``). A config dataclass
in ``configs`` contributes one option per field (its ``to_dict``). Used by ``vgai swarm`` (world,
agent hosts, recorder), ``vgai replay --check`` (agents), the recorder launcher and the tests.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterable, Mapping
from typing import Any


def flag(name: str) -> str:
    """The command-line flag of config field or option ``name``: ``wait_recorder`` ->
    ``--wait-recorder``."""
    return "--" + name.replace("_", "-")


def negated_flag(name: str) -> str:
    """The ``--no-...`` form of a boolean flag."""
    return "--no-" + name.replace("_", "-")


def option_argv(options: Mapping[str, Any]) -> list[str]:
    """The flags that pass ``options`` (field name -> value) on a command line."""
    out: list[str] = []
    for name, value in options.items():
        if value is None:
            continue
        if isinstance(value, bool):
            out.append(flag(name) if value else negated_flag(name))
        elif isinstance(value, list):
            for item in value:
                out += [flag(name), str(item)]
        elif isinstance(value, tuple):
            out += [flag(name), ",".join(str(v) for v in value)]
        else:
            out += [flag(name), str(value)]
    return out


def config_argv(cfg: Any) -> list[str]:
    """The flags that reproduce config dataclass ``cfg`` field by field."""
    values = cfg.to_dict() if hasattr(cfg, "to_dict") else dataclasses.asdict(cfg)
    return option_argv({k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def vgai_command(command: str, *args: str, configs: Iterable[Any] = (),
                 **options: Any) -> list[str]:
    """``[python, -m, vgai, command, *args, *config flags, *option flags]``: a child process
    running ``vgai <command>`` with the interpreter of this one."""
    argv = [sys.executable, "-m", "vgai", command, *map(str, args)]
    for cfg in configs:
        argv += config_argv(cfg)
    return argv + option_argv(options)


__all__ = ["config_argv", "flag", "negated_flag", "option_argv", "vgai_command"]
