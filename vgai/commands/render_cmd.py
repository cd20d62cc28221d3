"""Render what one drone sees: its four labelled camera views and a top-down map of the swarm.

    vgai render --n 50 --seed 0 --agent 3 --env plain --out views.png
    vgai render --agent 3 --env mountain --degrade noise --out noisy.png

The sheet shows the drone's strip (views in CAMERA_ORDER, each labelled with its camera and
azimuth range), a tick with the agent number above each view where a neighbour's centre
should appear (within --mark-radius metres), and a map (+x right, +y up) with every agent
numbered, this drone's four camera sectors shaded in the colours of the view labels, and the
communication radius. Agents of the map are at the initial state of episode --seed.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from vgai.cli_config import (
    add_config_args,
    add_config_file_args,
    config_from_args,
    flock_config,
    print_config,
)
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.render.render_config import PRESETS, RenderConfig

# BGR colours of the cameras, in CAMERA_ORDER (front_left, front, front_right, rear)
CAM_COLORS = ((60, 160, 255), (60, 200, 60), (230, 120, 40), (200, 60, 200))
MAP_SIZE = 640


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--agent", type=int, default=0, help="which drone's views (default 0)")
    sizes = ", ".join(f"{k} ({h}x{w})" for k, (h, w) in PRESETS.items())
    parser.add_argument("--preset", default="paper", choices=tuple(PRESETS),
                        help=f"camera resolution preset, height x width per camera. Default: "
                             f"paper (144x256, the paper's). Presets: {sizes}; the one named "
                             f"'default' is RenderConfig's CPU default, not this command's. "
                             f"--width / --height override it")
    parser.add_argument("--mark-radius", type=float, default=2.5,
                        help="tick neighbours within this many metres above the views")
    parser.add_argument("--out", type=Path, default=Path("views.png"), help="PNG to write")
    add_config_file_args(parser, ("flock", "render"), ignore=("train", "image_shape"))
    add_config_args(parser, FlockConfig)
    add_config_args(parser, RenderConfig, title="RenderConfig ([render] section of --config)",
                    defaults={"width": "--preset's", "height": "--preset's",
                              "gray": "false: colour, --gray for what the CNN sees",
                              "degrade_seed": "--seed"})


def run(args: argparse.Namespace) -> int:
    import cv2

    from vgai_world.core.init import sample_initial_state
    from vgai_world.render.renderer import SwarmRenderer

    cfg = flock_config(args)
    h, w = PRESETS[args.preset]
    rc = config_from_args(args, RenderConfig, base={"width": w, "height": h, "gray": False,
                                                    "degrade_seed": cfg.seed})
    if args.print_config:
        print_config(cfg, rc)
        return 0
    if not 0 <= args.agent < cfg.n:
        raise ConfigError(f"agent={args.agent}: pick a drone in [0, n-1={cfg.n - 1}]")
    pos = sample_initial_state(cfg).positions
    with SwarmRenderer(cfg.n, rc) as r:
        strip = r.render_agent(pos, args.agent)
    if strip.ndim == 2:
        strip = cv2.cvtColor(strip, cv2.COLOR_GRAY2RGB)
    sheet = contact_sheet(strip[..., ::-1].copy(), pos, args.agent, rc.width, cfg.radius,
                          args.mark_radius, f"agent {args.agent} of {cfg.n}, seed {cfg.seed}, "
                          f"env {rc.env}, degrade {rc.degrade}, {rc.height}x{rc.width} per camera")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), sheet):
        raise ConfigError(f"could not write {args.out}; use a path ending in .png")
    print(f"wrote {args.out} ({sheet.shape[1]}x{sheet.shape[0]})")
    return 0


def contact_sheet(strip_bgr: np.ndarray, pos: np.ndarray, agent: int, width: int,
                  radius: float, mark_radius: float, title: str) -> np.ndarray:
    """The labelled strip, with neighbour ticks above it, over the top-down map."""
    import cv2

    from vgai_world.render.renderer import project
    from vgai_world.render.scene import CAMERA_ORDER, CAMERA_YAW_DEG

    scale = max(1, math.ceil(256 / width))  # small presets are enlarged to be legible
    views = cv2.resize(strip_bgr, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    vw = width * scale
    band = 70
    top = np.full((band, views.shape[1], 3), 255, np.uint8)
    for k, cam in enumerate(CAMERA_ORDER):
        yaw = CAMERA_YAW_DEG[cam]
        label = f"{cam} ({yaw + 45:+.0f} .. {yaw - 45:+.0f} deg)"
        cv2.rectangle(top, (k * vw, 0), ((k + 1) * vw - 1, 18), CAM_COLORS[k], -1)
        cv2.putText(top, label, (k * vw + 4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        cv2.line(views, (k * vw, 0), (k * vw, views.shape[0] - 1), (255, 255, 255), 1)
    others = [j for j in range(len(pos)) if j != agent]
    rel = pos[others] - pos[agent]
    dist = np.linalg.norm(rel, axis=1)
    cams, cols, _ = project(rel, width)
    marks = sorted((t for t in zip(others, cams, cols, dist, strict=True) if t[3] <= mark_radius),
                   key=lambda t: t[1] * width + t[2])
    for n, (j, k, c, _) in enumerate(marks):
        x = int(round(k * vw + c * scale))
        cv2.line(top, (x, band - 10), (x, band - 1), CAM_COLORS[k], 2)
        # labels alternate between two rows so that close neighbours stay readable
        cv2.putText(top, str(j), (x - 6, band - 14 - 12 * (n % 2)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.35, (0, 0, 0), 1)
    cv2.putText(top, f"ticks: where neighbours within {mark_radius:g} m should appear", (4, 32),
                cv2.FONT_HERSHEY_SIMPLEX, 0.4, (80, 80, 80), 1)
    tdmap = top_down_map(pos, agent, radius, views.shape[1])
    head = np.full((24, views.shape[1], 3), 255, np.uint8)
    cv2.putText(head, title, (4, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    return np.concatenate([head, top, views, tdmap], axis=0)


def top_down_map(pos: np.ndarray, agent: int, radius: float, width: int) -> np.ndarray:
    """Map of the swarm (+x right, +y up), agent numbers, the drone's camera sectors."""
    import cv2

    from vgai_world.render.scene import CAMERA_ORDER, CAMERA_YAW_DEG

    size = min(MAP_SIZE, width)
    img = np.full((size, width, 3), 255, np.uint8)
    lo, hi = pos.min(axis=0) - 0.5, pos.max(axis=0) + 0.5
    span = float(max(hi - lo))
    px = (size - 40) / span
    centre = (lo + hi) / 2

    def to_px(p: np.ndarray) -> tuple[int, int]:
        return (int(round(width / 2 + (p[0] - centre[0]) * px)),
                int(round(size / 2 - (p[1] - centre[1]) * px)))

    a = to_px(pos[agent])
    reach = int(2 * size)
    overlay = img.copy()
    for k, cam in enumerate(CAMERA_ORDER):
        yaw = CAMERA_YAW_DEG[cam]
        pts = [a]
        for t in np.linspace(yaw - 45, yaw + 45, 9):
            pts.append((int(a[0] + reach * math.cos(math.radians(t))),
                        int(a[1] - reach * math.sin(math.radians(t)))))
        cv2.fillPoly(overlay, [np.array(pts, np.int32)], CAM_COLORS[k])
        lx = int(a[0] + 60 * math.cos(math.radians(yaw)))
        ly = int(a[1] - 60 * math.sin(math.radians(yaw)))
        cv2.putText(overlay, cam, (lx - 30, ly), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    img = cv2.addWeighted(overlay, 0.25, img, 0.75, 0)
    cv2.circle(img, a, int(radius * px), (120, 120, 120), 1)
    for j, p in enumerate(pos):
        q = to_px(p)
        cv2.circle(img, q, 5 if j != agent else 7, (0, 0, 0) if j != agent else (0, 0, 255), -1)
        cv2.putText(img, str(j), (q[0] + 6, q[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1)
    bar = int(round(px))  # 1 m scale bar
    cv2.line(img, (10, size - 12), (10 + bar, size - 12), (0, 0, 0), 2)
    cv2.putText(img, "1 m", (14 + bar, size - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.putText(img, f"+x ->, +y up; grey circle: link radius {radius:g} m", (10, 16),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    return img
