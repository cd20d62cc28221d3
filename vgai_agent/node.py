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
exactly as the same bytes on that agent's key would be (the checks below, per message). An
agent whose observation came in a batch answers in one: the steps a batch completes run at once
on the batch's callback thread when the agents step in one vectorized call (``_run_now``;
else, and with ``newest_only``, on the worker thread), and their replies go out as one
``host/<name>/outbox`` and then one ``host/<name>/action`` batch (one pair per step in
lockstep; the worker puts the replies it holds whenever it has nothing more to run); an
agent asked on its own keys (a world that never saw the host's token, e.g. because access
control denied it, or ``vgai replay``) answers on its own keys.

Inputs are checked before they touch a policy (defence in depth under the router's access
control, docs/RUNTIME.md "Trust model"): agent i runs step t only if t is the step after the
last one it ran (the world starts every agent at 0 and publishes every step to every agent, in
order); an observation or inbox for an earlier step is ``stale``, one more than ``AHEAD`` steps
ahead is ``rejected`` (not with ``newest_only``: a real-time agent may fall any number of
steps behind the world's clock; there the router's access control is the defence), a second
copy for a step is a ``duplicate``; an inbox must hold distinct senders in 0..n-1 other than
i, each sent before t (else it cannot come from the radio: the whole inbox is ``malformed``).
A rejected input is counted and logged, never reaches the policy (a recurrent policy's hidden
state does not move) and never evicts the genuine pending input. A message in an inbox whose
payload is not the size this controller sends (``payload_nbytes``) is dropped alone and
counted ``malformed``: the radio relays whatever a sender put on its own outbox, so a faulty
or hostile neighbour costs its own message, never the rest of the inbox (or, since the radio
sends one inbox per step, the whole step). A policy that raises is reported to the world
(``protocol.encode_policy_error``: counted ``policy_error``, fallback at once) instead of
letting the deadline pass. ``world/end`` is believed only once it is plausible: its step is
the run's ``steps`` (when known) and every hosted agent has been given the observation of the
step before it (the world publishes ``end`` after the last step's observations, over the same
link); an earlier one is ``rejected`` and the agents go on (not with ``newest_only``, whose
agents may not be given every step).

