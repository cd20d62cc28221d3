"""Agent host: runs one or more agents' policies over Zenoh on one shared session.

Each hosted agent i subscribes only to ``agent/<i>/obs`` and ``agent/<i>/inbox`` (direct
callbacks, ``Callback(f, indirect=False)``) and publishes only ``agent/<i>/action`` and
``agent/<i>/outbox``; agents in one host share nothing but the session and the worker thread
that runs their policies. When both the observation and the inbox of step t have arrived, agent i
runs its step and publishes its outbox, then its action, for t. The worker steps every agent
whose step is runnable in one ``AgentBatch.step`` call (``core.controller``: the controller's
vectorized ``agent_batch(ids)``, e.g. one numpy call for all ``local`` agents; or
``PerAgentBatch``, one ``AgentPolicy.step(obs, inbox)`` per agent): row k of that call is a
function of agent k's own observation, inbox and state only, so batching is an execution
detail, not shared information. A batch that raises is stepped again agent by agent, so only
the agent whose step fails reports ``policy_error``. The host declares one liveliness token
per agent after its subscribers, and stops when the world publishes ``world/end``, when the
world's token goes away, or when no world shows up in time.

Host batches (``batches``, the default for a host given its ids; docs/RUNTIME.md): the host
also subscribes to ``host/<name>/obs`` and ``host/<name>/inbox`` (``<name> =
protocol.host_name(ids)``) and declares ``host/<name>/alive`` before its agents' tokens, so the
world sends its agents' inputs as one batch per step and leaf; each item of a batch is taken
exactly as the same bytes on that agent's key would be (``StepGate``'s checks, per message). An
agent whose observation came in a batch answers in one: the steps a batch completes run at once
on the batch's callback thread when the agents step in one vectorized call (``_run_now``;
else, and with ``newest_only``, on the worker thread), and their replies go out as one
``host/<name>/outbox`` and then one ``host/<name>/action`` batch (one pair per step in
lockstep; the worker puts the replies it holds whenever it has nothing more to run); an
agent asked on its own keys (a world that never saw the host's token, e.g. because access
control denied it, or ``vgai replay``) answers on its own keys.

Which inputs a step needs, what is stale, a duplicate, too far ahead or malformed, and when
a step can run is the host's ``StepGate`` (``vgai_agent.step_gate``, no Zenoh): the host
hands it every sample and runs the steps it releases. A policy that raises is reported to
the world (``protocol.encode_policy_error``: counted ``policy_error``, fallback at once)
instead of letting the deadline pass.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import zenoh

from vgai_agent.step_gate import AHEAD, HOST_COUNTERS, Job, StepGate
from vgai_world.core.config import parse_index_list
from vgai_world.core.controller import (
    AgentBatch,
    AgentPolicy,
    PerAgentBatch,
    PolicyUnavailable,
)
from vgai_world.core.timing import PhaseTimes
from vgai_world.runtime import batch_codec as BC
from vgai_world.runtime import protocol as P
from vgai_world.runtime.declarations import undeclare_all
from vgai_world.runtime.transport import publisher_options

__all__ = ["AHEAD", "HOST_COUNTERS", "AgentHost", "IdsTaken", "config_mismatch",
           "fetch_world_config", "parse_ids", "pin_torch_threads", "served_ids"]

log = logging.getLogger(__name__)


def pin_torch_threads() -> None:
    """One intra-op and one inter-op thread per agent process, if torch is loaded."""
    import sys

    torch = sys.modules.get("torch")
    if torch is None:
        return
    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set, or parallel work already ran
        pass


class IdsTaken(RuntimeError):
    """Another host already serves some of these agent ids in this run."""


def _gate_state(name: str, doc: str) -> property:
    """``AgentHost.<name>``: the gate's attribute, read and set through the host (callers see
    one object, the host, for its counters and schedule)."""
    return property(lambda self: getattr(self.gate, name),
                    lambda self, value: setattr(self.gate, name, value), doc=doc)


class AgentHost:
    """Hosts ``policies[i]`` for the agent ids given; a context manager over its declarations.

    ``n`` (agents in the run) and ``payload_nbytes`` (bytes of one outbox of this controller; 0:
    unchecked) bound what an inbox may contain; ``newest_only``: the world's real-time mode;
    ``steps``: the run's T, which a genuine ``end`` carries (``StepGate``, which checks every
    input before a policy sees it)."""

    counters = _gate_state("counters", "Rejected inputs and failed steps, by ``HOST_COUNTERS``.")
    next_t = _gate_state("next_t", "Agent -> the only step it may run next.")
    seen_obs = _gate_state("seen_obs", "Agent -> the latest step whose observation it was given.")
    skipped = _gate_state("skipped", "Steps skipped by ``newest_only``.")
    malformed = _gate_state("malformed", "Inputs rejected as malformed.")
    n = _gate_state("n", "Agents in the run (None: unchecked).")
    payload_nbytes = _gate_state("payload_nbytes", "Bytes of one outbox (0: unchecked).")
    newest_only = _gate_state("newest_only", "The world's real-time mode.")
    total_steps = _gate_state("total_steps", "The run's steps T: the step a genuine end carries.")

    def __init__(self, session: zenoh.Session, run: str,
                 policies: Mapping[int, AgentPolicy] | AgentBatch, n: int | None = None,
                 payload_nbytes: int = 0, newest_only: bool = False,
                 steps: int | None = None, batches: bool = True) -> None:
        self.session, self.run = session, P.check_run(run)
        self.batch: AgentBatch = (PerAgentBatch(policies) if isinstance(policies, Mapping)
                                  else policies)
        """What runs the agents' steps: a controller's vectorized ``agent_batch(ids)``, or
        ``PerAgentBatch`` of the per-agent policies given (module docstring)."""
        self.policies = frozenset(self.batch.ids)
        """The agent ids this host serves."""
        self.batches = batches
        """Take and send host batches (``host/<name>/...``); False: per-agent keys only (a host
        that claims its ids)."""
        self.name = P.host_name(sorted(self.policies))
        """This host's name in ``host/<name>/...`` (its Zenoh user under access control)."""
        self.gate = StepGate(run, self.policies, n=n, payload_nbytes=payload_nbytes,
                             newest_only=newest_only, steps=steps, log=log)
        """The held inputs, their checks and counters, and the next step of every agent."""
        self._out: dict[str, list[bytes]] = {"outbox": [], "action": []}
        self.ids: Sequence[int] = sorted(self.policies)
        self._step_lock = threading.Lock()
        """Held while agents step and replies go out: by the worker, or a batch's callback."""
        self.error: Exception | None = None
        """What stopped a batch's callback from stepping (``serve`` raises it)."""
        self._ready: queue.Queue[list[tuple[int, int]] | None] = queue.Queue()
        self._world_seen = threading.Event()
        self._stop = threading.Event()
        self.stop_reason = ""
        self.steps = {i: 0 for i in self.ids}
        self._decls: list = []
        self._reply_pub: zenoh.Publisher | None = None
        self.phases = PhaseTimes()
        """This host's wall time per phase (``profile``)."""
        self._unavailable: dict[int, int] = {}
        """Agent -> steps its policy had no action for (``PolicyUnavailable``)."""

    def __enter__(self) -> AgentHost:
        s, run = self.session, self.run
        taken = served_ids(s, run, self.ids)
        if taken:
            raise IdsTaken(f"agent ids {taken} of run {run!r} are already served by another "
                           f"host ({P.agents_wildcard(run, 'alive')} is up); two hosts for one "
                           f"agent would both act for it: give this host other --ids")
        cb = zenoh.handlers.Callback
        pub = publisher_options()
        self._action = {i: s.declare_publisher(P.agent_key(run, i, "action"), **pub)
                        for i in self.ids}
        self._outbox = {i: s.declare_publisher(P.agent_key(run, i, "outbox"), **pub)
                        for i in self.ids}
        for i in self.ids:
            self._decls.append(s.declare_subscriber(
                P.agent_key(run, i, "obs"), cb(self._obs_cb(i), indirect=False)))
            self._decls.append(s.declare_subscriber(
                P.agent_key(run, i, "inbox"), cb(self._inbox_cb(i), indirect=False)))
        self._decls.append(s.declare_subscriber(P.world_key(run, "end"),
                                                cb(self._on_end, indirect=False)))
        self._decls.append(s.liveliness().declare_subscriber(
            P.world_key(run, "alive"), cb(self._on_world, indirect=False), history=True))
        self._tokens = []
        if self.batches:
            self._reply_pub = s.declare_publisher(P.host_key(run, self.name, "reply"), **pub)
            for leaf in ("obs", "inbox"):
                self._decls.append(s.declare_subscriber(
                    P.host_key(run, self.name, leaf), cb(self._batch_cb(leaf), indirect=False)))
            # before the agents' tokens: the world, which starts once it sees all of those,
            # then knows to batch from step 0 (a late token only means per-agent keys meanwhile)
            self._tokens.append(s.liveliness().declare_token(P.host_key(run, self.name,
                                                                        "alive")))
        self._tokens += [s.liveliness().declare_token(P.agent_key(run, i, "alive"))
                         for i in self.ids]
        return self

    def __exit__(self, *exc: object) -> None:
        undeclare_all([*self._tokens, *self._decls, *self._action.values(),
                       *self._outbox.values(), self._reply_pub])

    # ---------------------------------------------------------------------------- callbacks
    def _obs_cb(self, i: int):
        def on_obs(sample: zenoh.Sample) -> None:
            ready = self.gate.take_obs(i, sample.payload.to_bytes(), str(sample.key_expr))
            if ready is not None:
                self._ready.put([ready])
        return on_obs

    def _inbox_cb(self, i: int):
        def on_inbox(sample: zenoh.Sample) -> None:
            ready = self.gate.take_inbox(i, sample.payload.to_bytes(), str(sample.key_expr))
            if ready is not None:
                self._ready.put([ready])
        return on_inbox

    def _batch_cb(self, leaf: str):
        """A ``host/<name>/<leaf>`` batch: its items taken by the gate
        (``StepGate.take_batch``), each as if it had come on its agent's key; the steps it
        completes run together (at once, ``_run_now``, or on the worker)."""
        def on_batch(sample: zenoh.Sample) -> None:
            t0 = time.perf_counter()
            ready = self.gate.take_batch(leaf, sample.payload.to_bytes(), str(sample.key_expr))
            if ready is None:
                return
            self.phases.add(f"take {leaf}", time.perf_counter() - t0)
            if ready and self.batch.atomic and not self.newest_only:
                self._run_now(ready)
            elif ready:
                self._ready.put(ready)
        return on_batch

    def _run_now(self, ready: list[tuple[int, int]]) -> None:
        """Step what a batch completed at once, on the callback's thread, and send the replies:
        handing the round to the worker thread cost one more thread wake-up per round (~0.3-0.5
        ms of a ~4 ms lockstep step at N = 50 on 2 cores; BENCHMARKS.md). Only for a vectorized
        ``AgentBatch`` (``atomic``: pure numpy/torch, a few ms for hundreds of agents) and not
        in ``newest_only`` mode (whose worker picks the newest step): a per-agent policy may
        be slow (a CNN) or wait on this session itself, which on Zenoh's callback thread would
        hold up every other sample of the session, so those run on the worker. The step lock
        keeps this and the worker one at a time; an error that is no policy's stops the host,
        as it stops the worker."""
        try:
            with self._step_lock:
                self._run_ready(ready)
                self._flush()
        except Exception as e:
            log.exception("agents %s: stepping failed outside any policy", _ids(self.ids))
            self.error = e
            self._halt(f"host error: {type(e).__name__}: {e}")

    def _on_end(self, sample: zenoh.Sample) -> None:
        t = self.gate.take_end(sample.payload.to_bytes(), str(sample.key_expr))
        if t is not None:
            self._halt(f"world finished after {t} steps")

    def _on_world(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._world_seen.set()
        else:
            self._halt("world left")

    def _halt(self, reason: str) -> None:
        if not self._stop.is_set():
            self.stop_reason = reason
            self._stop.set()
            self._ready.put(None)

    # ---------------------------------------------------------------------------------- run
    def serve(self, world_timeout: float = 120.0) -> int:
        """Run policies as steps arrive until the world ends; returns steps run in total."""
        self.batch.reset()
        started = time.monotonic()
        while not self._stop.is_set():
            try:
                item = self._ready.get(timeout=0.5)
            except queue.Empty:
                if not self._world_seen.is_set() and time.monotonic() - started > world_timeout:
                    self._halt(f"no world for run {self.run!r} within {world_timeout:g} s")
                continue
            if item is None:
                break
            with self._step_lock:
                self._run_ready(item)
                if self._ready.empty():  # nothing else to run now: send what it produced
                    self._flush()
        with self._step_lock:
            self._flush()
        if self.error is not None:
            raise self.error
        log.info("agents %s stop: %s (%d steps; %s)", _ids(self.ids), self.stop_reason,
                 sum(self.steps.values()), ", ".join(f"{k} {v}" for k, v in self.counters.items()))
        return sum(self.steps.values())

    def _run_ready(self, ready: list[tuple[int, int]]) -> None:
        """Run every step that the arrivals ``ready`` made runnable, round by round
        (``StepGate.rounds``), each round's agents stepped in one ``AgentBatch`` call."""
        for jobs in self.gate.rounds(ready):
            self._run_jobs(jobs)

    def _run_jobs(self, jobs: list[Job]) -> None:
        """Step ``jobs`` (agent, t, obs, inbox): one call for an atomic batch; if that raises,
        or for a batch of per-agent policies, one call per agent, so that only an agent whose
        own step fails reports ``policy_error``."""
        if self.batch.atomic and len(jobs) > 1:
            try:
                with self.phases.time("step"):
                    u, out = self.batch.step([j[0] for j in jobs], [j[2] for j in jobs],
                                             [j[3] for j in jobs])
            except Exception as e:  # noqa: BLE001 - find the agent whose step fails, below
                log.debug("a batch of %d agents failed (%s); stepping them one by one",
                          len(jobs), e)
            else:
                with self.phases.time("encode"):
                    self._reply_all([j[0] for j in jobs], [j[1] for j in jobs], u, out)
                return
        for i, t, obs, inbox in jobs:
            try:
                with self.phases.time("step"):
                    u, out = self.batch.step([i], [obs], [inbox])
            except PolicyUnavailable as e:  # expected (a silent commander): no traceback
                self.gate.count("policy_error")
                # only the step lock's holder steps agents: no other thread touches this
                self._unavailable[i] = self._unavailable.get(i, 0) + 1
                k = self._unavailable[i]
                if k == 1 or k % 100 == 0:
                    log.warning("step %d: %s; the world applies its fallback (%d step%s so "
                                "far)", t, e, k, "" if k == 1 else "s")
                self._send(i, "action", P.encode_policy_error(t, i))
                continue
            except Exception:
                log.exception("agent %d: policy failed at step %d; the world applies its "
                              "fallback (counted policy_error)", i, t)
                self.gate.count("policy_error")
                self._send(i, "action", P.encode_policy_error(t, i))
                continue
            self._reply(i, t, u[0], out[0])

    def _reply_all(self, ids: list[int], ts: list[int], u: np.ndarray, out) -> None:
        """``_reply`` of every agent of a batch step, encoded at once where the outboxes are
        one (K, P) float array (``batch_codec``: the same bytes)."""
        if not isinstance(out, np.ndarray) or out.ndim != 2 or \
                out.dtype not in (np.float32, np.float64):
            for i, t, u_i, payload in zip(ids, ts, u, out, strict=True):
                self._reply(i, t, u_i, payload)
            return
        outboxes = BC.encode_outboxes(ts, ids, out)
        actions = BC.encode_actions(ts, ids, u)
        for i, o, a in zip(ids, outboxes, actions, strict=True):
            self._send(i, "outbox", o)
            self._send(i, "action", a)
            self.steps[i] += 1

    def _reply(self, i: int, t: int, u: np.ndarray, payload: np.ndarray) -> None:
        self._send(i, "outbox", P.encode_outbox(t, i, np.asarray(payload)))
        self._send(i, "action", P.encode_action(t, i, np.asarray(u, dtype=np.float64)))
        self.steps[i] += 1

    def _send(self, i: int, leaf: str, payload: bytes) -> None:
        """Agent i's reply: held for this host's next batch if its observation came in one,
        else put on its own key."""
        if self.batches and self.gate.asked_in_batch(i):
            self._out[leaf].append(payload)
            return
        pub = self._action[i] if leaf == "action" else self._outbox[i]
        pub.put(payload, timestamp=self.session.new_timestamp())

    def _flush(self) -> None:
        """Put the held replies as one ``host/<name>/reply`` pair: outboxes, then actions (the
        order of each agent's own two puts)."""
        outboxes, actions = self._out["outbox"], self._out["action"]
        if outboxes or actions:
            t0 = time.perf_counter()
            self._out = {"outbox": [], "action": []}
            self._reply_pub.put(P.encode_pair(outboxes, actions),
                                timestamp=self.session.new_timestamp())
            self.phases.add("publish", time.perf_counter() - t0)

    def profile(self) -> dict[str, Any]:
        """Where this host's time went: milliseconds per lockstep round of each phase
        (``take obs`` / ``take inbox``: decoding and holding a batch; ``step``: the agents'
        ``AgentBatch.step``, split as ``step/<phase>`` where the batch keeps ``phases``, e.g.
        ``LearnedBatch``'s inputs, cnn, gnn, outputs; ``encode``: the replies; ``publish``:
        their put)."""
        rounds = max(self.steps.values(), default=0)
        ms = self.phases.per_step_ms(rounds)
        inner = getattr(self.batch, "phases", None)
        if inner is not None:
            ms.update({f"step/{k}": v for k, v in inner.per_step_ms(rounds).items()})
        return {"host": self.name, "ids": [int(i) for i in self.ids], "rounds": rounds,
                "ms_per_round": ms}


def served_ids(session: zenoh.Session, run: str, ids: Sequence[int], timeout: float = 2.0
               ) -> list[int]:
    """Which of ``ids`` already have an agent liveliness token up in ``run``."""
    want, up = set(ids), set()
    for reply in session.liveliness().get(P.agents_wildcard(run, "alive"), timeout=timeout):
        if reply.ok is None:
            continue
        try:
            up.add(P.parse_agent_key(str(reply.ok.key_expr), run, "alive"))
        except P.ProtocolError:
            continue
    return sorted(up & want)


def config_mismatch(mine: dict, world: dict) -> list[str]:
    """The FlockConfig fields on which an agent host's config and the world's differ."""
    return sorted(k for k in set(mine) | set(world) if mine.get(k) != world.get(k))


def fetch_world_config(session: zenoh.Session, run: str, timeout: float = 60.0) -> dict:
    """The world's ``world/config`` document (queried; retried until the world answers)."""
    key = P.world_key(run, "config")
    t_end = time.monotonic() + timeout
    while True:
        for reply in session.get(key, timeout=min(2.0, timeout)):
            if reply.ok is None:
                continue
            try:
                doc = json.loads(reply.ok.payload.to_bytes())
                if doc.get("type") != "config" or doc.get("version") != P.VERSION:
                    raise ValueError(f"type {doc.get('type')!r} version {doc.get('version')!r}")
                return doc
            except (ValueError, AttributeError) as e:
                raise P.ProtocolError(f"{key}: not a version-{P.VERSION} config ({e})") from None
        if time.monotonic() >= t_end:
            raise TimeoutError(f"no world answered {key} within {timeout:g} s; is the world of "
                               f"run {run!r} up and connected to the same router?")
        time.sleep(0.2)  # the world is not up yet: ask again


def _ids(ids: Sequence[int]) -> str:
    ids = list(ids)
    if ids and ids == list(range(ids[0], ids[-1] + 1)) and len(ids) > 2:
        return f"{ids[0]}..{ids[-1]}"
    return ",".join(map(str, ids))


def parse_ids(spec: str, n: int | None = None) -> list[int]:
    """'3' -> [3]; '0:4' -> 0..3; '1,5,7' -> [1, 5, 7]; distinct, below ``n`` if given."""
    return parse_index_list(spec, "agent ids", "I, START:STOP or a comma list", n,
                            distinct=True)
