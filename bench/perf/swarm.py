"""Distributed runtime vs in-process rollout: steps/s for the same episode, and the radio's cost.

    .venv/bin/python -m bench swarm                  # local N = 8, 50; vision N = 8, 50
    .venv/bin/python -m bench swarm --no-vision --steps 100

For each (controller, N): the in-process ``rollout`` (best of --repeats) and one ``vgai swarm
--json`` run (its world's step loop, so process start-up is reported apart as wall time), both
on seed 0; plus the radio's pure relay time (``Radio.relay``, no transport) per step. The vision
controller is vis-grnn with untrained weights in the ci preset's shapes (timing does not depend
on the weights) and renders with the default RenderConfig unless --render-ci. The in-process
rollout runs torch on one thread (--inproc-threads): on this 2-core machine two threads made it
5x slower, so one is its best setting; agent hosts pin torch to one thread too.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vgai_agent.local import LocalController
from vgai_world.core.config import FlockConfig
from vgai_world.core.init import sample_initial_state
from vgai_world.core.radio import Radio
from vgai_world.core.rollout import rollout

ROOT = Path(__file__).resolve().parents[2]


def inproc(cfg: FlockConfig, make, images, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        ctrl = make()
        t0 = time.perf_counter()
        rollout(cfg, ctrl, seed=0, images=images)
        best = min(best, time.perf_counter() - t0)
    return cfg.steps / best


def swarm(cfg: FlockConfig, controller: str, hosts: int, ckpt: Path | None) -> dict:
    argv = [sys.executable, "-m", "vgai", "swarm", "--n", str(cfg.n), "--steps",
            str(cfg.steps), "--seed", "0", "--controller", controller, "--hosts", str(hosts),
            "--json"]
    if ckpt is not None:
        argv += ["--checkpoint", str(ckpt)]
    out = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=900)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout)


def relay_us(cfg: FlockConfig, payload: int = 6) -> float:
    radio = Radio(cfg, 0)
    pos = sample_initial_state(cfg, 0).positions
    t0 = time.perf_counter()
    for t in range(cfg.steps):
        radio.relay(t, pos)
        for j in range(cfg.n):
            radio.submit(j, t, np.zeros(payload))
    return (time.perf_counter() - t0) / cfg.steps * 1e6


def vision_checkpoint(tmp: Path, render_ci: bool) -> Path:
    import torch

    from vgai_agent.models.policy import build_policy
    from vgai_train.config import preset
    from vgai_world.render.renderer import RenderConfig, make_image_source

    flock, train, render = preset("ci", "vis-grnn")
    if not render_ci:
        render = {}
    img = make_image_source(flock, RenderConfig(**render))(sample_initial_state(flock, 0).positions)
    torch.manual_seed(0)
    policy = build_policy("vis-grnn", train.model_dict(), tuple(img.shape[1:]))
    (tmp / "config.json").write_text(json.dumps({"flock": flock.to_dict(), "train": train.to_dict(),
                                                 "render": render,
                                                 "image_shape": list(img.shape[1:])}))
    torch.save(policy.state_dict(), tmp / "model.pt")
    return tmp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ns", default="8,50")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--vision-steps", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hosts", type=int, default=os.cpu_count() or 2,
                    help="agent-host processes (default: CPU cores, as vgai swarm)")
    ap.add_argument("--no-vision", action="store_true")
    ap.add_argument("--render-ci", action="store_true", help="ci preset's 16x12 images")
    ap.add_argument("--inproc-threads", type=int, default=1, help="torch threads in-process")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(args.inproc_threads)
    print(f"# {time.strftime('%Y-%m-%d')} {platform.machine()} {os.cpu_count()} cores, "
          f"hosts={args.hosts}")
    print("| controller | N | steps | in-process steps/s (ms/step) | swarm steps/s (ms/step) | "
          "swarm / in-process time per step | swarm radio ms/step | swarm obs ms/step "
          "(render + publish) | swarm wait ms/step | pure relay us/step | swarm wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = [("local", None)]
    tmp = Path(tempfile.mkdtemp(prefix="bench_swarm_"))
    if not args.no_vision:
        rows.append(("vis-grnn", vision_checkpoint(tmp, args.render_ci)))
    for name, ckpt in rows:
        for n in [int(x) for x in args.ns.split(",")]:
            steps = args.steps if ckpt is None else args.vision_steps
            cfg = FlockConfig(n=n, steps=steps, seed=0)
            images = None
            if ckpt is None:
                def make(cfg=cfg):
                    return LocalController(cfg.rho, cfg.potential, cfg.ts)
            else:
                from vgai_agent.registry import make_controller
                from vgai_train.checkpoint import make_images

                def make(cfg=cfg, ckpt=ckpt, name=name):
                    return make_controller(name, cfg, checkpoint=ckpt)
                images = make_images(make(), cfg)
            ip = inproc(cfg, make, images, args.repeats if ckpt is None else 2)
            doc = swarm(cfg, name, min(args.hosts, n), ckpt)
            sw = doc["steps_per_s"]
            print(f"| {name} | {n} | {steps} | {ip:.1f} ({1e3 / ip:.1f}) | {sw:.1f} "
                  f"({1e3 / sw:.1f}) | {ip / sw:.2f}x | "
                  f"{doc['relay_ms_mean']:.3f} | {doc['obs_ms_mean']:.2f} | "
                  f"{doc['wait_ms_mean']:.2f} | {relay_us(cfg):.0f} | {doc['wall_s']:.1f} |",
                  flush=True)


if __name__ == "__main__":
    main()
