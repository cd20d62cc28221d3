"""Re-evaluate every shipped checkpoint on all of its card's seeds and compare with the card.

    .venv/bin/python -m bench check_cards                  # every checkpoint in checkpoints/
    .venv/bin/python -m bench check_cards vis-grnn-disk    # one

Prints, per checkpoint, the card's and the re-computed normalized cost (mean and the largest
per-seed difference) and exits 1 if any seed differs by more than 1e-4 (relative). The test
suite checks each card's first seed (tests/train/test_zoo.py); this is the full check.
"""

from __future__ import annotations

import argparse
import json
import sys

from vgai_agent import zoo
from vgai_agent.registry import make_controller
from vgai_train.checkpoint import make_images
from vgai_train.evaluate import evaluate
from vgai_world.core.config import FlockConfig


def check(name: str) -> tuple[float, float, float]:
    path = zoo.resolve(name)
    card = json.loads((path / "card.json").read_text())
    cfg = FlockConfig.from_dict(zoo.read_config(path)["flock"])
    ctrls = [make_controller("centralized", cfg), make_controller(name, cfg)]
    sources = {c.name: (lambda c=c: make_images(c, cfg)) for c in ctrls if c.needs_images}
    _, got = evaluate(cfg, ctrls, card["eval"]["seeds"], sources=sources)
    want = card["eval"]["normalized_cost"][name]["per_seed"]
    have = [r.normalized for r in got.per_seed]
    worst = max(abs(a - b) / b for a, b in zip(have, want, strict=True))
    return sum(want) / len(want), sum(have) / len(have), worst


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", help="checkpoint names (default: all shipped)")
    names = ap.parse_args().names or list(zoo.shipped())
    print(f"# {' '.join(['.venv/bin/python', 'bench/tools/check_cards.py', *sys.argv[1:]])}")
    print(f"{'checkpoint':<16} {'card':>8} {'now':>8} {'max rel diff':>13}")
    bad = 0
    for name in names:
        card, now, worst = check(name)
        bad += worst > 1e-4
        print(f"{name:<16} {card:>8.3f} {now:>8.3f} {worst:>13.1e}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
