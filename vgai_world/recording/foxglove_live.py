"""A run streamed live to Foxglove: the MCAP's channels, served by the official foxglove-sdk
WebSocket server (protocol ``foxglove.websocket.v1``, default port 8765).

``FoxgloveSink`` is a ``live.LiveSink``: ``vgai viz --live --foxglove [PORT]`` (and
``vgai swarm --foxglove``) feeds it every message the live subscriber receives. It advertises
the same channels, schemas and documents as a recording of the run (``writer.RunWriter``):

- the vgai channels, topic = the Zenoh key (``vgai/@v1/<run>/world/state``, ...), schema
  ``vgai.<type>`` (``codec.json_schema``), and each observation's camera strip as a
  ``foxglove.RawImage`` on ``<key>/image``;
- the Foxglove-native channels of ``recording.foxglove`` (``/tf``, ``/swarm/drones``,
  ``/swarm/links``, ``/swarm/link_radius``, the per-camera images and calibrations,
  ``/swarm/metrics``, ``/run/counters``).

All are JSON documents with a JSON Schema, so Foxglove decodes them natively. A message's
``log_time`` is the recorder's ``wall`` clock: the run's start on this process's clock (fixed by
the first message) + t x T_s, so a step keeps one timestamp across channels. A channel with no
subscriber costs no JSON encoding (the server sends only what clients subscribed to). The server
does not buffer: a client sees the run from the moment it connects (record it for the past).

``layout_path()`` is a Foxglove layout (3-D swarm, four cameras of agent 0, cost and spread
plot, link counts) to import once in Foxglove (Layouts > Import from file).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from vgai_world.core.constants import T_S
from vgai_world.recording import codec
from vgai_world.recording.foxglove import SCHEMAS, FoxgloveChannels
from vgai_world.recording.writer import sim_time_ns
from vgai_world.runtime import protocol as P

log = logging.getLogger(__name__)

DEFAULT_PORT = 8765
"""Foxglove's own default WebSocket port (what its "Open connection" dialog proposes)."""
INSTALL = ("the Foxglove live view needs the foxglove-sdk package, which is not installed: "
           "pip install 'vgai[foxglove]' (the dev install has it)")


def layout_path() -> Path:
    """The Foxglove layout file that ships with vgai (``foxglove_layout.json``)."""
    return Path(__file__).with_name("foxglove_layout.json")


def start_server(run: str, port: int = DEFAULT_PORT, bind: str = "127.0.0.1") -> Any:
    """A foxglove-sdk WebSocket server on ``bind:port`` (0: a free port; ``.port`` says which)
    with a logging context of its own; RuntimeError with the fix if the SDK is missing or the
    port is taken."""
    try:
        import foxglove
    except ImportError:
        raise RuntimeError(INSTALL) from None
    ctx = foxglove.Context()
    try:
        server = foxglove.start_server(name=f"vgai run {run}", host=bind, port=port,
                                       context=ctx, session_id=f"{run}-{time.time_ns()}")
    except Exception as e:  # the SDK raises its own error type for a taken port
        raise RuntimeError(f"could not start the Foxglove server on {bind}:{port} ({e}); "
                           f"choose another port with --foxglove PORT") from None
    return ctx, server


def make_layout() -> Any:
    """The shipped layout (``foxglove.layouts.Layout``, the SDK's own layout model): a 3-D
    panel of the swarm in the ``world`` frame (drones, links, link radius, transforms) beside
    agent 0's four cameras, above plots of the cost and velocity spread and of the link fates
    per step. ``layout_path()`` holds its JSON (a test keeps the two equal)."""
    import foxglove.layouts as fl

    from vgai_world.recording import foxglove as fx

    scene = {t: fl.BaseRendererSceneUpdateTopicSettings(visible=True)
             for t in (fx.DRONES_TOPIC, fx.LINKS_TOPIC, fx.RADIUS_TOPIC)}
    three_d = fl.ThreeDeePanel(title="swarm", config=fl.ThreeDeeConfig(
        fixed_frame=fx.WORLD_FRAME, follow_tf=fx.WORLD_FRAME, topics=scene))
    cams = [fl.SplitItem(content=fl.ImagePanel(
        title=f"agent 0: {name}", config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
            image_topic=fx.image_topic(0, name), image_schema_name=codec.RAW_IMAGE,
            calibration_topic=fx.calibration_topic(0, name)))))
            for name, _ in fx.CAMERAS]

    def plot(title: str, fields: list[str]) -> Any:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            show_legend=True, paths=[fl.PlotSeries(value=f"{fx.METRICS_TOPIC}.{f}", label=f)
                                     for f in fields]))

    links = [f"links_{c.name.lower()}" for c in P.LinkStatus if c != P.LinkStatus.NO_LINK]
    top = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=fl.SplitContainer(direction="row", items=cams[:2])),
            fl.SplitItem(content=fl.SplitContainer(direction="row", items=cams[2:]))]))])
    bottom = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(content=plot("cost", ["cost", "spread"])),
        fl.SplitItem(content=plot("radio links per step", links))])
    return fl.Layout(content=fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=3, content=top), fl.SplitItem(proportion=1, content=bottom)]))


