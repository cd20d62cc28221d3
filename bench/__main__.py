"""One entry point for bench/: list every script, or run one by its name.

    .venv/bin/python -m bench                      # the list: name, group, what it does
    .venv/bin/python -m bench rollout --n 50 200   # = python -m bench.perf.rollout --n 50 200
    .venv/bin/python -m bench scale_goals          # a shell script: bash bench/perf/scale_goals.sh

Run it from the repository root: ``python -m`` puts the root on ``sys.path``, so no script
patches it. A script is found by its file, ``bench/<group>/<name>.py`` (or ``.sh``): adding one
is adding the file, and its docstring's first line is its entry in the list. An old name with
the ``bench_`` prefix (``bench_rollout``) still finds the script it became.
"""

from __future__ import annotations

import ast
import runpy
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
GROUPS = {"perf": "speed (BENCHMARKS.md)", "studies": "studies (RESULTS.md)",
          "tools": "tools"}


def _summary(path: Path) -> str:
    """The first line of a script's docstring (or of a shell script's first comment)."""
    text = path.read_text()
    if path.suffix == ".sh":
        lines = [ln.lstrip("# ").strip() for ln in text.splitlines()[1:] if ln.startswith("#")]
        return lines[0] if lines else ""
    doc = ast.get_docstring(ast.parse(text)) or ""
    return doc.strip().split("\n\n")[0].replace("\n", " ")


def scripts() -> dict[str, tuple[str, Path, str]]:
    """name -> (group, file, module) for every script, in group then name order."""
    found: dict[str, tuple[str, Path, str]] = {}
    for group in GROUPS:
        for path in sorted((HERE / group).iterdir()):
            if path.suffix in (".py", ".sh") and not path.name.startswith("_"):
                found[path.stem] = (group, path, f"bench.{group}.{path.stem}")
    return dict(sorted(found.items(), key=lambda kv: (list(GROUPS).index(kv[1][0]), kv[0])))


def listing() -> str:
    found = scripts()
    width = max(map(len, found))
    out = ["usage: python -m bench NAME [ARGS]   (python -m bench NAME --help: its flags)"]
    for group, title in GROUPS.items():
        out.append(f"\n{title}:")
        for name, (g, path, _) in found.items():
            if g == group:
                line, room = _summary(path), 96 - width
                out.append(f"  {name:<{width}}  {line if len(line) <= room else line[:room] + '…'}")
    return "\n".join(out)


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help", "list"):
        print(listing())
        return 0
    name, args = argv[0], argv[1:]
    found = scripts()
    if name not in found and name.removeprefix("bench_") in found:
        name = name.removeprefix("bench_")
    if name not in found:
        print(f"python -m bench: no script {name!r}\n\n{listing()}", file=sys.stderr)
        return 2
    _, path, module = found[name]
    if path.suffix == ".sh":
        return subprocess.call(["bash", str(path), *args])
    sys.argv = [str(path), *args]  # run_module sets argv[0] to the file, as running it would
    runpy.run_module(module, run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
