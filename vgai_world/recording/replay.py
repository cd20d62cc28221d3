"""Replay a recording on Zenoh: plain republishing, or standing in for the world to check agents.

- ``republish``: every recorded runtime message is put again, byte for byte, on its key (or the
  same key under another run id), at the recorded pace (publish_time gaps / speed) or as fast as
  possible (speed 0). Recorder channels and image side channels are not republished (images
  travel inside their ``obs`` again).
- ``check``: replace the world. For each recorded step t it publishes the recorded ``inbox`` and
  ``obs`` of every agent (the world's and radio's outputs), waits for the live agents' ``action``
  and ``outbox`` of t, and compares them with the recorded ones (exactly, or within ``atol``).
  Inputs come from the recording, not from the live agents, so a divergence at t does not
  cascade into later steps' inputs. An agent is driven only on the steps it recorded an action
  for, so a real-time run (agents skipping to their newest observation) replays exactly. At
  the end it publishes the recorded ``end`` so the agents stop. Replay as a test of
  determinism, not just playback.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from vgai_world.recording import codec
from vgai_world.recording.reader import Recording, iter_messages
from vgai_world.runtime import protocol as P
from vgai_world.runtime.lockstep import Lockstep
from vgai_world.runtime.transport import publisher_options

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WireMessage:
    key: str
    payload: bytes
    type: str
    t: int
    agent: int
    publish_time: int


def wire_messages(path: Path | str, rec: Recording | None = None) -> Iterator[WireMessage]:
    """The recording's runtime messages as their original payloads, in file order."""
    rec = rec if rec is not None else Recording(Path(path))
    pending: dict[str, dict] = {}
    for m in iter_messages(path, rec):
        if m.schema == codec.RAW_IMAGE and not m.topic.startswith("/"):  # not a derived view
            pending[m.topic.removesuffix("/image")] = m.doc
            continue
        if not m.schema.startswith("vgai.") or "/recorder/" in m.topic:
            continue
        if m.schema == "vgai.config":  # recorded as the JSON bytes the world sent
            yield WireMessage(m.topic, m.data, "config", -1, -1, m.publish_time)
            continue
        try:
            doc = m.doc
            img = None
            if doc.get("type") == "obs" and "image_shape" in doc:
                idoc = pending.pop(m.topic, None)
                if idoc is None:
                    raise ValueError("its image is not in the recording")
                img = codec.image_from_doc(idoc)
            payload = codec.to_wire(doc, img)
        except (ValueError, KeyError, TypeError, P.ProtocolError) as e:
            log.warning("skipping the %s message at log_time %d: %s", m.topic, m.log_time, e)
            continue
        yield WireMessage(m.topic, payload, doc["type"], doc["t"], doc["agent"], m.publish_time)


def rekey(key: str, run: str, new_run: str | None) -> str:
    """``key`` moved from run ``run`` to ``new_run`` (unchanged if new_run is None)."""
    if new_run is None:
        return key
    prefix = P.run_root(run) + "/"
    if not key.startswith(prefix):
        raise ValueError(f"key {key!r} is not under {prefix}")
    return f"{P.run_root(new_run)}/{key[len(prefix):]}"


def run_of(key: str) -> str:
    return key.split("/")[2]


class Ros2Tap:
    """Also publishes a replayed run's world states and camera strips as ROS 2 topics
    (``runtime.ros2``, what ``vgai world --ros2`` publishes live); call it with every
    republished (key, payload), ``close()`` at the end. Its publishers are declared at the first
    state (N is known then; camera topics if that step's observations carried images)."""

    def __init__(self, session: zenoh.Session, domain: int = 0) -> None:
        self.session, self.domain = session, domain
        self.pub: Any = None
        self._images: dict[int, np.ndarray] = {}

    def __call__(self, key: str, payload: bytes) -> None:
        from vgai_world.runtime.ros2 import Ros2Publisher

        try:
            typ = P.message_head(payload)[0]
            if typ not in ("obs", "state"):
                return
            doc, image = codec.to_doc(P.decode(payload))
        except P.ProtocolError:  # a malformed payload is replayed as recorded, not bridged
            return
        if typ == "obs":
            if image is not None:
                self._images[doc["agent"]] = image
            return
        pos = codec.array(doc, "positions")
        if self.pub is None:
            self.pub = Ros2Publisher(self.session, len(pos), self.domain,
                                     images=bool(self._images), node="vgai_replay").__enter__()
        self.pub.state(pos)
        for i, img in sorted(self._images.items()):
            self.pub.camera(i, img)
        self._images.clear()

    def close(self) -> None:
        if self.pub is not None:
            self.pub.__exit__(None, None, None)


