"""CLI flags generated from a config dataclass (one flag per field, help from its docstring)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from typing import Any

from vgai_world.core.config import field_docs, parse_index_list


def add_config_args(parser: argparse.ArgumentParser, cls: type, skip: tuple[str, ...] = ()
                    ) -> None:
    """Add ``--field-name`` for each dataclass field of ``cls`` (default: the dataclass's)."""
    docs = field_docs(cls)
    group = parser.add_argument_group(f"{cls.__name__} (defaults are the paper's)")
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        typ = {"int": int, "float": float, "str": str, "bool": _bool}.get(str(f.type), str)
        help_text = f"{docs.get(f.name, '')} (default: {f.default})".replace("%", "%%")
        group.add_argument(f"--{f.name.replace('_', '-')}", dest=f.name, type=typ, default=None,
                           help=help_text)
    parser.add_argument("--print-config", action="store_true",
                        help="print the resolved config as JSON and exit")


def config_from_args(args: argparse.Namespace, cls: type, **overrides: Any):
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls)
              if getattr(args, f.name, None) is not None}
    values.update({k: v for k, v in overrides.items() if v is not None})
    return cls(**values)


def print_config(cfg: Any) -> None:
    print(json.dumps(dataclasses.asdict(cfg), indent=2))


def _bool(s: str) -> bool:
    if s.lower() in ("1", "true", "yes", "on"):
        return True
    if s.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"{s!r} is not a boolean; use true or false")


def parse_seeds(spec: str) -> list[int]:
    """'0:20' -> 0..19, '3' -> [3], '1,4,7' -> [1, 4, 7], '100:120' for held-out seeds."""
    try:
        return parse_index_list(spec, "seeds", "START:STOP (e.g. 0:20) or a comma list "
                                "(e.g. 1,4,7)")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
