"""A bare Zenoh round trip between two processes on loopback, by payload size, with Zenoh's
shared-memory transport on or off (issue 14: why a `put` of a few kB cost ~0.5 ms in the world).

    PYTHONPATH=. .venv/bin/python -m bench put --sizes 100,2048,4096,16384,65536

A router session (this process, as the world's) and a client (a child process, as an agent
host's) on tcp/127.0.0.1, multicast scouting off, the runtime's publisher options
(``transport.publisher_options``). The client echoes every sample back; per size and setting it
reports the median round trip and the median time of the router's ``put`` call alone, over
``--rounds`` rounds. Zenoh >= 1.2 moves a payload of at least
``transport/shared_memory/transport_optimization/message_size_threshold`` (3072 B) into shared
memory when both ends enable it (the default): its bytes then bypass TCP.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time

import zenoh

ECHO = """
import sys, zenoh, threading, json
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
conf.insert_json5("transport/shared_memory/enabled", sys.argv[2])
s = zenoh.open(conf)
pub = s.declare_publisher("bench/pong", congestion_control=zenoh.CongestionControl.BLOCK,
                          express=False)
s.declare_subscriber("bench/ping", zenoh.handlers.Callback(
    lambda x: pub.put(x.payload.to_bytes()), indirect=False))
print("ready", flush=True)
sys.stdin.read()
"""


def measure(port: int, shm: bool, sizes: list[int], rounds: int) -> list[dict]:
    ep = f"tcp/127.0.0.1:{port}"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([ep]))
    conf.insert_json5("transport/shared_memory/enabled", json.dumps(shm))
    rows = []
    with zenoh.open(conf) as s:
        got = threading.Event()
        s.declare_subscriber("bench/pong", zenoh.handlers.Callback(lambda _: got.set(),
                                                                   indirect=False))
        pub = s.declare_publisher("bench/ping", congestion_control=zenoh.CongestionControl.BLOCK,
                                  express=False)
        child = subprocess.Popen([sys.executable, "-c", ECHO, ep, json.dumps(shm)],
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        for size in sizes:
            data = os.urandom(size)
            rtt, put = [], []
            for k in range(rounds + 5):
                got.clear()
                t0 = time.perf_counter()
                pub.put(data)
                t1 = time.perf_counter()
                if not got.wait(5):
                    raise RuntimeError(f"no echo for {size} B")
                t2 = time.perf_counter()
                if k >= 5:  # the first rounds set up the path (and the shared memory)
                    rtt.append(t2 - t0)
                    put.append(t1 - t0)
            rows.append({"shm": shm, "size": size, "rtt_ms": 1e3 * statistics.median(rtt),
                         "put_ms": 1e3 * statistics.median(put)})
        child.stdin.close()
        child.wait(10)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,2048,4096,16384,65536")
    ap.add_argument("--rounds", type=int, default=200)
    a = ap.parse_args()
    from vgai_world.runtime.transport import free_port

    sizes = [int(x) for x in a.sizes.split(",")]
    print(f"# {time.strftime('%Y-%m-%d %H:%M')} load {os.getloadavg()[0]:.1f}; "
          f"{' '.join(sys.argv)}")
    print("| payload B | shared memory | round trip ms (median) | put ms (median) |")
    print("|---|---|---|---|")
    for shm in (True, False):
        for r in measure(free_port(), shm, sizes, a.rounds):
            print(f"| {r['size']} | {'on' if r['shm'] else 'off'} | {r['rtt_ms']:.3f} | "
                  f"{r['put_ms']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
