"""Which of the published code's two loops gives the paper's position-based 4.13.

    .venv/bin/python -m bench published_code_setting --seeds 20

The published repository (VITA-Group/VGAI) has two loops around the same controller:

* its offline model (``problems/flocking.py``: the expert, the features, the cost): Euler
  steps of T_s = 0.01 s with 0.1 u in the velocity update. vgai's ``--dynamics
  published-code`` reproduces it; the first rows below are that setting.
* the AirSim loop that produced the paper's vision data and tests: states read from AirSim
  and divided by 6, the command v + u dt with dt = 1/7.5 s sent as a velocity, no 0.1 gain.
  The plant there is AirSim's multirotor tracking velocity commands, which no double
  integrator stands in for. The last rows idealise it (the command is reached at once, held
  for dt): the expert's consensus gain per step is then N dt = 6.7 > 2, so the idealised
  centralized loop is unstable and the ratio says nothing about the paper's tables.

It changes nothing in vgai: the AirSim rows are a stand-alone loop over vgai's controllers.
"""

from __future__ import annotations

import argparse

import numpy as np

from vgai_agent.local import LocalController
from vgai_world.core.config import FlockConfig
from vgai_world.core.cost import velocity_spread
from vgai_world.core.expert import CentralizedController, centralized_action, local_action
from vgai_world.core.graph import disk_edges
from vgai_world.core.init import sample_initial_state
from vgai_world.core.rollout import rollout

AIRSIM_DT = 1.0 / 7.5
"""The published AirSim loop's measured control period (s)."""


def airsim_idealised(cfg: FlockConfig, seed: int, local: bool) -> float:
    """Cost (t = 0..T-1) of the idealised AirSim loop in its scaled units: the published
    expert or position-based controller, v <- v + u dt, r <- r + v dt, no saturation."""
    st = sample_initial_state(cfg, seed)
    r, v = st.positions.copy(), st.velocities.copy()
    cost = 0.0
    with np.errstate(all="ignore"):
        for _ in range(cfg.steps):
            cost += float(velocity_spread(v))
            if local:
                u = local_action(r, v, disk_edges(r, cfg.radius), cfg.cutoff, "tanner",
                                 cfg.grad_scale)
            else:
                u = centralized_action(r, v, cfg.cutoff, "tanner", cfg.grad_scale)
            v = v + u * AIRSIM_DT
            r = r + v * AIRSIM_DT
            if not np.isfinite(v).all() or np.abs(v).max() > 1e6:
                return float("inf")
    return cost


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=1000)
    a = ap.parse_args()
    seeds = range(a.seed0, a.seed0 + a.seeds)
    print(f"{'loop':<44} {'comm':>5} {'local / central':>16}")
    for dyn in ("paper", "published-code"):
        for comm in ("disk", "knn"):
            cfg = FlockConfig(dynamics=dyn, comm=comm)
            r = []
            for s in seeds:
                init = sample_initial_state(cfg, s)
                c = rollout(cfg, CentralizedController.from_config(cfg), seed=s, init=init)
                lo = rollout(cfg, LocalController.from_config(cfg), seed=s, init=init)
                r.append(lo.cost / c.cost)
            print(f"{'--dynamics ' + dyn:<44} {comm:>5} {np.mean(r):>9.2f} ± {np.std(r):.2f}")
    # the AirSim loop's initial state in its scaled units: per-agent speeds up to
    # 0.075 v_init and the offline spacing rules; its bias reaches 0.3 * 3.0 (the pickled
    # v_bias), here only 0.075 v_init: a flock-wide offset, it cannot make an unstable
    # consensus stable
    cfg = FlockConfig(dynamics="published-code", v_init=0.075 * 3.0)
    cen = [airsim_idealised(cfg, s, local=False) for s in seeds]
    loc = [airsim_idealised(cfg, s, local=True) for s in seeds]
    div = sum(not np.isfinite(c) for c in cen)
    ratio = [lo / c for lo, c in zip(loc, cen, strict=True) if np.isfinite(c) and c > 0]
    shown = f"{np.mean(ratio):.2f}" if ratio else "n/a"
    print(f"{'AirSim loop, idealised (dt = 1/7.5 s, gain 1)':<44} {'disk':>5} {shown:>16}"
          f"  (expert diverged on {div}/{len(cen)} seeds)")


if __name__ == "__main__":
    main()
