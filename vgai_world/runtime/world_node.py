"""The world process: the core's step loop (``core.episode``: physics and radio) over Zenoh.

``WorldNode`` is an adapter that only moves bytes: the step loop decides what each agent
receives, the lockstep collector (``runtime.lockstep``) gathers what agents send. Per step
t = 0..T-1 (docs/RUNTIME.md):
1. the radio relays the outboxes of t-1 over the graph of positions at t and the world publishes
   ``agent/<i>/inbox`` (t) and ``agent/<i>/obs`` (t) to every agent, then ``world/links`` (t):
   for the agents of a host that takes batches (``host/<h>/alive``, ``runtime.host_routes``)
   the same messages travel inside one ``host/<h>/inbox`` and one ``host/<h>/obs`` batch;
2. it waits until every live agent has sent ``action`` (t) and ``outbox`` (t), or the per-step
   deadline passes; an agent without an action gets the fallback (zero or hold-last), counted
   as ``late`` if its liveliness token is up and as ``absent`` if not;
3. the outboxes of t go to the radio for t+1, the saturated actions to the physics, and the
   world publishes ``world/state`` (t); after T steps it publishes ``world/end``.
Messages for a step already closed are ``stale``; undecodable ones are ``malformed``; both are
logged with the reason, counted and ignored.

Real-time mode (``RuntimeConfig.realtime``): step t closes at the wall-clock tick
t0 + (t+1) T_s S (S = ``time_scale``) instead of when every agent has answered; an action not in
by then gets the fallback (counted ``late``), and ``lateness[t, i]`` (steps since agent i's last
on-time action, 0 if on time) goes into ``world/state`` and ``links.npz``. A step whose own work
ran past its tick is an ``overrun`` (it then closes at once).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from vgai_world.core.config import FlockConfig
from vgai_world.core.edge_series import EdgeSeries
from vgai_world.core.episode import Episode, ImageSource
from vgai_world.core.init import InitialState, sample_initial_state
from vgai_world.core.npz import save_npz
from vgai_world.core.radio import Relay
from vgai_world.core.timing import PhaseTimes
from vgai_world.core.trajectory import Trajectory
from vgai_world.runtime import batch_codec as BC
from vgai_world.runtime import protocol as P
from vgai_world.runtime.declarations import undeclare_all
from vgai_world.runtime.host_routes import HostRoutes
from vgai_world.runtime.id_claim import IdAllocator
from vgai_world.runtime.lockstep import Lockstep
from vgai_world.runtime.paths import keep_old
from vgai_world.runtime.run_files import LINKS_FORMAT
from vgai_world.runtime.runtime_config import RuntimeConfig
from vgai_world.runtime.transport import publisher_options

log = logging.getLogger(__name__)

LOG_EVERY_S = 10.0
"""While waiting for agents at start, log how many are up this often."""
RECORDER_FINISH_S = 30.0
"""After the end message, wait at most this long for the recorder to finish its file."""


class AgentsMissing(TimeoutError):
    """Not every agent's liveliness token appeared in time."""


class RunTaken(RuntimeError):
    """Another world already serves this run id on this Zenoh network."""


def other_world(session: zenoh.Session, run: str, timeout: float = 2.0) -> bool:
    """True if a world's liveliness token for ``run`` is already up (two worlds of one run would
    both drive the same agents: each agent would act on two interleaved observation streams)."""
    key = P.world_key(run, "alive")
    return any(r.ok is not None for r in session.liveliness().get(key, timeout=timeout))