def republish(session: zenoh.Session, path: Path | str, speed: float = 1.0,
              as_run: str | None = None, tap: Callable[[str, bytes], None] | None = None
              ) -> tuple[int, Recording]:
    """Put every recorded message again (and hand each to ``tap``, e.g. a ``Ros2Tap``);
    returns (messages published, what the read found)."""
    rec = Recording(Path(path))
    pubs: dict[str, zenoh.Publisher] = {}
    count, t0_rec, t0_wall = 0, None, time.monotonic()
    try:
        for m in wire_messages(path, rec):
            key = rekey(m.key, run_of(m.key), as_run)
            if speed > 0:
                if t0_rec is None:
                    t0_rec = m.publish_time
                due = t0_wall + (m.publish_time - t0_rec) / 1e9 / speed
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)  # pacing to the recorded clock, not waiting for luck
            if key not in pubs:
                pubs[key] = session.declare_publisher(key, **publisher_options())
            pubs[key].put(m.payload)
            if tap is not None:
                tap(key, m.payload)
            count += 1
    finally:
        for p in pubs.values():
            p.undeclare()
    return count, rec


@dataclass
class Divergence:
    t: int
    agent: int
    what: str
    """'action' or 'outbox' (or 'missing': no answer within the deadline)."""
    recorded: np.ndarray | None
    live: np.ndarray | None

    def __str__(self) -> str:
        if self.what == "missing":
            return f"step {self.t}, agent {self.agent}: no action from the live agent"
        diff = (np.max(np.abs(self.live - self.recorded))
                if self.live is not None and self.recorded is not None
                and self.live.shape == self.recorded.shape else float("nan"))
        return (f"step {self.t}, agent {self.agent}: {self.what} recorded {self.recorded} but "
                f"the live agent produced {self.live} (max |diff| {diff:.3g})")


@dataclass
class CheckResult:
    steps: int = 0
    compared: int = 0
    divergences: list[Divergence] = field(default_factory=list)
    truncated: bool = False
    gap: tuple[int, int] | None = None
    """(first, last) step of the first run of steps the recording has no agent messages of
    (a lost chunk): the check stopped before it, since no live agent can be stepped past a
    step it was never given."""

    @property
    def ok(self) -> bool:
        return self.compared > 0 and not self.divergences and self.gap is None

    @property
    def first(self) -> Divergence | None:
        return self.divergences[0] if self.divergences else None


