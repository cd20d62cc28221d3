"""Config dataclass plumbing every section shares (flock, link models, runtime, training):
the one error type and the field checks. A leaf: it imports nothing of vgai, so every config
section can use it without importing the others."""

from __future__ import annotations

import dataclasses
from typing import Any


class ConfigError(ValueError):
    """A configuration value is wrong; the message says which and how to fix it."""


_TYPE_WORDS = {"bool": "true or false", "int": "an integer", "float": "a number",
               "str": "a string"}


def check_field_types(obj: Any, prefix: str = "") -> None:
    """Raise ConfigError for the first scalar field of dataclass ``obj`` whose value has the
    wrong type for its annotation: a bool takes only true / false (so 'no' or 1 never turns
    a model *on*), an int only an integer, a float only a number (an int is one), a str only a
    string. Other annotations are the dataclass's own ``validate``'s concern. ``prefix``: the
    section name the message gives (e.g. 'delay.')."""
    for f in dataclasses.fields(obj):
        kind, v = str(f.type), getattr(obj, f.name)
        ok = {"bool": lambda x: isinstance(x, bool),
              "int": lambda x: isinstance(x, int) and not isinstance(x, bool),
              "float": lambda x: isinstance(x, int | float) and not isinstance(x, bool),
              "str": lambda x: isinstance(x, str)}.get(kind)
        if ok is not None and not ok(v):
            raise ConfigError(f"{prefix}{f.name}={v!r}: use {_TYPE_WORDS[kind]}")


def known_fields(cls: type, data: dict[str, Any], label: str) -> dict[str, Any]:
    """``data`` unchanged if every key is a field of dataclass ``cls``; else a ConfigError
    naming the unknown keys and the known ones."""
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"unknown {label} keys {unknown}; known keys are {sorted(known)}")
    return data


def field_docs(cls: type) -> dict[str, str]:
    """Field docstrings of a config dataclass, for CLI help (read from the source)."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    docs: dict[str, str] = {}
    body = tree.body[0].body  # type: ignore[attr-defined]
    for prev, node in zip(body, body[1:], strict=False):
        if (
            isinstance(prev, ast.AnnAssign)
            and isinstance(prev.target, ast.Name)
            and isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            docs[prev.target.id] = " ".join(node.value.value.split())
    return docs
