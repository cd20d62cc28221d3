"""The layering of docs/ARCHITECTURE.md, enforced: every import in vgai_world, vgai_agent,
vgai_train and vgai (module level and inside functions) points down the stack, and the module
map lists exactly the modules on disk."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("vgai_world", "vgai_agent", "vgai_train", "vgai")

# layer -> the layers its modules may import (besides the standard library and third parties)
ALLOWED: dict[str, set[str]] = {
    "core": {"core"},
    "render": {"core", "render"},
    "runtime": {"core", "runtime"},
    "recording": {"core", "runtime", "recording"},
    "world": set(),  # vgai_world/__init__.py: a docstring and __all__
    "agent": {"core", "runtime-contract", "agent"},
    "train": {"core", "render", "runtime", "runtime-contract", "recording", "world", "agent",
              "train"},
    "app": {"core", "render", "runtime", "runtime-contract", "recording", "world", "agent",
            "train", "app"},
}
RUNTIME_CONTRACTS = ("vgai_world.runtime", "vgai_world.runtime.protocol",
                     "vgai_world.runtime.keys", "vgai_world.runtime.envelope",
                     "vgai_world.runtime.messages", "vgai_world.runtime.link_messages",
                     "vgai_world.runtime.batch_codec",
                     "vgai_world.runtime.transport",
                     "vgai_world.runtime.declarations",
                     "vgai_world.runtime.ros2", "vgai_world.runtime.ros2_cdr")
"""What an agent may take from the runtime: the wire contract and sessions, not the world."""


def layer(module: str) -> str | None:
    """The layer of one of our modules, None for anything else (stdlib, third party)."""
    top = module.split(".")[0]
    if top == "vgai_world":
        if module in RUNTIME_CONTRACTS:
            return "runtime-contract"
        sub = module.split(".")[1] if "." in module else None
        return {"core": "core", "render": "render", "runtime": "runtime",
                "recording": "recording", None: "world"}.get(sub, "world")
    return {"vgai_agent": "agent", "vgai_train": "train", "vgai": "app"}.get(top)


def module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the four packages."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


def imports(source: str, module: str, is_package: bool, known: set[str]) -> list[tuple[int, str]]:
    """(line, imported module) for every import statement anywhere in ``source`` (functions
    included) and every ``importlib.import_module("literal")``."""
    base = module if is_package else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base.split(".")[: len(base.split(".")) - node.level + 1]
                target = ".".join(anchor + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                sub = f"{target}.{a.name}"  # `from pkg import submodule`
                found.append((node.lineno, sub if sub in known else target))
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            found.append((node.lineno, node.args[0].value))
    return found


def violations(source: str, module: str, is_package: bool, known: set[str]) -> list[str]:
    src = layer(module)
    if src == "runtime-contract":
        src = "runtime"
    bad = []
    for line, target in imports(source, module, is_package, known):
        dst = layer(target)
        if dst is None or dst in ALLOWED[src] or (dst == "runtime-contract"
                                                 and "runtime" in ALLOWED[src]):
            continue
        bad.append(f"{module}:{line} ({src}) imports {target} ({dst})")
    return bad


def test_imports_point_down_the_stack() -> None:
    files = module_files()
    bad = []
    for module, f in files.items():
        bad += violations(f.read_text(), module, f.name == "__init__.py", set(files))
    assert not bad, "forbidden imports (docs/ARCHITECTURE.md):\n" + "\n".join(bad)


@pytest.mark.parametrize("module, source", [
    ("vgai_world.core.physics", "from vgai_world.render.scene import build_mjcf"),
    ("vgai_world.core.rollout", "def f():\n    import vgai_world.runtime.protocol\n"),
    ("vgai_world.render.renderer", "from vgai_world.runtime import protocol"),
    ("vgai_world.runtime.world_node", "from vgai_world.recording import codec"),
    ("vgai_world.recording.launch", "import vgai.cli"),
    ("vgai_agent.learned", "def f():\n    from vgai_world.render.renderer import RenderConfig\n"),
    ("vgai_agent.node", "from vgai_world.runtime.world_node import WorldNode"),
    ("vgai_train.trainer", "importlib.import_module('vgai.commands.train_cmd')"),
])
def test_the_walk_catches_a_forbidden_import(module: str, source: str) -> None:
    assert violations(source, module, False, set(module_files()))


def test_allowed_imports_pass() -> None:
    known = set(module_files())
    assert not violations("from vgai_world.runtime import protocol as P\n"
                          "from vgai_world.core.controller import Message\n",
                          "vgai_agent.node", False, known)
    assert not violations("def f():\n    from vgai_world.render.renderer import RenderConfig\n",
                          "vgai_train.checkpoint", False, known)


def test_module_map_lists_exactly_the_modules_on_disk() -> None:
    doc = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    listed = set(re.findall(r"^- `([\w/]+\.py)`", doc, flags=re.MULTILINE))
    on_disk = {str(f.relative_to(ROOT)) for f in module_files().values()}
    assert on_disk - listed == set(), "modules missing from docs/ARCHITECTURE.md"
    assert listed - on_disk == set(), "docs/ARCHITECTURE.md lists modules that do not exist"


KNOWN_CYCLES: list[set[str]] = [
    # issue 33's circles still to cut, each a strongly connected set of modules of one package
]
"""Import cycles that exist today. The list only shrinks: a new cycle, or a known one that
grows, fails the test; cutting one fails it too until its entry goes."""


def import_cycles(files: dict[str, Path]) -> list[set[str]]:
    """Strongly connected sets (> 1 module) of the import graph within each package, every
    import counted (module level, in functions, under TYPE_CHECKING)."""
    known = set(files)
    edges: dict[str, set[str]] = {m: set() for m in files}
    for m, f in files.items():
        for _, t in imports(f.read_text(), m, f.name == "__init__.py", known):
            while t and t not in known:  # `from pkg.mod import name` -> pkg.mod
                t = t.rpartition(".")[0]
            if t and t != m and t.split(".")[0] == m.split(".")[0]:
                edges[m].add(t)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[set[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in files:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_beyond_the_known_ones() -> None:
    found = sorted(import_cycles(module_files()), key=sorted)
    assert found == sorted(KNOWN_CYCLES, key=sorted), (
        "import cycles inside a package (lazy imports included):\n"
        + "\n".join(" <-> ".join(sorted(c)) for c in found))


def test_the_cycle_walk_sees_a_lazy_import(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text("import pkg.b\n")
    (tmp_path / "b.py").write_text("def f():\n    from pkg.a import x\n")
    (tmp_path / "c.py").write_text("import pkg.a\n")
    files = {"pkg.a": tmp_path / "a.py", "pkg.b": tmp_path / "b.py", "pkg.c": tmp_path / "c.py"}
    assert import_cycles(files) == [{"pkg.a", "pkg.b"}]
