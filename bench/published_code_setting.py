"""How far the published VGAI code's setting moves the position-based controller's ratio.

    .venv/bin/python bench/published_code_setting.py --seeds 20

The paper's eq. (1) applies u directly; the published code's forward model applies 0.1 u (and
charges the cost from t = 0). This script scales both the expert's and the local controller's
actions by a gain and reports the normalized cost of the local controller, with and without
the t = 0 term, for both potentials. It changes nothing in vgai: it only wraps controllers.
"""

from __future__ import annotations

import argparse

import numpy as np

from vgai_agent.local import LocalController
from vgai_world.core.config import FlockConfig
from vgai_world.core.cost import velocity_spread
from vgai_world.core.expert import CentralizedController
from vgai_world.core.rollout import rollout


class Scaled:
    def __init__(self, inner, gain: float) -> None:
        self.inner, self.gain = inner, gain
        self.name, self.needs_images, self.decentralized = inner.name, False, True

    def reset(self, n: int) -> None:
        pass

    def act(self, step):
        return self.gain * self.inner.act(step)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    a = ap.parse_args()
    print(f"{'potential':>9} {'gain':>5} {'local/central (t=1..T)':>24} {'(t=0..T)':>10}")
    for pot in ("paper", "tanner"):
        for gain in (1.0, 0.1):
            cfg = FlockConfig(potential=pot)
            r1, r0 = [], []
            for s in range(a.seeds):
                c = rollout(cfg, Scaled(CentralizedController(cfg.rho, pot), gain), seed=s)
                lo = rollout(cfg, Scaled(LocalController(cfg.rho, pot), gain), seed=s)
                r1.append(lo.cost / c.cost)
                full = velocity_spread(lo.velocities).sum()
                r0.append(full / velocity_spread(c.velocities).sum())
            print(f"{pot:>9} {gain:>5} {np.mean(r1):>24.2f} {np.mean(r0):>10.2f}")


if __name__ == "__main__":
    main()
