"""Lazy public names for a package ``__init__`` (PEP 562): a name's submodule is imported the
first time the name is used, so importing one contract (``core.controller``, ``runtime.protocol``)
does not load the engines (MuJoCo, scipy) behind the package's other modules."""

from __future__ import annotations

import importlib
import pkgutil
import sys
from collections.abc import Callable
from typing import Any


def lazy_exports(package: str, exports: dict[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """(``__getattr__``, ``__dir__``) for ``package``, whose public name ``k`` lives in its
    submodule ``exports[k]``.

    A public name may not also be a submodule's name: once that submodule is imported, the
    import system binds the module to the same attribute, so the name would mean the function
    or the module depending on import order.
    """
    pkg = sys.modules[package]
    clash = set(exports) & {m.name for m in pkgutil.iter_modules(pkg.__path__)}
    if clash:
        raise ValueError(f"{package}: public names {sorted(clash)} are also submodule names")

    def __getattr__(name: str) -> Any:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        setattr(pkg, name, value)  # later lookups skip __getattr__
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(pkg)) | set(exports))

    return __getattr__, __dir__