With ``newest_only`` (the world's real-time mode) an agent that fell behind acts on its newest
complete step only: a step whose observation and inbox arrived while a newer complete one is
waiting is skipped (no action, no outbox for it; the next step to run moves past it), and any
step after the last one run may be the next (``replay --check`` drives only the steps a
real-time agent acted on); the late rest of a skipped step is dropped, not counted stale.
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

from vgai_world.core.config import parse_index_list
from vgai_world.core.controller import (
    AgentBatch,
    AgentObs,
    AgentPolicy,
    Inbox,
    Message,
    PerAgentBatch,
    PolicyUnavailable,
)
from vgai_world.core.timing import PhaseTimes
from vgai_world.runtime import batch_codec as BC
from vgai_world.runtime import protocol as P
from vgai_world.runtime.declarations import undeclare_all
from vgai_world.runtime.transport import publisher_options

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


AHEAD = 8
"""Steps ahead of the next one an input may arrive and be held (a backlog after a stall)."""
HOST_COUNTERS = ("malformed", "stale", "rejected", "duplicate", "policy_error")


class IdsTaken(RuntimeError):
    """Another host already serves some of these agent ids in this run."""


class AgentHost:
    """Hosts ``policies[i]`` for the agent ids given; a context manager over its declarations.

    ``n`` (agents in the run) and ``payload_nbytes`` (bytes of one outbox of this controller; 0:
    unchecked) bound what an inbox may contain; ``newest_only``: the world's real-time mode;
    ``steps``: the run's T, which a genuine ``end`` carries (module docstring)."""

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
        self._out: dict[str, list[bytes]] = {"outbox": [], "action": []}
        self._asked_in_batch: dict[int, bool] = {}
        """Agent -> whether its latest observation came in a batch: it answers the same way
        (a world that never saw this host's token, e.g. one denied by access control, or
        ``vgai replay``, gets per-agent replies)."""
        self.newest_only = newest_only
        self.total_steps = steps
        """The run's steps T (FlockConfig.steps): the only step a genuine ``end`` carries."""
        self.skipped = 0
        """Steps skipped by ``newest_only``."""
        self.n, self.payload_nbytes = n, payload_nbytes
        self.next_t = {i: 0 for i in self.policies}
        """Agent -> the only step it may run next."""
        self.seen_obs = {i: -1 for i in self.policies}
        """Agent -> the latest step whose observation it was given (held or run)."""
        self.counters = {k: 0 for k in HOST_COUNTERS}
        self.ids: Sequence[int] = sorted(self.policies)
        self._lock = threading.Lock()
        self._step_lock = threading.Lock()
        """Held while agents step and replies go out: by the worker, or a batch's callback."""
        self.error: Exception | None = None
        """What stopped a batch's callback from stepping (``serve`` raises it)."""
        self._obs: dict[int, dict[int, AgentObs]] = {i: {} for i in self.ids}
        self._inbox: dict[int, dict[int, list[Message]]] = {i: {} for i in self.ids}
        self._ready: queue.Queue[list[tuple[int, int]] | None] = queue.Queue()
        self._world_seen = threading.Event()
        self._stop = threading.Event()
        self.stop_reason = ""
        self.malformed = 0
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
    def _reject(self, key: str, why: object, counter: str = "malformed") -> None:
        with self._lock:
            self.counters[counter] += 1
            if counter == "malformed":
                self.malformed += 1
        log.warning("rejected %s message on %s: %s", counter, key, why)

    def _check_inbox(self, i: int, t: int, senders: np.ndarray, sent: np.ndarray,
                     payloads: list[np.ndarray] | np.ndarray) -> Sequence[Message]:
        """The inbox's messages without the payloads of a size this controller never sends
        (each dropped is counted malformed); ProtocolError unless they could come from the
        radio for agent i at step t. Checked on the arrays at once; the first failing rule is
        then found message by message, for its reason."""
        s = senders.astype(np.int64)
        ok = bool((np.diff(s) > 0).all() and not (s == i).any() and (sent < t).all()
                  and (self.n is None or not (s >= self.n).any()))
        if not ok:
            self._explain_bad_inbox(i, t, s.tolist(), sent.tolist())
        if isinstance(payloads, np.ndarray):  # one size: all kept, or all dropped below
            if not len(payloads) or not self.payload_nbytes or \
                    payloads[0].nbytes == self.payload_nbytes:
                return Inbox(s.tolist(), sent.tolist(), payloads, payloads)
            payloads = list(payloads)
        inbox = Inbox(s.tolist(), sent.tolist(), payloads)
        if not self.payload_nbytes or all(p.nbytes == self.payload_nbytes for p in payloads):
            return inbox
        keep = [m for m in inbox if m.payload.nbytes == self.payload_nbytes]
        for m in inbox:
            if m.payload.nbytes != self.payload_nbytes:
                self._reject(P.agent_key(self.run, i, "inbox"),
                             f"step {t}: dropped sender {m.sender}'s message of "
                             f"{m.payload.nbytes} bytes (this controller sends "
                             f"{self.payload_nbytes}); kept the other {len(keep)}")
        return keep

    def _explain_bad_inbox(self, i: int, t: int, senders: list[int], sent: list[int]) -> None:
        """ProtocolError with the first reason the inbox cannot come from the radio (senders
        not ascending is the radio's order only: repeats are the error, order is not)."""
        if len(set(senders)) != len(senders):
            raise P.ProtocolError(f"inbox of agent {i} at step {t} repeats a sender: {senders}")
        for j, ts in zip(senders, sent, strict=True):
            if j == i or (self.n is not None and j >= self.n):
                raise P.ProtocolError(f"inbox of agent {i}: sender {j} is not another "
                                      f"agent of 0..{(self.n or 0) - 1}")
            if not ts < t:
                raise P.ProtocolError(f"inbox of agent {i} at step {t}: a message sent at step "
                                      f"{ts}, not before")

    def _obs_cb(self, i: int):
        def on_obs(sample: zenoh.Sample) -> None:
            ready = self._take_obs(i, sample.payload.to_bytes(), str(sample.key_expr))
            if ready is not None:
                self._ready.put([ready])
        return on_obs

    def _inbox_cb(self, i: int):
        def on_inbox(sample: zenoh.Sample) -> None:
            ready = self._take_inbox(i, sample.payload.to_bytes(), str(sample.key_expr))
            if ready is not None:
                self._ready.put([ready])
        return on_inbox

    def _batch_cb(self, leaf: str):
        """A ``host/<name>/<leaf>`` batch: each item is taken as if it had come on its agent's
        key (it must name one of this host's agents); the steps it completes run together
        (at once, ``_run_now``, or on the worker). The batch is decoded at once
        (``batch_codec``: the same values and verdicts as the per-message decoders) and its
        items held under one lock; an item the batch decoder leaves out (anything but the
        common form) is decoded alone, in its place, so every item is held in batch order."""
        inbox = leaf == "inbox"
        into = self._inbox if inbox else self._obs

        def take(i: int, item: memoryview, key: str) -> tuple[int, int] | None:
            if inbox:
                return self._take_inbox(i, item, key)
            return self._take_obs(i, item, key, batched=True)

        def fast_item(got) -> tuple[int, int, object] | None:
            """(agent, t, what to hold) of a batch-decoded item, if it can be held as is."""
            if got is None:
                return None
            if not inbox:
                return (got.agent, got.t, got) if got.agent in self.policies else None
            t, agent, senders, sent, pay = got
            if agent not in self.policies or (self.payload_nbytes and len(senders) and
                                              pay[0].nbytes != self.payload_nbytes):
                return None  # the per-message path drops the odd-sized messages alone
            return agent, t, Inbox(senders, sent, pay, pay)

        def on_batch(sample: zenoh.Sample) -> None:
            t0 = time.perf_counter()
            key = str(sample.key_expr)
            try:
                _, items = P.decode_batch(sample.payload.to_bytes())
            except P.ProtocolError as e:
                self._reject(key, e)
                return
            decoded = (BC.decode_inboxes(items, self.n) if inbox else
                       BC.decode_obs_states(items))
            ready: list[tuple[int, int]] = []
            run: list[tuple[int, int, object]] = []
            for item, got in zip(items, decoded, strict=True):
                fast = fast_item(got)
                if fast is not None:
                    run.append(fast)
                    continue
                ready += self._hold_all(run, into, key, batched=not inbox)
                run = []
                try:
                    _, _, agent = P.message_head(item)
                except P.ProtocolError as e:
                    self._reject(key, e)
                    continue
                if agent not in self.policies:
                    self._reject(key, f"a {leaf} for agent {agent}, not one of this host's")
                    continue
                got1 = take(agent, item, key)
                if got1 is not None:
                    ready.append(got1)
            ready += self._hold_all(run, into, key, batched=not inbox)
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

    def _hold_all(self, items: list[tuple[int, int, object]], into: dict, key: str,
                  batched: bool) -> list[tuple[int, int]]:
        """``_arrived`` of every (agent, t, input) of ``items`` under one lock."""
        if not items:
            return []
        ready, why = [], []
        with self._lock:
            for i, t, item in items:
                w, counter, done = self._hold(i, t, into, item, batched)
                if w:
                    why.append((w, counter))
                elif done:
                    ready.append((i, t))
        for w, counter in why:
            self._reject(key, w, counter)
        return ready

    def _take_obs(self, i: int, buf: bytes | memoryview, key: str, batched: bool = False
                  ) -> tuple[int, int] | None:
        try:
            obs = P.decode_obs(buf)
            if obs.agent != i:
                raise P.ProtocolError(f"observation for agent {obs.agent} on agent {i}'s key")
        except P.ProtocolError as e:
            self._reject(key, e)
            return None
        return self._arrived(i, obs.t, self._obs, obs, key, batched)

    def _take_inbox(self, i: int, buf: bytes | memoryview, key: str) -> tuple[int, int] | None:
        try:
            t, agent, senders, sent, payloads = P.decode_inbox_arrays(buf)
            if agent != i:
                raise P.ProtocolError(f"inbox for agent {agent} on agent {i}'s key")
            msgs = self._check_inbox(i, t, senders, sent, payloads)
        except P.ProtocolError as e:
            self._reject(key, e)
            return None
        return self._arrived(i, t, self._inbox, msgs, key)

    def _arrived(self, i: int, t: int, into: dict, item: object, key: str,
                 batched: bool = False) -> tuple[int, int] | None:
        """Hold agent i's input of step t; (i, t) if that completes a step to run.
        ``batched``: an observation that came in a host batch (its reply goes in one)."""
        with self._lock:
            why, counter, ready = self._hold(i, t, into, item, batched)
        if why:
            self._reject(key, why, counter)
        return (i, t) if ready else None

    def _hold(self, i: int, t: int, into: dict, item: object, batched: bool
              ) -> tuple[str, str, bool]:
        """(holding ``_lock``) ``_arrived``'s decision: (why rejected or "", its counter,
        whether step t of agent i is now complete)."""
        nxt = self.next_t[i]
        if t < nxt and self.newest_only:  # the rest of a step skipped for a newer one
            return "", "", False
        if t < nxt:
            return f"step {t} already ran (next is {nxt})", "stale", False
        if t > nxt + AHEAD and not self.newest_only:
            return f"step {t} is more than {AHEAD} steps ahead of {nxt}", "rejected", False
        if t in into[i]:
            return f"a second copy for step {t}; kept the first", "duplicate", False
        into[i][t] = item
        if into is self._obs:
            self.seen_obs[i] = max(self.seen_obs[i], t)
            self._asked_in_batch[i] = batched
        return "", "", t in self._obs[i] and t in self._inbox[i]

    def _on_end(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            t, _, _, counters = P.decode_end(sample.payload.to_bytes())
        except P.ProtocolError as e:
            self._reject(key, e)
            return
        if not self.newest_only:
            with self._lock:
                behind = sorted(i for i, s in self.seen_obs.items() if s < t - 1)
            if self.total_steps is not None and t != self.total_steps:
                self._reject(key, f"an end after {t} steps in a run of {self.total_steps}; "
                                  f"going on", "rejected")
                return
            if behind:
                self._reject(key, f"an end after {t} steps, but agents {behind} were not given "
                                  f"step {t - 1} yet; going on", "rejected")
                return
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
        """Run every step that the arrivals ``ready`` made runnable, in rounds: a round takes
        each agent's next runnable step (``_take_next``) and steps them all in one
        ``AgentBatch`` call; the agents that ran go again, for held later steps."""
        agents = list(dict.fromkeys(i for i, _ in ready))
        while agents:
            jobs = [job for i in agents if (job := self._take_next(i)) is not None]
            if not jobs:
                return
            self._run_jobs(jobs)
            agents = [job[0] for job in jobs]

    def _take_next(self, i: int) -> tuple[int, int, AgentObs, Sequence[Message]] | None:
        """Agent i's next step to run, its inputs taken off the held ones: step ``next_t[i]``
        once both its inputs are in (a later step waits until its turn). With ``newest_only``
        the step is the newest complete one after the last step run, and every older held
        input is dropped (counted ``skipped`` if it was complete)."""
        with self._lock:
            if self.newest_only:
                complete = [k for k in self._obs[i] if k in self._inbox[i]]
                if not complete:
                    return None
                t = max(complete)
                self.skipped += len(complete) - 1
                for held in (self._obs[i], self._inbox[i]):
                    for old in [k for k in held if k < t]:
                        del held[old]
            else:
                t = self.next_t[i]
                if t not in self._obs[i] or t not in self._inbox[i]:
                    return None
            obs, inbox = self._obs[i].pop(t), self._inbox[i].pop(t)
            self.next_t[i] = t + 1
        return i, t, obs, inbox

    def _run_jobs(self, jobs: list[tuple[int, int, AgentObs, Sequence[Message]]]) -> None:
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
                with self._lock:
                    self.counters["policy_error"] += 1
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
                with self._lock:
                    self.counters["policy_error"] += 1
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
        if self.batches and self._asked_in_batch.get(i, False):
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
