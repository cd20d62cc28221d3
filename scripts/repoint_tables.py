"""Point the published tables' weights at the copies every checkout has.

    python scripts/repoint_tables.py            # rewrite docs/experiments/*/table-*.json
    python scripts/repoint_tables.py --check    # list what would change, change nothing

A table names the weights of each cell as they were when it was scored: often a run in
runs/experiments/..., which only the machine that trained it has. Once such a run ships as a
cell (``vgai experiment --ship``, ``shipped.ship_cell``) its weights are in git under
checkpoints/experiments/<setting>/<the run's folder name>/. This rewrites every weights path
of a published table (a cell's ``checkpoint``, ``cnn_from``, ``policy_from`` and each training
seed's ``checkpoint``) that is a run on this machine to that shipped cell, but only where the
two model.pt files are byte-identical, so the table's numbers still belong to the weights it
names. Scores, sources and the Markdown stay as they are; a path it cannot verify (its run is
gone from this machine) it reports and leaves.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIELDS = ("checkpoint", "cnn_from", "policy_from")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def shipped_copy(ref: str, dynamics: str, root: Path = ROOT) -> str | None:
    """The zoo's byte-identical copy of the run (or its model.pt) that ``ref`` names, as a
    repository-relative path of the same form, or None."""
    path = Path(ref)
    weights = path.name == "model.pt"
    run = path.parent if weights else path
    if not ref.startswith("runs/") or not (root / run / "model.pt").is_file():
        return None
    cell = Path("checkpoints") / "experiments" / dynamics / run.name
    if not (root / cell / "model.pt").is_file():
        return None
    if _sha(root / run / "model.pt") != _sha(root / cell / "model.pt"):
        return None
    return str(cell / "model.pt") if weights else str(cell)


def repoint(doc: dict, root: Path = ROOT) -> tuple[list[str], list[str]]:
    """Rewrite ``doc`` (a table's JSON) in place: (what changed, runs/ paths left as they are)."""
    changed, left = [], []
    dyn = doc["dynamics"]

    def visit(entry: dict, where: str) -> None:
        for key in FIELDS:
            ref = entry.get(key)
            if not isinstance(ref, str) or not ref.startswith("runs/"):
                continue
            new = shipped_copy(ref, dyn, root)
            if new is None:
                left.append(f"{where} {key}: {ref}")
            else:
                entry[key] = new
                changed.append(f"{where} {key}: {ref} -> {new}")

    for cell in doc["cells"]:
        where = f"{cell['row']} {cell['comm']} {cell['value']}"
        visit(cell, where)
        for e in cell.get("per_seed") or []:
            visit(e, f"{where} seed {e.get('seed')}")
    return changed, left


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "experiments")
    ap.add_argument("--check", action="store_true", help="report only")
    args = ap.parse_args()
    for pub in sorted(args.docs.glob("*/table-*.json")):
        doc = json.loads(pub.read_text())
        changed, left = repoint(doc)
        for line in changed:
            print(f"{pub.relative_to(ROOT)}: {line}")
        for line in left:
            print(f"{pub.relative_to(ROOT)}: left (no verified shipped copy) {line}",
                  file=sys.stderr)
        if changed and not args.check:
            pub.write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
