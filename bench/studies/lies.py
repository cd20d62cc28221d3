"""The flock against k lying drones (issue 32): cost with and without the defences.

k of the N agents (drawn per seed) run the honest controller but broadcast a lie about their
own state (``vgai_agent.liars``): ``toward`` (claim to sit 5 cm from the nearest neighbour
heard, issue 32's lie), ``away`` (2 m farther from the neighbours' centroid) or ``random``
(a position within 1 m, a velocity within +-3 m/s, fresh every step); for the GNNs also
``registers`` (a true state, but every learned register set to 1e6, ``MAX_MAGNITUDE``: the
largest value the runtime's decoders pass). The liars still fly on the truth, so the cost
(eq. 2, every agent, normalized as in RESULTS.md: by the centralized expert's on the same
initial state) says what the lie does to the flock. Defences: ``none``; ``plaus`` (the world's
plausibility check, tolerance 0.1, ``--plausibility 0.1``); for the GNN controllers ``trim``
(the trimmed neighbour aggregation, ``trim=1``) and ``clip`` (received registers clipped into
the checkpoint's ``register_bounds.json``, ``clip_registers=True``: the range its messages
took on its training seeds, ``python -m vgai_train.bounds``).

In-process over the radio (``core.bus.run_batches``: every agent's ``AgentBatch``, the liars
wrapped in ``LyingBatch``), the same step loop the world process runs. ``--workers`` runs the
episodes in that many processes (the same numbers: every episode is seeded by its seed);
``--log`` keeps each cost as it comes, seed by seed, and ``--from-log`` tabulates the seeds
finished.
Prints a markdown table and the command behind it::

    .venv/bin/python -m bench lies --seeds 1000:1020 --ks 1,2,5 --workers 2
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch

from vgai_agent.liars import Away, LyingBatch, RandomState, Toward
from vgai_agent.neighbour_state import STATE_LEN
from vgai_agent.registry import make_controller
from vgai_world.core.bus import run_batches
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import agent_batch
from vgai_world.core.rollout import rollout
from vgai_world.runtime.envelope import MAX_MAGNITUDE


def saturated_registers(obs, inbox, payload: np.ndarray) -> np.ndarray:
    """The true state, every learned register after it claimed as ``MAX_MAGNITUDE``."""
    out = np.array(payload, copy=True)
    out[STATE_LEN:] = MAX_MAGNITUDE
    return out


LIES = {"toward": lambda seed: Toward(0.05), "away": lambda seed: Away(2.0),
        "random": lambda seed: RandomState(1.0, 3.0, seed),
        "registers": lambda seed: saturated_registers}
REGISTER_LIES = ("registers",)
"""Lies about learned registers: only for the controllers that send some (not ``local``)."""
TOL = 0.1
OPTIONS = {"none": {}, "plaus": {}, "trim": {"trim": 1}, "clip": {"clip_registers": True}}
"""Controller options of each defence (``plaus`` is the world's, not the controller's)."""


def seeds_arg(text: str) -> list[int]:
    a, b = (int(x) for x in text.split(":"))
    return list(range(a, b))


def liars_of(seed: int, n: int, k: int) -> list[int]:
    return sorted(np.random.default_rng(seed).choice(n, size=k, replace=False).tolist())


def cost(name: str, cfg: FlockConfig, seed: int, k: int, lie: str, defence: str) -> float:
    ctrl = make_controller(name, cfg, **OPTIONS[defence])
    batch = agent_batch(ctrl, range(cfg.n))
    if k:
        batch = LyingBatch(batch, liars_of(seed, cfg.n, k), LIES[lie](seed))
    run = run_batches(cfg, [batch], seed=seed, plausibility=TOL if defence == "plaus" else 0.0)
    return float(run.trajectory.cost) / expert_cost(cfg, seed)


_EXPERT: dict[tuple[int, int], float] = {}


def expert_cost(cfg: FlockConfig, seed: int) -> float:
    """The centralized expert's cost with a perfect radio on the same initial state."""
    key = (cfg.n, seed)
    if key not in _EXPERT:
        _EXPERT[key] = float(rollout(cfg, make_controller("centralized", cfg), seed=seed).cost)
    return _EXPERT[key]


def episode(task: tuple[str, FlockConfig, int, int, str, str]) -> float:
    """One episode of a table cell: (controller, config, seed, k, lie, defence) -> its cost."""
    name, cfg, seed, k, lie, defence = task
    torch.set_num_threads(1)
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    return cost(name, cfg, seed, k, lie, defence)


