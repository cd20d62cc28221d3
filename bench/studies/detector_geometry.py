"""How well the shipped detector's boxes read as neighbours' positions: one neighbour alone in
the sky, every 7.5 deg of bearing and at several distances.

For each distance, split by how close the bearing is to a seam between two views (±45, ±135
deg): how often exactly one detection is found, how often the drone is split into several, and
for the single detections the median and worst range error (|range read / true - 1|) and the
worst bearing error. The range is read from the box's width (``DRONE_WIDTH``), the bearing
from its column (``box_offsets``).

    MUJOCO_GL=egl .venv/bin/python -m bench detector_geometry
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import torch

import vgai_world.render  # noqa: F401  (MUJOCO_GL default before mujoco loads)
from vgai_agent.models.detector import VIEWS, DetectorFrontEnd
from vgai_world.render.renderer import RenderConfig, SwarmRenderer

SEAMS = (45.0, 135.0, -45.0, -135.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--distances", default="0.6,0.8,1.0,1.25,1.5,2.0,2.5,3.0")
    ap.add_argument("--seam", type=float, default=10.0, help="deg from a seam counted 'near'")
    args = ap.parse_args()
    torch.set_num_threads(1)
    dists = [float(d) for d in args.distances.split(",")]
    fe = DetectorFrontEnd((36, 64 * VIEWS), 36)
    rows = []
    with SwarmRenderer(2, RenderConfig(width=64, height=36)) as r:
        for bearing in np.arange(-180.0, 180.0, 7.5):
            b = math.radians(bearing)
            for dist in dists:
                pos = np.array([[0.0, 0.0], [dist * math.cos(b), dist * math.sin(b)]])
                g = fe.geometry_frame_features(torch.from_numpy(r.render(pos)[:1]))[0].numpy()
                est = -g[:2]  # r = own position - the neighbour's
                seen = math.degrees(math.atan2(est[1], est[0]))
                seam = min(abs((bearing - s + 180) % 360 - 180) for s in SEAMS)
                rows.append((dist, seam < args.seam, int(g[6]),
                             abs(np.linalg.norm(est) / dist - 1),
                             abs((seen - bearing + 180) % 360 - 180)))
    print(f"# {' '.join(sys.argv)}")
    print("| bearing | distance (m) | one detection | split | range error median / max | "
          "bearing error max (deg) |")
    print("|---|---|---|---|---|---|")
    for near in (False, True):
        for dist in dists:
            at = [x for x in rows if x[0] == dist and x[1] == near]
            one = [x for x in at if x[2] == 1]
            rng = (f"{np.median([x[3] for x in one]):.2f} / {max(x[3] for x in one):.2f}"
                   if one else "—")
            brg = f"{max(x[4] for x in one):.1f}" if one else "—"
            print(f"| {'within' if near else 'over'} {args.seam:g} deg of a seam | {dist:g} | "
                  f"{len(one)}/{len(at)} | {sum(x[2] > 1 for x in at)} | {rng} | {brg} |")


if __name__ == "__main__":
    main()
