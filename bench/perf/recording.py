"""Recorder write throughput at vision message sizes: N agents' obs (camera strip) per step.

    .venv/bin/python -m bench recording --n 50 --steps 10 --preset default

Measures RunWriter.write (decode, JSON document, foxglove.RawImage, zstd chunking) on synthetic
payloads, so it isolates the recorder from rendering and Zenoh.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from vgai_world.core.controller import AgentObs
from vgai_world.recording.writer import RunWriter
from vgai_world.render.renderer import PRESETS
from vgai_world.runtime import protocol as P


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--preset", default="default", choices=sorted(PRESETS))
    ap.add_argument("--compression", default="zstd")
    ap.add_argument("--rendered", action="store_true",
                    help="use real MuJoCo camera strips of a sampled initial state (slower)")
    ap.add_argument("--camera-views", action=argparse.BooleanOptionalAction, default=True,
                    help="also each view as its own Foxglove image, as `vgai record` does")
    a = ap.parse_args()
    h, w = PRESETS[a.preset]
    rng = np.random.default_rng(0)
    # Rendered scenes are mostly sky/ground: smooth images with a few objects compress well;
    # uniform noise would be the worst case, so use a smooth gradient plus sparse noise.
    base = np.linspace(0, 255, h * 4 * w * 3).reshape(h, 4 * w, 3).astype(np.uint8)
    rendered = None
    if a.rendered:
        from vgai_world.core.config import FlockConfig
        from vgai_world.core.init import sample_initial_state
        from vgai_world.render.renderer import RenderConfig, make_image_source

        cfg = FlockConfig(n=a.n)
        t0 = time.perf_counter()
        rendered = make_image_source(cfg, RenderConfig(width=w, height=h))(
            sample_initial_state(cfg, 0).positions)
        print(f"rendering one step: {(time.perf_counter() - t0) * 1e3:.0f} ms (incl. set-up)")
    payloads = []
    for t in range(a.steps):
        step = []
        for i in range(a.n):
            if rendered is not None:
                img = rendered[i]
            else:
                img = base.copy()
                img[rng.integers(0, h, 50), rng.integers(0, 4 * w, 50)] = rng.integers(0, 255, 3)
            step.append(P.encode_obs(AgentObs(t, i, rng.normal(size=2), rng.normal(size=2), img)))
        payloads.append(step)
    raw = sum(len(p) for s in payloads for p in s)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.mcap"
        t0 = time.perf_counter()
        with RunWriter(path, "bench", 0.01, compression=a.compression,
                       camera_views=a.camera_views) as wr:
            for t, step in enumerate(payloads):
                for i, p in enumerate(step):
                    wr.write(f"vgai/@v1/bench/agent/{i}/obs", p, publish_ns=t)
        dt = time.perf_counter() - t0
        size = path.stat().st_size
    print(f"N={a.n} preset={a.preset} ({h}x{4 * w}x3 strips): {dt / a.steps * 1e3:.1f} ms/step, "
          f"{raw / dt / 1e6:.0f} MB/s of payload, file {size / raw:.2%} of payload "
          f"({a.compression})")


if __name__ == "__main__":
    main()
