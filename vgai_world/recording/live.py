"""Live view of a run: a Zenoh subscriber of the world's outputs, not the step loop.

The viewer is its own process (``vgai viz --live``, started by ``vgai swarm --viz`` or
``--foxglove``), like the recorder: it subscribes to ``vgai/@v1/<run>/world/{state,links,end,
config}`` (and, with ``images``, ``agent/*/obs`` for the camera strips) with direct callbacks that
only enqueue, and its main thread hands each message to its sinks: ``RerunSink`` logs the
entities of ``viz.RunLogger`` (what ``vgai viz`` makes from a recording), ``FoxgloveSink``
(``foxglove_live``) the channels of the MCAP to a Foxglove WebSocket server. The world never
waits for it; a slow viewer only delays its own view. It declares
``vgai/@v1/<run>/viewer/alive`` once subscribed.

Rerun sinks (``make_stream``; any combination): ``serve`` = a gRPC server on ``bind:port`` that
viewers connect to (``rerun rerun+http://127.0.0.1:PORT/proxy``; it buffers for late viewers);
``connect`` = push to a running viewer's URL; ``spawn`` = start the native ``rerun`` viewer
(needs a display: ``has_display``); ``save`` = also write the stream to an .rrd.
It stops ``linger`` seconds after the world's ``end`` message, on ``stop()`` (SIGTERM/SIGINT),
or at ``timeout``.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import sys
import threading
import time
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import zenoh

from vgai_world.recording import codec
from vgai_world.recording.viz import RunLogger, blueprint
from vgai_world.runtime import protocol as P
from vgai_world.runtime.declarations import undeclare_all

log = logging.getLogger(__name__)

WORLD_UP = "<world up>"
"""Queue marker (not a key): the world's liveliness token appeared."""
VIEWER_LEAF = "viewer/alive"
"""Liveliness token of a live viewer, under ``vgai/@v1/<run>/``."""


def has_display() -> bool:
    """Whether a native viewer window can open here (X11 or Wayland on Linux)."""
    if sys.platform != "linux":
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


NO_DISPLAY = ("no display to open the Rerun viewer on (DISPLAY and WAYLAND_DISPLAY are unset); "
              "open the .rrd on a machine with one (`rerun FILE.rrd`), or stream with --serve "
              "PORT and connect a viewer (`rerun rerun+http://HOST:PORT/proxy`)")
"""The one-line error of ``--spawn`` without a display."""
SPAWN_PORT = 9876
"""Port of a viewer started by ``spawn`` (the Rerun viewer's default)."""


def rerun_binary() -> str | None:
    """Path of the native ``rerun`` viewer/CLI binary that ships with rerun-sdk
    (``rerun_cli/rerun``), None without it. Start this, not the ``rerun`` console script, when
    the process must be stopped again (a client saving a stream, a test, a benchmark): the
    script is a Python wrapper that runs the binary as its child, so a SIGTERM to it leaves the
    binary running and a SIGINT makes it kill the binary without reaping it."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        return None
    exe = Path(spec.origin).parent / "rerun"
    return str(exe) if os.access(exe, os.X_OK) else None


def make_stream(run: str, *, serve: int | None = None, bind: str = "127.0.0.1",
                connect: str | None = None, spawn: bool = False, save: Path | None = None,
                n_cameras: int = 0) -> tuple[Any, str | None]:
    """A Rerun recording stream of run ``run`` with the requested sinks (see the module
    docstring) and the default blueprint; returns (stream, URL viewers connect to or None).
    ``spawn`` without a display raises RuntimeError(NO_DISPLAY)."""
    import rerun as rr

    if spawn and not has_display():
        raise RuntimeError(NO_DISPLAY)
    rec = rr.RecordingStream("vgai", recording_id=f"vgai-{run}")
    bp = blueprint(n_cameras)
    sinks: list[Any] = []
    url = None
    if serve is not None:
        sinks.append(rr.GrpcServerSink(bind_ip=bind, port=serve))
        url = f"rerun+http://{'127.0.0.1' if bind in ('0.0.0.0', '::') else bind}:{serve}/proxy"
    if connect is not None:
        sinks.append(rr.GrpcSink(connect))
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(save)))
    if spawn:  # the native viewer listens on its default port; stream to it like any viewer
        rr.spawn(port=SPAWN_PORT, connect=False)
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy"))
    if not sinks:
        raise ValueError("no Rerun sink: give serve, connect, spawn or save")
    rec.set_sinks(*sinks, default_blueprint=bp)
    return rec, url


class LiveSink(Protocol):
    """Where a live view puts a run: Rerun (``RerunSink``) or Foxglove
    (``foxglove_live.FoxgloveSink``). ``LiveViewer`` calls these from its one thread, in
    arrival order."""

    def config(self, cfg: dict[str, Any]) -> None:
        """The run's config document (``world/config``), possibly more than once."""

    def message(self, key: str, doc: dict[str, Any], image: np.ndarray | None) -> None:
        """One decoded message (``codec.to_doc``) received on ``key``; a run's last is its
        ``end``."""


