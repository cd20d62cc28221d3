"""An agent host's input gate and step scheduler, without Zenoh: which inputs a step needs,
which are held, which are rejected (and why), and which step each agent runs next.

Every hosted agent i runs step t once both its observation and its inbox of step t are in.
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
sends one inbox per step, the whole step). ``world/end`` is believed only once it is
plausible: its step is the run's ``steps`` (when known) and every hosted agent has been given
the observation of the step before it (the world publishes ``end`` after the last step's
observations, over the same link); an earlier one is ``rejected`` and the agents go on (not
with ``newest_only``, whose agents may not be given every step).

With ``newest_only`` (the world's real-time mode) an agent that fell behind acts on its newest
complete step only: a step whose observation and inbox arrived while a newer complete one is
waiting is skipped (no action, no outbox for it; the next step to run moves past it), and any
step after the last one run may be the next (``replay --check`` drives only the steps a
real-time agent acted on); the late rest of a skipped step is dropped, not counted stale.

A host batch's items (``host/<name>/obs`` and ``inbox``) are taken exactly as the same bytes on
their agents' keys would be: decoded at once where ``batch_codec`` can, else one by one.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable, Iterator, Sequence

import numpy as np

from vgai_world.core.controller import AgentObs, Inbox, Message
from vgai_world.runtime import batch_codec as BC
from vgai_world.runtime import protocol as P

AHEAD = 8
"""Steps ahead of the next one an input may arrive and be held (a backlog after a stall)."""
HOST_COUNTERS = ("malformed", "stale", "rejected", "duplicate", "policy_error")

Job = tuple[int, int, AgentObs, Sequence[Message]]
"""(agent, t, observation, inbox): one agent's step to run."""