def check(session: zenoh.Session, path: Path | str, as_run: str, deadline: float = 10.0,
          wait_timeout: float = 60.0, atol: float = 0.0, ready: threading.Event | None = None
          ) -> CheckResult:
    """Stand in for the world of a recording under run id ``as_run`` and compare live agents'
    outputs with the recorded ones (see the module docstring)."""
    rec = Recording(Path(path))
    steps: dict[int, dict[str, dict[int, bytes]]] = {}
    end = None
    for m in wire_messages(path, rec):
        if m.type in ("obs", "inbox", "action", "outbox"):
            steps.setdefault(m.t, {}).setdefault(m.type, {})[m.agent] = m.payload
        elif m.type == "end":
            end = m.payload
    res = CheckResult(truncated=rec.truncated)
    if not steps:
        raise ValueError(f"{path}: no agent messages to replay"
                         + (f" (truncated: {rec.problem})" if rec.truncated else ""))
    agents = sorted({i for s in steps.values() for i in s.get("obs", {})})
    col = Lockstep(as_run, max(agents) + 1)
    decls = col.declare(session)
    pub = publisher_options()
    pubs = {(i, leaf): session.declare_publisher(P.agent_key(as_run, i, leaf), **pub)
            for i in agents for leaf in ("obs", "inbox")}
    end_pub = session.declare_publisher(P.world_key(as_run, "end"), **pub)
    # agents check their config against the world's (config handshake): serve the recorded one
    full = json.loads(rec.metadata.get("vgai.run", {}).get("full") or "{}")
    doc = json.dumps(full if full.get("type") == "config" else
                     {"type": "config", "version": P.VERSION, "flock": rec.config})
    cfg_key = P.world_key(as_run, "config")
    decls.append(session.declare_queryable(cfg_key, zenoh.handlers.Callback(
        lambda q: q.reply(cfg_key, doc), indirect=False)))
    token = session.liveliness().declare_token(P.world_key(as_run, "alive"))
    if ready is not None:
        ready.set()
    try:
        if not col.wait_until(lambda: set(agents) <= col.alive, wait_timeout):
            raise TimeoutError(
                f"live agents {sorted(set(agents) - col.alive)} of run {as_run!r} did not "
                f"appear within {wait_timeout:g} s")
        order, res.gap = contiguous_steps(steps)
        for t in order:
            _check_step(res, t, steps[t], agents, pubs, col, deadline, atol)
        last = order[-1] + 1
        end_pub.put(end if end is not None else P.encode_end(
            last, np.zeros((len(agents), 2)), np.zeros((len(agents), 2)), {}))
    finally:
        for d in [token, *decls, *pubs.values(), end_pub]:
            try:
                d.undeclare()
            except Exception:  # session closed under us
                pass
    return res


def contiguous_steps(steps: Iterable[int]) -> tuple[list[int], tuple[int, int] | None]:
    """The steps up to the first gap, and that gap (first and last missing step) or None."""
    order = sorted(steps)
    for a, b in zip(order, order[1:], strict=False):
        if b != a + 1:
            return order[: order.index(a) + 1], (a + 1, b - 1)
    return order, None


def _check_step(res: CheckResult, t: int, s: dict[str, dict[int, bytes]], agents: list[int],
                pubs: dict, col: Lockstep, deadline: float, atol: float) -> None:
    """Publish step t's recorded inputs, collect the live agents' replies, compare."""
    col.begin(t)
    for i in agents:
        # only the steps an agent acted on: a real-time agent that skipped a step to act on a
        # newer one (or a dead one) must not be stepped here either, or its state would differ
        if i in s.get("inbox", {}) and i in s.get("obs", {}) and i in s.get("action", {}):
            pubs[(i, "inbox")].put(s["inbox"][i])
            pubs[(i, "obs")].put(s["obs"][i])
    want = sorted(s.get("action", {}))
    got_a, got_o, _ = col.collect(deadline, want)
    res.steps += 1
    for i in want:
        rec_a = P.decode_action(s["action"][i])[2]
        if i not in got_a:
            res.divergences.append(Divergence(t, i, "missing", rec_a, None))
            continue
        res.compared += 1
        if not _same(rec_a, got_a[i], atol):
            res.divergences.append(Divergence(t, i, "action", rec_a, got_a[i]))
        if i in s.get("outbox", {}) and i in got_o:
            rec_o = P.decode_outbox(s["outbox"][i])[2]
            if not _same(rec_o, got_o[i], atol):
                res.divergences.append(Divergence(t, i, "outbox", rec_o, got_o[i]))
    if res.divergences and res.divergences[0].t == t and len(res.divergences) == 1:
        log.warning("first divergence: %s", res.divergences[0])


def _same(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    if a.shape != b.shape:
        return False
    return bool(np.array_equal(a, b)) if atol == 0 else bool(np.allclose(a, b, rtol=0, atol=atol))


__all__ = ["CheckResult", "Divergence", "WireMessage", "check", "contiguous_steps", "rekey",
           "republish",
           "wire_messages"]
