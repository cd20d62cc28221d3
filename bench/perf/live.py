"""Step rate of a distributed run with a live view (Rerun, Foxglove) on vs off.

    .venv/bin/python -m bench live                       # N = 8 and 50, 200 steps, 3 repeats
    .venv/bin/python -m bench live --n 8 --steps 100 --repeats 1
    .venv/bin/python -m bench live --n 50 --views off foxglove      # the Foxglove view only

Each configuration runs ``vgai swarm --json`` (local controller, seed 0) in turn without a view,
with ``--viz serve:PORT`` plus a connected client (``rerun --save``, no display), and with
``--foxglove PORT`` plus a WebSocket client that subscribes to every channel the server
advertises (so the server encodes and ships every document of every step), so the live viewer
really works; the figure is the world's step loop (steps/s from its summary), best and median
over the repeats. The viewer is a separate subscriber process: what it costs the run is CPU it
takes from the world and the agents on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from vgai_world.recording.live import rerun_binary
from vgai_world.runtime.transport import free_port

ROOT = Path(__file__).resolve().parents[2]
RERUN = rerun_binary() or "rerun"
"""The native binary, not the `rerun` wrapper script (stopping the wrapper leaves it behind)."""
VIEWS = ("off", "rerun", "foxglove")


def foxglove_client(port: int, got: dict[str, int], stop: threading.Event) -> None:
    """Connect (retrying until the server listens), subscribe to every advertised channel,
    count the frames and bytes received until the server closes."""
    from websockets.sync.client import connect

    while not stop.is_set():
        try:
            ws = connect(f"ws://127.0.0.1:{port}", open_timeout=5, max_size=None,
                         subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"])
            break
        except OSError:
            time.sleep(0.05)  # the swarm is still starting its viewer
    else:
        return
    with ws:
        try:
            for frame in ws:
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "advertise":
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": c["id"], "channelId": c["id"]} for c in msg["channels"]]}))
                else:
                    got["frames"] += 1
                    got["bytes"] += len(frame)
        except Exception:  # the server stopped with the run
            pass


def swarm(n: int, steps: int, view: str, tmp: Path) -> float:
    argv = [sys.executable, "-m", "vgai", "swarm", "--n", str(n), "--steps", str(steps),
            "--seed", "0", "--controller", "local", "--json"]
    client = thread = None
    stop = threading.Event()
    got = {"frames": 0, "bytes": 0}
    port = free_port()
    if view == "rerun":
        argv += ["--viz", f"serve:{port}"]
    elif view == "foxglove":
        argv += ["--foxglove", str(port)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen(argv, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
    if view == "rerun":  # the client connects while the swarm starts; the server buffers
        client = subprocess.Popen([RERUN, "--save", str(tmp / "live.rrd"), "--bind", "127.0.0.1",
                                   "--port", str(free_port()),
                                   f"rerun+http://127.0.0.1:{port}/proxy"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    elif view == "foxglove":  # it connects while the swarm starts (frames before are not sent)
        thread = threading.Thread(target=foxglove_client, args=(port, got, stop), daemon=True)
        thread.start()
    out, err = p.communicate(timeout=900)
    stop.set()
    if client is not None:
        try:
            client.wait(timeout=30)
        except subprocess.TimeoutExpired:
            client.kill()
            client.wait()
    if thread is not None:
        thread.join(timeout=30)
        if got["frames"] == 0:
            raise RuntimeError("the Foxglove client received nothing")
    if p.returncode != 0:
        raise RuntimeError(err[-2000:])
    return float(json.loads(out)["steps_per_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[8, 50])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--views", nargs="+", choices=VIEWS, default=list(VIEWS))
    args = ap.parse_args()
    print(f"`{' '.join(['python', *sys.argv])}`")
    print("| N | steps | live view | steps/s best | steps/s median |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="vgai_bench_live_") as d:
        for n in args.n:
            rates: dict[str, list[float]] = {v: [] for v in args.views}
            for _ in range(args.repeats):
                for view in args.views:
                    rates[view].append(swarm(n, args.steps, view, Path(d)))
            for view in args.views:
                r = rates[view]
                print(f"| {n} | {args.steps} | {view} | {max(r):.1f} | "
                      f"{statistics.median(r):.1f} |", flush=True)


if __name__ == "__main__":
    main()