class StepGate:
    """The held inputs and the counters of a host's agents ``ids`` in run ``run``; thread-safe
    (Zenoh's callback threads take inputs while the host's worker takes steps).

    ``n`` (agents in the run) and ``payload_nbytes`` (bytes of one outbox of this controller; 0:
    unchecked) bound what an inbox may contain; ``newest_only``: the world's real-time mode;
    ``steps``: the run's T, which a genuine ``end`` carries (module docstring). Rejections are
    logged on ``log`` (the host's logger: its lines read the same whoever checks)."""

    def __init__(self, run: str, ids: Iterable[int], n: int | None = None,
                 payload_nbytes: int = 0, newest_only: bool = False, steps: int | None = None,
                 log: logging.Logger | None = None) -> None:
        self.run = P.check_run(run)
        self.agents = frozenset(ids)
        """The agent ids whose inputs this gate takes."""
        self.ids: Sequence[int] = sorted(self.agents)
        self.n, self.payload_nbytes = n, payload_nbytes
        self.newest_only = newest_only
        self.total_steps = steps
        """The run's steps T (FlockConfig.steps): the only step a genuine ``end`` carries."""
        self.skipped = 0
        """Steps skipped by ``newest_only``."""
        self.next_t = {i: 0 for i in self.agents}
        """Agent -> the only step it may run next."""
        self.seen_obs = {i: -1 for i in self.agents}
        """Agent -> the latest step whose observation it was given (held or run)."""
        self.counters = {k: 0 for k in HOST_COUNTERS}
        self.malformed = 0
        self._log = log or logging.getLogger(__name__)
        self._lock = threading.Lock()
        self._obs: dict[int, dict[int, AgentObs]] = {i: {} for i in self.ids}
        self._inbox: dict[int, dict[int, Sequence[Message]]] = {i: {} for i in self.ids}
        self._asked_in_batch: dict[int, bool] = {}
        """Agent -> whether its latest observation came in a batch: it answers the same way
        (a world that never saw this host's token, e.g. one denied by access control, or
        ``vgai replay``, gets per-agent replies)."""

    # ------------------------------------------------------------------------------- verdicts
    def reject(self, key: str, why: object, counter: str = "malformed") -> None:
        """Count an input on ``key`` under ``counter`` and log why it was turned away."""
        self.count(counter)
        self._log.warning("rejected %s message on %s: %s", counter, key, why)

    def count(self, counter: str) -> None:
        with self._lock:
            self.counters[counter] += 1
            if counter == "malformed":
                self.malformed += 1

    def asked_in_batch(self, i: int) -> bool:
        """Whether agent i's latest observation came in a host batch (its reply goes in one)."""
        return self._asked_in_batch.get(i, False)

    def check_inbox(self, i: int, t: int, senders: np.ndarray, sent: np.ndarray,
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
                self.reject(P.agent_key(self.run, i, "inbox"),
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

    # ---------------------------------------------------------------------------------- inputs
    def take_obs(self, i: int, buf: bytes | memoryview, key: str, batched: bool = False
                 ) -> tuple[int, int] | None:
        """Agent i's observation as it came on ``key``; (i, t) if it completes step t."""
        try:
            obs = P.decode_obs(buf)
            if obs.agent != i:
                raise P.ProtocolError(f"observation for agent {obs.agent} on agent {i}'s key")
        except P.ProtocolError as e:
            self.reject(key, e)
            return None
        return self._arrived(i, obs.t, self._obs, obs, key, batched)

    def take_inbox(self, i: int, buf: bytes | memoryview, key: str) -> tuple[int, int] | None:
        """Agent i's inbox as it came on ``key``; (i, t) if it completes step t."""
        try:
            t, agent, senders, sent, payloads = P.decode_inbox_arrays(buf)
            if agent != i:
                raise P.ProtocolError(f"inbox for agent {agent} on agent {i}'s key")
            msgs = self.check_inbox(i, t, senders, sent, payloads)
        except P.ProtocolError as e:
            self.reject(key, e)
            return None
        return self._arrived(i, t, self._inbox, msgs, key)

    def take_batch(self, leaf: str, buf: bytes | memoryview, key: str
                   ) -> list[tuple[int, int]] | None:
        """A ``host/<name>/<leaf>`` batch (``obs`` or ``inbox``): each item taken as if it had
        come on its agent's key (it must name one of these agents); the (agent, t) it
        completes, or None if the batch itself is malformed. The batch is decoded at once
        (``batch_codec``: the same values and verdicts as the per-message decoders) and its
        items held under one lock; an item the batch decoder leaves out (anything but the
        common form) is decoded alone, in its place, so every item is held in batch order."""
        inbox = leaf == "inbox"
        into = self._inbox if inbox else self._obs
        try:
            _, items = P.decode_batch(buf)
        except P.ProtocolError as e:
            self.reject(key, e)
            return None
        decoded = BC.decode_inboxes(items, self.n) if inbox else BC.decode_obs_states(items)
        ready: list[tuple[int, int]] = []
        run: list[tuple[int, int, object]] = []
        for item, got in zip(items, decoded, strict=True):
            fast = self._fast_item(got, inbox)
            if fast is not None:
                run.append(fast)
                continue
            ready += self._hold_all(run, into, key, batched=not inbox)
            run = []
            try:
                _, _, agent = P.message_head(item)
            except P.ProtocolError as e:
                self.reject(key, e)
                continue
            if agent not in self.agents:
                self.reject(key, f"a {leaf} for agent {agent}, not one of this host's")
                continue
            got1 = (self.take_inbox(agent, item, key) if inbox else
                    self.take_obs(agent, item, key, batched=True))
            if got1 is not None:
                ready.append(got1)
        ready += self._hold_all(run, into, key, batched=not inbox)
        return ready

    def _fast_item(self, got: object, inbox: bool) -> tuple[int, int, object] | None:
        """(agent, t, what to hold) of a batch-decoded item, if it can be held as is."""
        if got is None:
            return None
        if not inbox:
            return (got.agent, got.t, got) if got.agent in self.agents else None
        t, agent, senders, sent, pay = got
        if agent not in self.agents or (self.payload_nbytes and len(senders) and
                                        pay[0].nbytes != self.payload_nbytes):
            return None  # the per-message path drops the odd-sized messages alone
        return agent, t, Inbox(senders, sent, pay, pay)

    def take_end(self, buf: bytes, key: str) -> int | None:
        """The step of a plausible ``world/end`` (module docstring); None, counted, for one
        that is malformed or not plausible yet."""
        try:
            t, _, _, _ = P.decode_end(buf)
        except P.ProtocolError as e:
            self.reject(key, e)
            return None
        if not self.newest_only:
            with self._lock:
                behind = sorted(i for i, s in self.seen_obs.items() if s < t - 1)
            if self.total_steps is not None and t != self.total_steps:
                self.reject(key, f"an end after {t} steps in a run of {self.total_steps}; "
                                 f"going on", "rejected")
                return None
            if behind:
                self.reject(key, f"an end after {t} steps, but agents {behind} were not given "
                                 f"step {t - 1} yet; going on", "rejected")
                return None
        return t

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
            self.reject(key, w, counter)
        return ready

    def _arrived(self, i: int, t: int, into: dict, item: object, key: str,
                 batched: bool = False) -> tuple[int, int] | None:
        """Hold agent i's input of step t; (i, t) if that completes a step to run.
        ``batched``: an observation that came in a host batch (its reply goes in one)."""
        with self._lock:
            why, counter, ready = self._hold(i, t, into, item, batched)
        if why:
            self.reject(key, why, counter)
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

    # ------------------------------------------------------------------------------- schedule
    def rounds(self, ready: list[tuple[int, int]]) -> Iterator[list[Job]]:
        """The steps that the arrivals ``ready`` made runnable, in rounds: a round takes each
        agent's next runnable step (``take_next``), to be stepped in one ``AgentBatch`` call;
        the agents of a round go again once it has run, for held later steps."""
        agents = list(dict.fromkeys(i for i, _ in ready))
        while agents:
            jobs = [job for i in agents if (job := self.take_next(i)) is not None]
            if not jobs:
                return
            yield jobs
            agents = [job[0] for job in jobs]

    def take_next(self, i: int) -> Job | None:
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