def table_cells(controllers: list[str], lies: list[str], ks: list[int],
                defences: tuple[str, ...] = tuple(OPTIONS)) -> list[tuple[str, str, int, str]]:
    """(controller, lie, k, defence) of every cell run, in table order. Not run, as they equal
    the no-defence cell: the plausibility check of the honest flock (it drops no honest
    message) and of a register lie (the liar's state is true, and the check reads nothing
    else)."""
    cells: list[tuple[str, str, int, str]] = []
    for name in controllers:
        gnn = name != "local"
        mine = [d for d in defences if gnn or d in ("none", "plaus")]
        cells += [(name, "-", 0, d) for d in mine if d != "plaus"]
        cells += [(name, lie, k, d) for lie in lies if gnn or lie not in REGISTER_LIES
                  for k in ks for d in mine if not (d == "plaus" and lie in REGISTER_LIES)]
    return cells


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--controllers", default="local,grnn-disk,dagnn-disk")
    p.add_argument("--seeds", type=seeds_arg, default=seeds_arg("1000:1005"))
    p.add_argument("--ks", default="1,2,5")
    p.add_argument("--lies", default="toward,away,random,registers")
    p.add_argument("--defences", default=",".join(OPTIONS),
                   help=f"comma list of {', '.join(OPTIONS)} (default all; no defence is "
                        f"always run)")
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--workers", type=int, default=1,
                   help="processes the episodes run in (default 1)")
    p.add_argument("--log", type=Path, default=None,
                   help="append each episode's cost to this JSON-lines file as it finishes "
                        "(seed by seed: every cell of a seed before the next seed); the "
                        "episodes an existing file holds are not run again")
    p.add_argument("--from-log", type=Path, default=None,
                   help="run nothing: the table of the seeds that --log holds for every cell")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    torch.set_num_threads(1)
    cfg = FlockConfig(n=args.n)
    defences = ("none", *[d for d in args.defences.split(",") if d != "none"])
    if unknown := sorted(set(defences) - set(OPTIONS)):
        p.error(f"--defences: unknown {unknown}; known {', '.join(OPTIONS)}")
    cells = table_cells(args.controllers.split(","), args.lies.split(","),
                        [int(k) for k in args.ks.split(",")], defences)
    t0 = time.perf_counter()
    got: dict[tuple[str, str, int, str, int], float] = {}
    if args.from_log is not None:
        for line in args.from_log.read_text().splitlines():
            r = json.loads(line)
            got[(r["controller"], r["lie"], r["k"], r["defence"], r["seed"])] = r["cost"]
        seeds = [s for s in args.seeds if all((*c, s) in got for c in cells)]
    else:
        seeds = args.seeds
        done = set()  # a --log of an interrupted run: its episodes are not run again
        if args.log is not None and args.log.is_file():
            for line in args.log.read_text().splitlines():
                r = json.loads(line)
                got[key := (r["controller"], r["lie"], r["k"], r["defence"], r["seed"])] = (
                    r["cost"])
                done.add(key)
        tasks = [(name, cfg, s, k, lie, d) for s in seeds for name, lie, k, d in cells
                 if (name, lie, k, d, s) not in done]
        import vgai_agent.learned  # noqa: F401  (forked workers then share this one version)

        log_file = None if args.log is None else args.log.open("a")
        with ProcessPoolExecutor(args.workers) as pool:
            for (name, _, s, k, lie, d), c in zip(tasks, pool.map(episode, tasks),
                                                  strict=True):
                got[(name, lie, k, d, s)] = c
                if log_file is not None:
                    log_file.write(json.dumps({"controller": name, "lie": lie, "k": k,
                                               "defence": d, "seed": s, "cost": c}) + "\n")
                    log_file.flush()
        print(f"{len(cells)} cells x {len(seeds)} seeds done at "
              f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)
    rows: dict[tuple[str, str, int], dict[str, list[float]]] = {}
    for name, lie, k, d in cells:
        rows.setdefault((name, lie, k), {})[d] = [got[(name, lie, k, d, s)] for s in seeds]
    print(f"N = {args.n}, {cfg.steps} steps, seeds {seeds}: normalized cost (eq. 2 over every "
          f"agent / the centralized expert's), mean ± std over seeds; plausibility tolerance "
          f"{TOL} m, trim 1, registers clipped into register_bounds.json\n")
    print("| controller | lie | k liars | no defence | plausibility check | trimmed sum | "
          "register clip |")
    print("|---|---|---|---|---|---|---|")

    def cell(v: list[float] | None) -> str:
        return "n/a" if v is None else f"{np.mean(v):.2f} ± {np.std(v):.2f}"

    for (name, lie, k), c in rows.items():
        # not run where it equals no defence (table_cells)
        plaus = c.get("plaus", c["none"] if "plaus" in defences else None)
        print(f"| {name} | {lie} | {k} | {cell(c['none'])} | {cell(plaus)} | "
              f"{cell(c.get('trim'))} | {cell(c.get('clip'))} |")
    print(f"\ncommand: .venv/bin/python -m bench lies "
          f"{shlex.join(sys.argv[1:] if argv is None else argv)}  "
          f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
