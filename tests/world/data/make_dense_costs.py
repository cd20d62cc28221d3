"""Write dense_costs.json: the numbers of the dense (N, N) implementation at small N, which the
sparse one must reproduce (tests/world/test_sparse_equivalence.py).

Generated at commit b16c346 (the last dense one) with

    git archive b16c346 | tar -x -C /tmp/vgai_head
    PYTHONPATH=/tmp/vgai_head python tests/world/data/make_dense_costs.py \
        tests/world/data/dense_costs.json

A learned controller's float32 sums round differently on another CPU, and an unstable flock
(the adjacency-GSO cases) amplifies that into a different trajectory: its numbers hold on the
CPU that wrote them only. dense_costs.json was written on an "Intel(R) Xeon(R) Processor"
(``GOLDEN_CPU``); for another CPU the dense tree records the learned cases in
dense_costs_by_cpu.json under its model name, which the test then uses there:

    PYTHONPATH=/tmp/vgai_head python tests/world/data/make_dense_costs.py --by-cpu \
        tests/world/data/dense_costs_by_cpu.json

Only APIs present before and after the change are used (rollout, run_agents, make_controller,
LearnedController, Trajectory.adj/reach, BusRun.status), so it runs on either tree; run on the
sparse tree it must print the same numbers (up to float rounding).
"""

from __future__ import annotations

import json
import sys

import numpy as np
import torch

from vgai_agent.learned import LearnedController, load_checkpoint
from vgai_agent.local import LocalController
from vgai_agent.registry import make_controller
from vgai_train.ship import machine
from vgai_world.core.bus import run_agents
from vgai_world.core.config import FlockConfig
from vgai_world.core.expert import CentralizedController
from vgai_world.core.links.model import LinkModelConfig
from vgai_world.core.rollout import rollout

LINKS_ON = {"delay": {"enabled": True, "jitter": "uniform", "jitter_steps": 2},
            "medium": {"enabled": True, "slots": 6},
            "pathloss": {"enabled": True, "tx_power_dbm": -40.0}}


GOLDEN_CPU = "Intel(R) Xeon(R) Processor"
"""The CPU model that wrote dense_costs.json."""


def cpu_model() -> str:
    """This machine's CPU model name, as the checkpoint cards record it (``ship.machine``,
    present in the dense tree too)."""
    return machine()["cpu"]


def is_learned(controller_name: str) -> bool:
    return controller_name not in ("centralized", "local")


def cases():
    """(name, FlockConfig kwargs, controller, seeds, extra)."""
    out = []
    for c in ("centralized", "local", "dagnn-disk", "grnn-disk"):
        out.append((f"disk/{c}", {}, c, [1000, 1001, 1002, 1003], {}))
    for sym in ("none", "union", "mutual"):
        for c in ("local", "dagnn-disk", "grnn-disk"):
            out.append((f"knn-{sym}/{c}", {"comm": "knn", "k_nn": 6, "knn_symmetry": sym}, c,
                        [1000, 1001, 1002], {}))
    for c in ("dagnn-disk", "grnn-disk"):
        out.append((f"disk-adjacency-gso/{c}", {}, c, [1000, 1001], {"gso": "adjacency"}))
        out.append((f"knn-adjacency-gso/{c}", {"comm": "knn", "k_nn": 6}, c, [1000],
                    {"gso": "adjacency"}))
    for c in ("local", "dagnn-disk"):
        out.append((f"disk-loss/{c}", {"loss": 0.1}, c, [1000, 1001], {}))
    for c in ("centralized", "local", "dagnn-disk"):
        out.append((f"n75/{c}", {"n": 75}, c, [1000, 1001], {}))
    out.append(("budget/local", {}, "local", [1000], {"budget": 200}))
    out.append(("links-on/local-bus", {"n": 20, "link_model": LINKS_ON}, "local", [1000, 1001],
                {"bus": True}))
    return out


def controller(name, cfg, extra):
    if name == "centralized":
        return CentralizedController(cfg.rho, cfg.potential)
    if name == "local":
        return LocalController(cfg.rho, cfg.potential, cfg.ts)
    if "gso" in extra:
        policy, meta = load_checkpoint(f"checkpoints/{name}")
        return LearnedController(policy, meta["train"]["arch"], extra["gso"], cfg.ts, meta)
    return make_controller(name, cfg)


def main(path, by_cpu=False):
    # the learned controllers' float32 sums run in a thread-count-dependent order, and a flock
    # amplifies that: one thread, as in the agent processes and the test
    torch.set_num_threads(1)
    doc = {}
    for name, kw, cname, seeds, extra in cases():
        if by_cpu and not is_learned(cname):
            continue
        kw = dict(kw)
        if "link_model" in kw:
            kw["link_model"] = LinkModelConfig.from_dict(kw["link_model"])
        cfg = FlockConfig(**kw)
        ctrl = controller(cname, cfg, extra)
        rows = []
        for seed in seeds:
            if extra.get("bus"):
                bus = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], seed=seed)
                tr = bus.trajectory
                hist = np.bincount(bus.status.ravel(), minlength=9).tolist()
                counters = bus.counters
            else:
                tr = rollout(cfg, ctrl, seed=seed, budget_bytes=extra.get("budget", 0))
                hist, counters = None, None
            rows.append({"seed": seed, "cost": tr.cost,
                         "final_positions": tr.positions[-1].tolist(),
                         "heard": int(tr.adj.sum()), "reach": int(tr.reach.sum()),
                         "status_hist": hist, "counters": counters})
        doc[name] = rows
        print(name, [round(r["cost"], 6) for r in rows], flush=True)
    if by_cpu:  # merged under this CPU's name with the other CPUs' records
        try:
            with open(path) as f:
                doc = {**json.load(f), cpu_model(): doc}
        except FileNotFoundError:
            doc = {cpu_model(): doc}
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)


if __name__ == "__main__":
    if sys.argv[1] == "--by-cpu":
        main(sys.argv[2], by_cpu=True)
    else:
        main(sys.argv[1])