class FoxgloveSink:
    """Logs a run's messages to the channels of a foxglove-sdk context (see the module
    docstring); ``context`` is the one ``start_server`` returned."""

    def __init__(self, context: Any, run: str, ts: float = T_S, camera_views: bool = True
                 ) -> None:
        self.context, self.run = context, run
        self.ts = ts
        self.derive = FoxgloveChannels(ts, camera_views)
        self._channels: dict[str, Any] = {}
        self._schemas: dict[str, Any] = {}
        self._start_ns: int | None = None
        self.logged: dict[str, int] = {}
        """Messages handed to the server per topic (whether or not a client subscribed)."""

    def config(self, cfg: dict[str, Any]) -> None:
        """Configure, and advertise every channel of the run at once: a client that connects
        before step 0 can subscribe to all of them and miss nothing."""
        flock = cfg.get("flock", cfg)
        if "ts" in flock:
            self.ts = float(flock["ts"])
        self.derive.configure(flock)
        n, images = int(flock.get("n", 0)), bool(cfg.get("runtime", {}).get("images"))
        vgai = [(P.world_key(self.run, leaf), typ) for leaf, typ in
                (("state", "state"), ("links", "link_edges"), ("end", "end"))]
        vgai += [(P.agent_key(self.run, i, "obs"), "obs") for i in range(n if images else 0)]
        for key, typ in vgai:
            self._ensure(key, f"vgai.{typ}", codec.json_schema(typ), {"type": typ})
            if typ == "obs":
                self._ensure(f"{key}/image", codec.RAW_IMAGE, codec.RAW_IMAGE_SCHEMA,
                             {"source": key})
        for topic, schema, meta in self.derive.channels(self.run, n, images):
            self._ensure(topic, schema, SCHEMAS[schema], meta)

    def message(self, key: str, doc: dict[str, Any], image: np.ndarray | None) -> None:
        t = int(doc.get("t", 0))
        sim = sim_time_ns(t, self.ts)
        if self._start_ns is None:
            self._start_ns = max(0, time.time_ns() - sim)
        log_time = self._start_ns + sim
        if image is not None:
            self._log(f"{key}/image", codec.RAW_IMAGE, codec.RAW_IMAGE_SCHEMA, {"source": key},
                      lambda: codec.image_doc(image, log_time, f"agent_{doc['agent']}"),
                      log_time)
        self._log(key, f"vgai.{doc['type']}", codec.json_schema(doc["type"]),
                  {"type": doc["type"]}, lambda: doc, log_time)
        for d in self.derive.derive(key, doc, log_time, image):
            self._log(d.topic, d.schema, SCHEMAS[d.schema], d.metadata, lambda d=d: d.doc,
                      log_time)

    def _log(self, topic: str, schema_name: str, schema: dict[str, Any],
             metadata: dict[str, str], make: Any, log_time: int) -> None:
        ch = self._ensure(topic, schema_name, schema, metadata)
        self.logged[topic] = self.logged.get(topic, 0) + 1
        if ch.has_sinks():  # only what a client subscribed to is encoded
            ch.log(json.dumps(make(), separators=(",", ":")).encode(), log_time=log_time)

    def _ensure(self, topic: str, schema_name: str, schema: dict[str, Any],
                metadata: dict[str, str]) -> Any:
        """The channel of ``topic``, created (and so advertised) on first use."""
        if topic in self._channels:
            return self._channels[topic]
        import foxglove

        if schema_name not in self._schemas:
            self._schemas[schema_name] = foxglove.Schema(
                name=schema_name, encoding="jsonschema", data=codec.schema_bytes(schema))
        ch = self._channels[topic] = foxglove.Channel(
            topic, schema=self._schemas[schema_name], message_encoding="json",
            context=self.context, metadata=metadata)
        return ch


__all__ = ["DEFAULT_PORT", "INSTALL", "FoxgloveSink", "layout_path", "make_layout",
           "start_server"]
