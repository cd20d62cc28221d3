"""Rendering benchmark: N drones x 4 cameras per swarm step, naive vs SwarmRenderer, same run.

    .venv/bin/python -m bench render [--n 50] [--steps 3] [--env plain|mountain]

naive: one ``mujoco.Renderer`` and, per camera, ``update_scene`` + ``render()`` (what a first
version would do), on the same MJCF and textures as SwarmRenderer. Both produce RGB; the
SwarmRenderer figures are also given with grayscale output. Wall time is what a rollout waits;
CPU time (all threads of this process) is steadier on a shared machine; the methods take
turns step by step and the best and median steps are printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

# before mujoco loads (naive uses mujoco.Renderer, whose backend mujoco fixes on import);
# the same defaults as vgai_world/render/glenv.py
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "2")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from vgai_world.core.config import FlockConfig  # noqa: E402
from vgai_world.core.init import sample_initial_state  # noqa: E402
from vgai_world.render.renderer import PRESETS, RenderConfig, SwarmRenderer  # noqa: E402
from vgai_world.render.scene import CAMERA_ORDER, apply_procedural_textures, build_mjcf  # noqa: E402


def trajectory(n: int, steps: int, seed: int = 0) -> list[np.ndarray]:
    """Positions of a swarm drifting at its initial velocities (one per step, T_s = 0.01)."""
    init = sample_initial_state(FlockConfig(n=n), seed)
    return [init.positions + t * 0.01 * init.velocities for t in range(steps + 1)]


def timed(fns: dict, frames: list[np.ndarray]) -> dict[str, tuple[float, float, float]]:
    """name -> (best wall, median wall, median cpu) seconds per step over frames[1:].

    The methods take turns step by step, so that other jobs on a shared machine slow them
    alike; the best step is the least disturbed one.
    """
    for fn in fns.values():
        fn(frames[0])  # warm-up
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for p in frames[1:]:
        for name, fn in fns.items():
            w0, c0 = time.perf_counter(), time.process_time()
            fn(p)
            wall[name].append(time.perf_counter() - w0)
            cpu[name].append(time.process_time() - c0)
    return {k: (min(wall[k]), float(np.median(wall[k])), float(np.median(cpu[k]))) for k in fns}


def naive_step_fn(n: int, h: int, w: int, env: str):
    model = mujoco.MjModel.from_xml_string(build_mjcf(n, w, h, env))
    apply_procedural_textures(model, env)
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, h, w)
    cams = [f"drone{i}_cam{c}" for i in range(n) for c in CAMERA_ORDER]

    def step(p: np.ndarray) -> np.ndarray:
        data.qpos[:] = p.reshape(-1)
        mujoco.mj_forward(model, data)
        out = []
        for c in cams:
            renderer.update_scene(data, camera=c)
            out.append(renderer.render())
        return np.stack(out)

    return step, renderer


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--steps", type=int, default=10, help="timed steps (after a warm-up)")
    ap.add_argument("--env", default="plain", choices=("plain", "mountain"))
    args = ap.parse_args()
    frames = trajectory(args.n, args.steps)
    views = 4 * args.n
    print(f"# {time.strftime('%Y-%m-%d %H:%M')} {platform.node()} {os.cpu_count()} cpus, "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}, LP_NUM_THREADS="
          f"{os.environ.get('LP_NUM_THREADS')}, load avg {os.getloadavg()[0]:.1f}")
    print(f"# command: .venv/bin/python -m bench render --n {args.n} --steps {args.steps} "
          f"--env {args.env}")
    print(f"{'resolution':>10} {'method':>19} {'best s/step':>11} {'img/s':>6} "
          f"{'median s/step':>13} {'img/s':>6} {'cpu s/step':>10} {'speed-up best/median':>20}")
    for preset in ("paper", "default"):
        h, w = PRESETS[preset]
        step, renderer = naive_step_fn(args.n, h, w, args.env)
        fast = {gray: SwarmRenderer(args.n, RenderConfig(width=w, height=h, env=args.env,
                                                         gray=gray)) for gray in (False, True)}
        res = timed({"naive Renderer": step, "SwarmRenderer rgb": fast[False].render,
                     "SwarmRenderer gray": fast[True].render}, frames)
        renderer.close()
        for r in fast.values():
            r.close()
        nb, nm, _ = res["naive Renderer"]
        for name, (best, med, cpu) in res.items():
            print(f"{f'{h}x{w}':>10} {name:>19} {best:11.3f} {views / best:6.0f} {med:13.3f} "
                  f"{views / med:6.0f} {cpu:10.3f} {nb / best:9.2f}x /{nm / med:5.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