class LiveViewer:
    """Streams one run to one or more ``LiveSink``s while it runs; a context manager over its
    Zenoh declarations. ``serve()`` logs until the run ends and returns why it stopped."""

    def __init__(self, session: zenoh.Session, run: str, sinks: list[LiveSink],
                 images: bool = False) -> None:
        self.session, self.run, self.sinks, self.images = session, P.check_run(run), sinks, images
        self._q: queue.SimpleQueue[tuple[str, bytes] | None] = queue.SimpleQueue()
        self._stop = threading.Event()
        self.ended = False
        self.steps: list[int] = []
        """Steps seen so far (their state arrived)."""
        self._last = time.monotonic()
        self._decls: list[Any] = []

    def __enter__(self) -> LiveViewer:
        root = f"{P.ROOT}/{self.run}"
        keys = [f"{root}/world/{leaf}" for leaf in ("state", "links", "end", "config")]
        if self.images:  # per agent, or inside the hosts' batches (protocol: host batches)
            keys += [f"{root}/agent/*/obs", P.hosts_wildcard(self.run, "obs")]
        for k in keys:
            self._decls.append(self.session.declare_subscriber(
                k, zenoh.handlers.Callback(self._on_sample, indirect=False)))
        # a world serves its config on request from the moment its token is up: ask then (or
        # now, for one already up), so sinks know the run before its step 0
        self._decls.append(self.session.liveliness().declare_subscriber(
            P.world_key(self.run, "alive"),
            zenoh.handlers.Callback(self._on_world, indirect=False), history=True))
        self._decls.append(self.session.liveliness().declare_token(f"{root}/{VIEWER_LEAF}"))
        return self

    def _on_world(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._q.put((WORLD_UP, b""))  # queried from serve's thread, not a Zenoh callback

    def _query_config(self) -> None:
        try:
            for reply in self.session.get(P.world_key(self.run, "config"), timeout=2.0):
                if reply.ok is not None:
                    self._handle(str(reply.ok.key_expr), reply.ok.payload.to_bytes())
        except zenoh.ZError as e:
            log.debug("config query: %s", e)

    def __exit__(self, *exc: object) -> None:
        undeclare_all(reversed(self._decls))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key, payload = str(sample.key_expr), sample.payload.to_bytes()
        if "/host/" not in key:
            self._q.put((key, payload))
            return
        try:  # a host's obs batch: its agents' obs messages, each on its agent's key
            for item in P.decode_batch(payload)[1]:
                _, _, agent = P.message_head(item)
                self._q.put((P.agent_key(self.run, agent, "obs"), bytes(item)))
        except P.ProtocolError as e:
            log.warning("live view: malformed batch on %s (%s)", key, e)

    def stop(self) -> None:
        """Ask ``serve`` to finish (safe from a signal handler)."""
        self._stop.set()
        self._q.put(None)

    def serve(self, linger: float = 0.5, timeout: float | None = None) -> str:
        """Log until the run's end (+ ``linger`` quiet seconds), ``stop()`` or ``timeout``."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._stop.is_set():
            if deadline is not None and time.monotonic() > deadline:
                return "timeout"
            if self.ended and time.monotonic() - self._last >= linger:
                return "run ended"
            try:
                item = self._q.get(timeout=0.1)
            except queue.Empty:
                continue
            if item is not None:
                self._handle(*item)
        return "stopped"

    def _handle(self, key: str, payload: bytes) -> None:
        self._last = time.monotonic()
        if key == WORLD_UP:
            self._query_config()
            return
        if key.endswith("/world/config"):
            try:
                cfg = json.loads(payload)
            except ValueError:
                return
            for sink in self.sinks:
                sink.config(cfg)
            return
        try:
            env = P.decode(payload)
        except P.ProtocolError as e:
            log.warning("live view: malformed payload on %s (%s)", key, e)
            return
        if env.type == "end" and not (self.steps and self.steps[-1] >= env.t - 1):
            # the world sends its end after the state of its last step: this one is not its
            log.warning("live view: ignoring an end after %d steps (state shown up to %s)",
                        env.t, self.steps[-1] if self.steps else "none")
            return
        doc, image = codec.to_doc(env)
        if env.type == "state":
            self.steps.append(env.t)
        elif env.type == "end":
            self.ended = True
            doc = {**doc, "steps_seen": len(self.steps)}
        for sink in self.sinks:
            sink.message(key, doc, image)


class RerunSink:
    """A ``LiveSink`` that logs the entities of ``viz.RunLogger`` to a Rerun stream
    (``make_stream``): a step's links and camera images wait for its state (positions)."""

    def __init__(self, rec: Any, run: str) -> None:
        self.rec, self.run = rec, run
        self._logger: RunLogger | None = None
        self._pos: dict[int, Any] = {}
        self._links: dict[int, Any] = {}
        self._images: dict[int, dict[int, Any]] = {}

    def config(self, cfg: dict[str, Any]) -> None:
        if self._logger is not None:
            return
        import rerun as rr

        flock = cfg.get("flock", cfg)
        doc = {"run": self.run, "n": flock.get("n"), "steps": flock.get("steps"), "live": True,
               "controller": cfg.get("controller")}
        self.rec.log("summary", rr.TextDocument(json.dumps(doc, indent=1)), static=True)

    def message(self, key: str, doc: dict[str, Any], image: np.ndarray | None) -> None:
        typ, t = doc["type"], doc.get("t", 0)
        if typ == "state":
            pos, vel = codec.array(doc, "positions"), codec.array(doc, "velocities")
            lg = self._ensure_logger(len(pos))
            for i, img in sorted(self._images.pop(t, {}).items()):
                lg.log_image(t, i, img, pos)
            lg.log_state(t, pos, vel, float(codec.array(doc, "cost")[0]))
            self._pos[t] = pos
        elif typ in P.LINK_TYPES:
            self._links[t] = (*codec.link_edges(doc)[1:], codec.link_detail(doc))
        elif typ == "obs" and image is not None:
            self._images.setdefault(t, {})[doc["agent"]] = image
        elif typ == "end" and self._logger is not None:
            names = doc.get("counter_names", [])
            self._logger.log_summary({"run": self.run, "n": self._logger.n,
                                      "steps": doc["steps_seen"], "live": True,
                                      "world counters": dict(zip(
                                          names, doc["counters"], strict=False))})
        for s in [s for s in self._links if s in self._pos]:  # links of t need r(t)
            self._ensure_logger(len(self._pos[s])).log_links(s, self._pos[s],
                                                             *self._links.pop(s))
        for s in [s for s in self._pos if s < t - 1]:
            del self._pos[s]

    def _ensure_logger(self, n: int) -> RunLogger:
        if self._logger is None:
            self._logger = RunLogger(self.rec, n)
        return self._logger


__all__ = ["NO_DISPLAY", "VIEWER_LEAF", "LiveSink", "LiveViewer", "RerunSink", "has_display",
           "make_stream", "rerun_binary"]
