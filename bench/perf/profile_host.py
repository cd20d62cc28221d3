"""One agent host's share of a lockstep round, timed outside Zenoh (issue 14): decoding its
``host/<h>/obs`` and ``host/<h>/inbox`` batches, stepping its agents, encoding its replies.

    PYTHONPATH=. .venv/bin/python -m bench profile_host --n 1000 --hosts 4 --controller local
    PYTHONPATH=. .venv/bin/python -m bench profile_host --n 50 --hosts 2 --no-vectorize --profile

Real messages: an in-process episode of the controller (``core.bus.run_batches``) runs
``--warm`` steps, then the world's own encoders (``protocol.encode_inboxes``, ``encode_obs``,
``encode_batch``) serialize step t's inputs of host 0's agents (the first of ``--hosts``
contiguous blocks), and an ``AgentHost`` (no Zenoh session: its publishers are stubs) takes
them through its batch callbacks (which step the agents they complete) and worker, as over
Zenoh. Prints ms per round and per phase (best of ``--repeats``), and with ``--profile`` the
top cProfile entries of the round.
"""

from __future__ import annotations

import argparse
import cProfile
import logging
import os
import pstats
import time

import numpy as np


class _Sample:
    """What a Zenoh subscriber callback reads of a sample."""

    def __init__(self, key: str, payload: bytes) -> None:
        self.key_expr, self.payload, self._b = key, self, payload

    def to_bytes(self) -> bytes:
        return self._b


class _Pub:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def put(self, payload: bytes, **_: object) -> None:
        self.sent.append(payload)


class _Session:
    def new_timestamp(self) -> None:
        return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--hosts", type=int, default=4)
    ap.add_argument("--controller", default="local")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--vectorize", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--warm", type=int, default=5, help="steps before the timed one")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--init-disc", default=None)
    a = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    logging.basicConfig(level=logging.WARNING)
    import torch

    torch.set_num_threads(1)
    from vgai_agent.node import AgentHost
    from vgai_agent.registry import make_controller
    from vgai_world.core.config import FlockConfig
    from vgai_world.core.controller import PerAgentBatch, agent_batch
    from vgai_world.core.episode import Episode
    from vgai_world.runtime import protocol as P

    extra = {"init_disc": a.init_disc} if a.init_disc else {}
    cfg = FlockConfig(n=a.n, steps=a.warm + 1, **extra)
    ctrl = make_controller(a.controller, cfg, checkpoint=a.checkpoint)
    ctrl.reset(cfg.n)
    ids = list(range(0, -(-a.n // a.hosts)))
    # the team's messages up to step `warm`, from the vectorized per-agent form
    everyone = agent_batch(ctrl, range(cfg.n))
    everyone.reset()
    ep = Episode(cfg, cfg.seed)
    for _ in range(a.warm):
        relay, obs = ep.deliver(), ep.observe()
        u, out = everyone.step(list(range(cfg.n)), [obs.agent(i) for i in range(cfg.n)],
                               [relay.inboxes[i] for i in range(cfg.n)])
        for i in range(cfg.n):
            ep.submit(i, np.asarray(out[i]))
        ep.apply(u)
    t = ep.t
    relay, obs = ep.deliver(), ep.observe()
    recv, send, sent_t, payloads, which = relay.frames()
    inboxes = P.encode_inboxes(t, cfg.n, recv, send, sent_t, payloads, which)
    obs_b = P.encode_batch([P.encode_obs(obs.agent(i)) for i in ids], t)
    inbox_b = P.encode_batch([inboxes[i] for i in ids], t)
    run = "prof"
    name = P.host_name(ids)
    times: dict[str, list[float]] = {"inputs": [], "step": [], "flush": []}
    prof = cProfile.Profile() if a.profile else None
    for rep in range(a.repeats):
        if a.vectorize:
            batch = agent_batch(ctrl, ids)
        else:
            batch = PerAgentBatch({i: ctrl.agent_policy(i) for i in ids})
        host = AgentHost(_Session(), run, batch, n=cfg.n,
                         payload_nbytes=int(getattr(ctrl, "payload_nbytes", 0)))
        host._host_out = {"outbox": _Pub(), "action": _Pub()}
        host.next_t = {i: t for i in ids}  # the host as it is at step t of a run
        # (a policy with state would be at step t too: the timing does not depend on it)
        batch.reset()
        if prof is not None and rep == a.repeats - 1:
            prof.enable()
        t0 = time.perf_counter()
        ready: list = []
        q = host._ready
        host._batch_cb("inbox")(_Sample(P.host_key(run, name, "inbox"), inbox_b))
        host._batch_cb("obs")(_Sample(P.host_key(run, name, "obs"), obs_b))
        while not q.empty():
            ready += q.get()
        t1 = time.perf_counter()
        host._run_ready(ready)
        t2 = time.perf_counter()
        host._flush()
        t3 = time.perf_counter()
        if prof is not None and rep == a.repeats - 1:
            prof.disable()
        assert sum(host.steps.values()) == len(ids), host.counters
        times["inputs"].append(t1 - t0)
        times["step"].append(t2 - t1)
        times["flush"].append(t3 - t2)
    best = {k: 1e3 * min(v) for k, v in times.items()}
    links = sum(len(relay.inboxes[i]) for i in ids)
    print(f"# {time.strftime('%Y-%m-%d %H:%M')} load {os.getloadavg()[0]:.1f}; N={a.n}, host of "
          f"{len(ids)} agents ({links} inbox messages), {a.controller}, "
          f"{'vectorized' if a.vectorize else 'per agent'}")
    # a host steps what a batch completes on the batch's callback (vgai_agent.node._run_now):
    # then "callbacks" holds the whole round and the worker has nothing left to do
    print(f"round {sum(best.values()):.2f} ms: batch callbacks {best['inputs']:.2f} (decode, "
          f"check, and the steps they complete), worker {best['step']:.2f}, last flush "
          f"{best['flush']:.2f}; {1e3 * sum(best.values()) / len(ids):.1f} us per agent")
    if prof is not None:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)


if __name__ == "__main__":
    main()