@dataclass
class WorldResult:
    """A finished distributed run."""

    trajectory: Trajectory
    links: EdgeSeries
    """Per step: the graph's links with their uint8 ``LinkStatus`` codes (``Episode.links``)."""
    fallback: np.ndarray
    """(T, N) bool: the agent's action at t was the fallback."""
    counters: dict[str, int]
    step_times: np.ndarray
    """(T,) seconds of wall time per step."""
    relay_times: np.ndarray
    """(T,) seconds the radio took per step: relay plus publishing the inboxes."""
    obs_times: np.ndarray
    """(T,) seconds per step spent rendering (vision) and publishing observations."""
    wait_times: np.ndarray
    """(T,) seconds per step spent waiting for the agents' actions and outboxes."""
    lateness: np.ndarray | None = None
    """(T, N) uint32, real-time mode: steps since agent i's last on-time action (0: on time)."""
    profile: dict[str, float] | None = None
    """Milliseconds per step of each phase of the world's step (``WorldNode.PHASES``; the
    renderer's own phases, on its calling thread, as ``render/<phase>`` inside ``render``)."""

    @property
    def status(self) -> np.ndarray:
        """(T, N, N) uint8 LinkStatus of every link at every step (dense view, small N)."""
        return self.links.dense()

    def summary(self) -> dict:
        tr = self.trajectory
        return {"cost": tr.cost, "final_spread": tr.final_spread, "counters": self.counters,
                "steps_per_s": float(len(self.step_times) / max(self.step_times.sum(), 1e-12)),
                "step_ms_mean": float(self.step_times.mean() * 1e3),
                "relay_ms_mean": float(self.relay_times.mean() * 1e3),
                "obs_ms_mean": float(self.obs_times.mean() * 1e3),
                "wait_ms_mean": float(self.wait_times.mean() * 1e3),
                "fallback_agents": sorted({int(i) for i in np.flatnonzero(self.fallback.any(0))}),
                **({} if self.lateness is None else {
                    "late_fraction": float((self.lateness > 0).mean()),
                    "lateness_max": int(self.lateness.max(initial=0))}),
                **({} if self.profile is None else {"profile": self.profile})}

    def save(self, out: Path, cfg: FlockConfig, rcfg: RuntimeConfig) -> None:
        """out/trajectory.npz (Trajectory.save), out/links.npz, out/summary.json; files of an
        earlier run there are kept under timestamped names (``paths.keep_old``)."""
        out.mkdir(parents=True, exist_ok=True)
        for name in ("trajectory.npz", "links.npz", "summary.json"):
            keep_old(out / name)
        self.trajectory.save(out / "trajectory.npz", cfg)
        extra = {} if self.lateness is None else {"lateness": self.lateness}
        save_npz(out / "links.npz", dict(
            format=np.array(LINKS_FORMAT), **self.links.to_arrays("status"),
            fallback=self.fallback, step_times=self.step_times, relay_times=self.relay_times,
            obs_times=self.obs_times, wait_times=self.wait_times, **extra))
        doc = dict(self.summary(), config=cfg.to_dict(), runtime=rcfg.to_dict())
        (out / "summary.json").write_text(json.dumps(doc, indent=2))


class WorldNode:
    """Owns the step loop (physics and radio); a context manager over its Zenoh declarations."""

    PHASES = ("relay", "publish inbox", "render", "publish obs", "wait", "physics", "records")
    """The world's step, in order, as ``phases`` times it: the radio's relay, encoding and
    putting the inboxes, the team's observation (rendering, for vision), encoding and putting
    the observations, waiting for the agents' replies, the fallback and physics step, and the
    link and state records."""

    def __init__(self, session: zenoh.Session, cfg: FlockConfig, rcfg: RuntimeConfig,
                 controller: str = "remote", images: ImageSource | None = None,
                 init: InitialState | None = None, checkpoint: str | None = None,
                 progress: Callable[[int, int], None] | None = None) -> None:
        if rcfg.images and images is None:
            raise ValueError("runtime config asks for images; pass an image source")
        self.session, self.cfg, self.rcfg = session, cfg, rcfg
        self.controller, self.images, self.progress = controller, images, progress
        self.init = init if init is not None else sample_initial_state(cfg, cfg.seed)
        self.counters = {k: 0 for k in P.COUNTERS}
        self.lockstep = Lockstep(rcfg.run, cfg.n, self.counters)
        self.routes = HostRoutes(rcfg.run, cfg.n)
        self._host_pubs: dict[tuple[str, str], zenoh.Publisher] = {}
        self._cv = self.lockstep.cv
        self._recorder = False
        self.t_run = time.perf_counter()
        """perf_counter() at step 0 (set by the caller that starts the run; for progress)."""
        self._decls: list = []
        self.phases = PhaseTimes()
        self._ros2: Any = None
        """The ROS 2 publisher (``runtime.ros2``) with ``rcfg.ros2``."""
        self.config_doc = json.dumps({
            "type": "config", "version": P.VERSION, "flock": cfg.to_dict(),
            "runtime": rcfg.to_dict(), "controller": controller, "checkpoint": checkpoint})

    # ------------------------------------------------------------------------- declarations
    def __enter__(self) -> WorldNode:
        s, run, n = self.session, self.rcfg.run, self.cfg.n
        if other_world(s, run):
            raise RunTaken(f"another world already runs run {run!r} on this Zenoh network "
                           f"({P.world_key(run, 'alive')} is up); give this one another --run "
                           f"or stop the other world")
        cb = zenoh.handlers.Callback
        pub = publisher_options()
        self._obs = [s.declare_publisher(P.agent_key(run, i, "obs"), **pub) for i in range(n)]
        self._inbox = [s.declare_publisher(P.agent_key(run, i, "inbox"), **pub) for i in range(n)]
        self._state = s.declare_publisher(P.world_key(run, "state"), **pub)
        self._links = s.declare_publisher(P.world_key(run, "links"), **pub)
        self._end = s.declare_publisher(P.world_key(run, "end"), **pub)
        self._config = s.declare_publisher(P.world_key(run, "config"), **pub)
        self._ids = IdAllocator(s, run, n, lease=self.rcfg.id_lease).__enter__()
        self._decls = [
            s.declare_queryable(P.world_key(run, "config"), cb(self._on_config_query,
                                                                 indirect=False)),
            s.liveliness().declare_subscriber(P.recorder_key(run), cb(self._on_recorder,
                                                                      indirect=False),
                                              history=True),
            *self.lockstep.declare(s),
            *self.routes.declare(s),
        ]
        if self.rcfg.ros2:
            from vgai_world.runtime.ros2 import Ros2Publisher

            self._ros2 = Ros2Publisher(s, n, self.rcfg.ros2_domain,
                                       images=self.rcfg.images).__enter__()
        self._token = s.liveliness().declare_token(P.world_key(run, "alive"))
        return self

    def __exit__(self, *exc: object) -> None:
        self._ids.__exit__(*exc)
        if self._ros2 is not None:
            self._ros2.__exit__(*exc)
        undeclare_all([self._token, *self._decls, *self._obs, *self._inbox, self._state,
                       self._links, self._end, self._config, *self._host_pubs.values()])

    # ---------------------------------------------------------------------------- callbacks
    def _on_config_query(self, query: zenoh.Query) -> None:
        query.reply(P.world_key(self.rcfg.run, "config"), self.config_doc)

    def _on_recorder(self, sample: zenoh.Sample) -> None:
        with self._cv:
            self._recorder = sample.kind == zenoh.SampleKind.PUT
            self._cv.notify_all()

    def _put(self, pub: zenoh.Publisher, counter: str, payload: bytes) -> None:
        pub.put(payload, timestamp=self.session.new_timestamp())
        self.counters[counter] += 1

    # ---------------------------------------------------------------------------------- run
    def wait_for_agents(self) -> None:
        """Block until every agent 0..N-1 holds a liveliness token (and a recorder, with
        ``wait_recorder``); AgentsMissing otherwise. The first agent may take
        ``start_timeout`` seconds (``wait_timeout`` when 0); after that the world gives up when
        ``wait_timeout`` seconds pass without a new agent appearing."""
        n, rc, alive = self.cfg.n, self.rcfg, self.lockstep.alive
        warm_up = getattr(self.images, "warm_up", None) if rc.images else None
        if warm_up is not None:  # GL contexts and drawing threads start while agents do
            warm_up(self.init.positions)
        first = rc.start_timeout or rc.wait_timeout
        now = time.monotonic()
        t_end, best, t_log = now + first, 0, now + LOG_EVERY_S
        with self._cv:
            while len(alive) < n or (rc.wait_recorder and not self._recorder):
                now = time.monotonic()
                if len(alive) > best:  # progress: the inactivity clock starts again
                    best = len(alive)
                    t_end = now + rc.wait_timeout
                left = t_end - now
                if left <= 0 and (strays := sorted(self.lockstep.strays)):
                    log.error("hosts declared agent ids %s outside 0..%d (ignored)", strays,
                              n - 1)
                if left <= 0 and len(alive) == n:
                    raise AgentsMissing(
                        f"no recorder for run {rc.run!r} under {P.recorder_key(rc.run)} within "
                        f"{rc.wait_timeout:g} s of the last agent; start `vgai record --run "
                        f"{rc.run}` or drop --wait-recorder")
                if left <= 0:
                    missing = sorted(set(range(n)) - alive)
                    why = (f"within {first:g} s (--start-timeout, or --wait-timeout when 0)"
                           if best == 0 else
                           f"within {rc.wait_timeout:g} s of the last agent that did "
                           f"(--wait-timeout)")
                    raise AgentsMissing(
                        f"agents {missing} of run {rc.run!r} did not appear under "
                        f"{P.agents_wildcard(rc.run, 'alive')} {why}; start them with `vgai "
                        f"agent --run {rc.run} --ids 0:{n} --connect <this router>` or raise "
                        f"the timeout")
                if now >= t_log:
                    t_log = now + LOG_EVERY_S
                    log.info("waiting for agents of run %s: %d/%d up%s", rc.run,
                             len(alive), n, "" if self._recorder or not rc.wait_recorder
                             else ", no recorder yet")
                self._cv.wait(min(left, max(t_log - now, 0.01)))
        log.info("all %d agents present", n)

    def run(self) -> WorldResult:
        """Drive the episode in lockstep with the agents; see the module docstring."""
        T = self.cfg.steps
        ep = Episode(self.cfg, self.cfg.seed, self.init, self.rcfg.budget_bytes,
                     self.images if self.rcfg.images else None, self.rcfg.fallback,
                     self.rcfg.plausibility)
        times = {k: np.empty(T) for k in ("step", "relay", "obs", "wait")}
        self._config.put(self.config_doc, timestamp=self.session.new_timestamp())
        last = np.zeros((self.cfg.n, 2))
        self._lateness = np.zeros((T, self.cfg.n), np.uint32) if self.rcfg.realtime else None
        self._on_time = np.full(self.cfg.n, -1)  # last step each agent's action was in time
        self._t0 = time.perf_counter()
        while not ep.done:
            t0 = time.perf_counter()
            last = self._step(ep, last, times)
            self.counters["steps"] = ep.t
            times["step"][ep.t - 1] = time.perf_counter() - t0
            if self.progress is not None:
                self.progress(ep.t, T)
        return self._finish(ep, times)

    def _step(self, ep: Episode, last: np.ndarray, times: dict[str, np.ndarray]) -> np.ndarray:
        """One lockstep step t; returns the applied actions (the ``hold`` fallback's)."""
        t, n, rcfg = ep.t, self.cfg.n, self.rcfg
        add = self.phases.add
        t0 = time.perf_counter()
        self.lockstep.begin(t)
        relay = ep.deliver()
        ta = time.perf_counter()
        self._publish(t, "inbox", self._encode_inboxes(t, relay))
        t1 = time.perf_counter()
        obs = ep.observe()
        tb = time.perf_counter()
        if obs.images is None:  # own state only: every obs at once, the same bytes
            self._publish(t, "obs", BC.encode_obs_states(t, range(n), obs.positions,
                                                         obs.velocities))
        else:
            self._publish(t, "obs", [P.encode_obs(obs.agent(i)) for i in range(n)])
        tc = time.perf_counter()
        if rcfg.publish_records:
            self._put(self._links, "published_links",
                      P.encode_link_edges(t, n, relay.links.recv, relay.links.send, relay.codes,
                                          relay.detail))
        t2 = time.perf_counter()
        if rcfg.realtime:
            actions, outboxes, alive = self._collect_on_clock(t)
        else:
            actions, outboxes, alive = self.lockstep.collect(rcfg.deadline)
        times["relay"][t], times["obs"][t] = t1 - t0, t2 - t1
        times["wait"][t] = (t3 := time.perf_counter()) - t2
        add("relay", ta - t0)
        add("publish inbox", t1 - ta)
        add("render", tb - t1)
        add("publish obs", tc - tb)
        add("records", t2 - tc)
        add("wait", t3 - t2)
        u = np.zeros((n, 2)) if rcfg.fallback == "zero" else last.copy()
        fallback = np.zeros(n, bool)
        for i in range(n):
            if i in outboxes:
                ep.submit(i, outboxes[i])
            if actions.get(i) is not None:
                u[i] = actions[i]
            else:
                fallback[i] = True
                self.counters["policy_error" if i in actions else
                              "late" if i in alive else "absent"] += 1
        if fallback.any():
            log.log(logging.INFO if rcfg.realtime else logging.WARNING,
                    "step %d: fallback (%s) for agents %s", t, rcfg.fallback,
                    np.flatnonzero(fallback).tolist())
        lateness = None
        if self._lateness is not None:
            self._on_time[~fallback] = t
            lateness = self._lateness[t] = np.where(fallback, t - self._on_time, 0)
        t4 = time.perf_counter()
        applied = ep.apply(u, fallback)
        t5 = time.perf_counter()
        if rcfg.publish_records:
            self._put(self._state, "published_state",
                      P.encode_state(t, ep.positions[t], ep.velocities[t], applied, fallback,
                                     ep.cost, lateness))
        if self._ros2 is not None:
            self._ros2.state(ep.positions[t])
            for i in range(n if obs.images is not None else 0):
                self._ros2.camera(i, obs.images[i])
        add("physics", t5 - t4)
        add("records", time.perf_counter() - t5)
        return applied

    def _encode_inboxes(self, t: int, relay: Relay) -> list[bytes]:
        recv, send, sent_t, payloads, which = relay.frames()
        return P.encode_inboxes(t, self.cfg.n, recv, send, sent_t, payloads, which)

    def _publish(self, t: int, leaf: str, payloads: list[bytes]) -> None:
        """Agent i's ``leaf`` message ``payloads[i]``: inside its host's batch where a live host
        token covers it (``HostRoutes``), else on its own key. Counted per agent message."""
        by_host, direct = self.routes.routes()
        counter = f"published_{leaf}"
        for name, ids in by_host.items():
            pub = self._host_pubs.get((name, leaf))
            if pub is None:
                pub = self._host_pubs[name, leaf] = self.session.declare_publisher(
                    P.host_key(self.rcfg.run, name, leaf), **publisher_options())
            pub.put(P.encode_batch([payloads[i] for i in ids], t),
                    timestamp=self.session.new_timestamp())
            self.counters[counter] += len(ids)
        pubs = self._inbox if leaf == "inbox" else self._obs
        for i in direct:
            self._put(pubs[i], counter, payloads[i])

    def _collect_on_clock(self, t: int) -> tuple[dict, dict, set[int]]:
        """Real-time mode: close step t at its wall-clock tick, t0 + (t+1) T_s S, returning
        early only in the sense that nothing more can arrive once every live agent answered
        (the world then waits out the tick: it steps on the clock, not on the agents)."""
        tick = self._t0 + (t + 1) * self.cfg.ts * self.rcfg.time_scale
        left = tick - time.perf_counter()
        if left <= 0:
            self.counters["overruns"] += 1
            log.info("step %d: the world overran its tick by %.1f ms", t, -left * 1e3)
        got = self.lockstep.collect(max(left, 0.0))
        rest = tick - time.perf_counter()
        if rest > 0:
            time.sleep(rest)  # pacing to the wall clock
        return got

    def _finish(self, ep: Episode, times: dict[str, np.ndarray]) -> WorldResult:
        T = self.cfg.steps
        self.lockstep.finish(T)
        # the counters go out in ``end`` and are final: first take the backlog that peers
        # (hostile ones included) sent before it, or a flood would be under-counted
        self.lockstep.drain()
        self.lockstep.quiet.flush(T)
        with self._cv:
            self.counters.update(ep.radio.counters.as_dict())
            counters = dict(self.counters)
        self._end.put(P.encode_end(T, ep.positions[T], ep.velocities[T], counters),
                      timestamp=self.session.new_timestamp())
        self._wait_agents_leave(timeout=2.0)
        if self.rcfg.wait_recorder:
            self._wait_recorder_leaves(timeout=RECORDER_FINISH_S)
        return WorldResult(ep.trajectory(self.controller), ep.links, ep.fallback, counters,
                           times["step"], times["relay"], times["obs"], times["wait"],
                           self._lateness, self.profile(T))

    def profile(self, steps: int) -> dict[str, float]:
        """Milliseconds per step of each phase so far (``PHASES``, then ``render/<phase>``:
        the renderer's own split of ``render``, where the image source keeps one)."""
        out = self.phases.per_step_ms(steps)
        rendered = getattr(self.images, "phases", None) if self.rcfg.images else None
        if rendered is not None:
            out.update({f"render/{k}": v for k, v in rendered.per_step_ms(steps).items()})
        return out

    def _wait_agents_leave(self, timeout: float) -> None:
        """After ``end``: give hosts a moment to receive it and drop their tokens, so closing
        this session (the router, in ``vgai swarm``) does not cut the message off."""
        alive = self.lockstep.alive
        self.lockstep.wait_until(lambda: not alive, timeout)

    def _wait_recorder_leaves(self, timeout: float) -> None:
        """After ``end``: wait until the recorder has finished its file and dropped its token,
        so a supervisor that stops everything when the world exits cuts nothing off."""
        t_end = time.monotonic() + timeout
        with self._cv:
            while self._recorder and (left := t_end - time.monotonic()) > 0:
                self._cv.wait(left)
            if self._recorder:
                log.warning("the recorder of run %s is still up %g s after the end message",
                            self.rcfg.run, timeout)
