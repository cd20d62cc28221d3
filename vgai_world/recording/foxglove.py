"""Foxglove-native channels derived from a run's messages, so Foxglove's 3-D panel shows the swarm.

Contract (docs/RECORDING.md, "Foxglove channels", has the table): the recorder writes these
channels *beside* the vgai ones (the vgai channels stay the source of truth that replay reads);
all are JSON documents with a JSON Schema (schema encoding ``jsonschema``) named like Foxglove's
own, so Foxglove and Lichtblick decode them natively. Topics start with ``/`` and contain no
``@``; the Zenoh key each channel comes from is in the channel metadata (``source``).

- ``/tf`` (``foxglove.FrameTransforms``, from ``world/state``): ``world`` -> ``agent_<i>`` at
  (x, y, altitude), identity rotation (drones do not rotate); once camera images were seen also
  ``agent_<i>`` -> ``agent_<i>/<camera>``, optical frames (z forward, x right, y down).
- ``/swarm/drones`` (``foxglove.SceneUpdate``, ``world/state``): per agent, entity
  ``agent_<i>``: a sphere, a velocity arrow (the distance covered in ``ARROW_S``), its index.
- ``/swarm/links`` (``foxglove.SceneUpdate``, ``world/links`` + ``world/state``): the radio
  links of step t as line lists, one entity per fate (``LINK_CLASSES``): delivered green,
  dropped (lost or over budget) red, and with the link models in flight (delayed) blue,
  collided orange, radio down grey (counts per step: ``/swarm/metrics`` ``links_<status>``).
- ``/swarm/link_radius`` (``foxglove.SceneUpdate``, ``world/state``; disk model only): a
  translucent disc of the link radius R around each agent.
- ``/agent_<i>/<camera>/calibration`` (``foxglove.CameraCalibration``, ``agent/<i>/obs`` with
  an image): the pinhole of each of the 4 views (90 deg HFOV, f = W/2 px), so the 3-D panel
  draws its frustum in frame ``agent_<i>/<camera>``.
- ``/agent_<i>/<camera>/image`` (``foxglove.RawImage``, the same): that view's W x H part of the
  camera strip, in frame ``agent_<i>/<camera>``, so the 3-D panel shows each image on its own
  frustum (the whole strip stays on ``agent/<i>/obs/image``, which replay reads).
- ``/swarm/metrics`` (``vgai_metrics.Step``, ``world/state``): flat numbers per step for plots:
  t, sim_time, cost, spread, fallback, ``links_<status>``, ``msgs_<type>``.
- ``/run/counters`` (``vgai_metrics.RunCounters``, ``world/end``): the world's runtime counters.

Every document's header timestamp equals the MCAP ``log_time`` of its message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vgai_world.core.constants import ALTITUDE, T_S
from vgai_world.core.cost import velocity_spread
from vgai_world.core.topology import DISK
from vgai_world.recording import codec
from vgai_world.runtime import protocol as P

WORLD_FRAME = "world"
"""The fixed frame: x, y as recorded, z up, metres."""
ARROW_S = 0.25
"""Velocity arrows show the distance covered in this many seconds (as in the Rerun view)."""
DRONE_DIAMETER = 0.33
"""Sphere drawn for a drone: its body and rotor guards span ~0.33 m (docs/RENDERING.md)."""
CAMERAS: tuple[tuple[str, float], ...] = (("front_left", 90.0), ("front", 0.0),
                                          ("front_right", -90.0), ("rear", 180.0))
"""(name, azimuth in degrees counter-clockwise from +x) of each camera, in strip order: the
render contract (``vgai_world.render.scene.CAMERA_ORDER``; a test keeps the two equal)."""

TF_TOPIC = "/tf"
DRONES_TOPIC = "/swarm/drones"
LINKS_TOPIC = "/swarm/links"
RADIUS_TOPIC = "/swarm/link_radius"
METRICS_TOPIC = "/swarm/metrics"
COUNTERS_TOPIC = "/run/counters"
METRICS_SCHEMA_NAME = "vgai_metrics.Step"
COUNTERS_SCHEMA_NAME = "vgai_metrics.RunCounters"
"""Not ``vgai.*``: the reader and replay treat ``vgai.*`` channels as wire messages."""


LINK_CLASSES: dict[str, tuple[tuple[int, ...], tuple[int, int, int], float]] = {
    "delivered": ((P.LinkStatus.DELIVERED,), (40, 190, 60), 0.008),
    "dropped": ((P.LinkStatus.LOST, P.LinkStatus.OVER_BUDGET), (220, 40, 40), 0.012),
    "in_flight": ((P.LinkStatus.IN_FLIGHT,), (60, 120, 230), 0.010),
    "collided": ((P.LinkStatus.COLLIDED,), (245, 150, 20), 0.012),
    "down": ((P.LinkStatus.SENDER_DOWN, P.LinkStatus.RECEIVER_DOWN), (140, 140, 140), 0.006),
}
"""Link entity -> (``LinkStatus`` codes drawn, RGB colour, 2-D line radius in metres), for the
Rerun view (``viz``) and the Foxglove ``/swarm/links`` alike: delivered, dropped (lost on the
channel or over the byte budget), in flight (delayed: the frame arrives later), collided (shared
medium), down (sender's or receiver's radio off by the failure schedule). The first two are
always drawn, the others from the first step that shows one (then every step, so a class that
empties clears its lines)."""
ALWAYS_SHOWN = ("delivered", "dropped")
_RADIUS_COLOR = {"r": 0.3, "g": 0.55, "b": 0.95, "a": 0.12}
_WHITE = {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ZERO = {"x": 0.0, "y": 0.0, "z": 0.0}


# ------------------------------------------------------------------------------------- schemas
def _int(minimum: int | None = None, maximum: int | None = None) -> dict[str, Any]:
    s: dict[str, Any] = {"type": "integer"}
    if minimum is not None:
        s["minimum"] = minimum
    if maximum is not None:
        s["maximum"] = maximum
    return s


_NUM = {"type": "number"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}


def _obj(title: str | None, props: dict[str, Any]) -> dict[str, Any]:
    s: dict[str, Any] = {"type": "object", "properties": props, "required": list(props)}
    if title:
        s["title"] = title
    return s


def _arr(item: dict[str, Any], n: int | None = None) -> dict[str, Any]:
    s: dict[str, Any] = {"type": "array", "items": item}
    if n is not None:
        s["minItems"] = s["maxItems"] = n
    return s


_TIME = _obj("time", {"sec": _int(0), "nsec": _int(0, 999_999_999)})
_DURATION = _obj("duration", {"sec": _int(), "nsec": _int(0, 999_999_999)})
_VEC3 = _obj("foxglove.Vector3", {"x": _NUM, "y": _NUM, "z": _NUM})
_POINT3 = _obj("foxglove.Point3", {"x": _NUM, "y": _NUM, "z": _NUM})
_QUAT = _obj("foxglove.Quaternion", {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM})
_POSE = _obj("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT})
_COLOR = _obj("foxglove.Color", {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM})
_LINE_TYPE = {"title": "foxglove.LineType",
              "oneOf": [{"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1},
                        {"title": "LINE_LIST", "const": 2}]}
_ENTITY = _obj("foxglove.SceneEntity", {
    "timestamp": _TIME, "frame_id": _STR, "id": _STR, "lifetime": _DURATION,
    "frame_locked": _BOOL,
    "metadata": _arr(_obj("foxglove.KeyValuePair", {"key": _STR, "value": _STR})),
    "arrows": _arr(_obj("foxglove.ArrowPrimitive", {
        "pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM, "head_length": _NUM,
        "head_diameter": _NUM, "color": _COLOR})),
    "cubes": _arr(_obj("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR})),
    "spheres": _arr(_obj("foxglove.SpherePrimitive",
                         {"pose": _POSE, "size": _VEC3, "color": _COLOR})),
    "cylinders": _arr(_obj("foxglove.CylinderPrimitive", {
        "pose": _POSE, "size": _VEC3, "bottom_scale": _NUM, "top_scale": _NUM,
        "color": _COLOR})),
    "lines": _arr(_obj("foxglove.LinePrimitive", {
        "type": _LINE_TYPE, "pose": _POSE, "thickness": _NUM, "scale_invariant": _BOOL,
        "points": _arr(_POINT3), "color": _COLOR, "colors": _arr(_COLOR),
        "indices": _arr(_int(0))})),
    "triangles": _arr(_obj("foxglove.TriangleListPrimitive", {
        "pose": _POSE, "points": _arr(_POINT3), "color": _COLOR, "colors": _arr(_COLOR),
        "indices": _arr(_int(0))})),
    "texts": _arr(_obj("foxglove.TextPrimitive", {
        "pose": _POSE, "billboard": _BOOL, "font_size": _NUM, "scale_invariant": _BOOL,
        "color": _COLOR, "text": _STR})),
    "models": _arr(_obj("foxglove.ModelPrimitive", {
        "pose": _POSE, "scale": _VEC3, "color": _COLOR, "override_color": _BOOL, "url": _STR,
        "media_type": _STR, "data": {"type": "string", "contentEncoding": "base64"}})),
})
_DRAFT = "https://json-schema.org/draft/2020-12/schema"
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.SceneUpdate": {"$schema": _DRAFT, **_obj("foxglove.SceneUpdate", {
        "deletions": _arr(_obj("foxglove.SceneEntityDeletion", {
            "timestamp": _TIME,
            "type": {"title": "foxglove.SceneEntityDeletionType",
                     "oneOf": [{"title": "MATCHING_ID", "const": 0},
                               {"title": "ALL", "const": 1}]},
            "id": _STR})),
        "entities": _arr(_ENTITY)})},
    "foxglove.FrameTransforms": {"$schema": _DRAFT, **_obj("foxglove.FrameTransforms", {
        "transforms": _arr(_obj("foxglove.FrameTransform", {
            "timestamp": _TIME, "parent_frame_id": _STR, "child_frame_id": _STR,
            "translation": _VEC3, "rotation": _QUAT}))})},
    "foxglove.CameraCalibration": {"$schema": _DRAFT, **_obj("foxglove.CameraCalibration", {
        "timestamp": _TIME, "frame_id": _STR, "width": _int(0), "height": _int(0),
        "distortion_model": _STR, "D": _arr(_NUM), "K": _arr(_NUM, 9), "R": _arr(_NUM, 9),
        "P": _arr(_NUM, 12)})},
    METRICS_SCHEMA_NAME: {
        "$schema": _DRAFT, "title": METRICS_SCHEMA_NAME, "type": "object",
        "description": "one step's numbers, flat for plots: cost = eq. (2) so far after u(t); "
                       "spread = velocity spread at t; links_<status> = links of t per outcome; "
                       "msgs_<type> = messages of step t recorded before its state; with the "
                       "ns-3 link backend radio_rx_dbm, radio_snr_db (means over delivered "
                       "links) and radio_drop_<reason> (links dropped per ns-3 reason)",
        "required": ["t", "sim_time", "spread", "fallback"],
        "additionalProperties": {"type": "number"},
        "properties": {"t": _int(0), "sim_time": _NUM, "cost": _NUM, "spread": _NUM,
                       "fallback": _int(0)}},
    codec.RAW_IMAGE: codec.RAW_IMAGE_SCHEMA,
    COUNTERS_SCHEMA_NAME: {
        "$schema": _DRAFT, "title": COUNTERS_SCHEMA_NAME, "type": "object",
        "description": "the world's runtime counters at the end of the run (protocol.COUNTERS)",
        "required": ["steps"], "additionalProperties": {"type": "integer"},
        "properties": {"steps": _int(0)}},
}
"""JSON Schemas embedded in the recording: Foxglove's message definitions (their field names,
types and required lists, written out here; tests/recording/test_foxglove.py checks them
against Foxglove's official definitions, the foxglove-schemas-protobuf package)."""


# ----------------------------------------------------------------------------------- documents
def stamp(ns: int) -> dict[str, int]:
    """A Foxglove ``time`` of UNIX (or simulation) nanoseconds."""
    ns = max(0, int(ns))
    return {"sec": ns // 10**9, "nsec": ns % 10**9}


def agent_frame(i: int) -> str:
    return f"agent_{i}"


def camera_frame(i: int, camera: str) -> str:
    return f"agent_{i}/{camera}"


def calibration_topic(i: int, camera: str) -> str:
    return f"/agent_{i}/{camera}/calibration"


def image_topic(i: int, camera: str) -> str:
    """A view's image beside its calibration (Foxglove pairs the two by the common prefix)."""
    return f"/agent_{i}/{camera}/image"


def _vec(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def _yaw_quat(yaw: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def quat_from_matrix(m: np.ndarray) -> dict[str, float]:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix."""
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return {"x": x, "y": y, "z": z, "w": w}


def optical_rotation(azimuth_deg: float) -> np.ndarray:
    """Rotation from a camera's optical frame (x right, y down, z forward) to the drone's frame
    (world-aligned: drones do not rotate) for a level camera looking at ``azimuth_deg``."""
    a = math.radians(azimuth_deg)
    fwd = np.array([math.cos(a), math.sin(a), 0.0])
    right = np.array([math.sin(a), -math.cos(a), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    return np.stack([right, down, fwd], axis=1)


def entity(ts: dict[str, int], eid: str, **prims: list[dict[str, Any]]) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` in the world frame with the given primitive lists."""
    e: dict[str, Any] = {"timestamp": ts, "frame_id": WORLD_FRAME, "id": eid,
                         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
                         "metadata": prims.pop("metadata", [])}
    for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[k] = prims.pop(k, [])
    if prims:
        raise ValueError(f"unknown primitive lists {sorted(prims)}")
    return e


def drones_update(ts: dict[str, int], pos: np.ndarray, vel: np.ndarray,
                  colors: np.ndarray, z: float = ALTITUDE) -> dict[str, Any]:
    """SceneUpdate: one entity per agent (sphere, velocity arrow, label)."""
    ents = []
    for i, (p, v) in enumerate(zip(pos, vel, strict=True)):
        c = {"r": float(colors[i][0]) / 255, "g": float(colors[i][1]) / 255,
             "b": float(colors[i][2]) / 255, "a": 1.0}
        at = _vec(p[0], p[1], z)
        speed = float(np.hypot(*v))
        length = speed * ARROW_S
        ents.append(entity(
            ts, agent_frame(i),
            metadata=[{"key": "agent", "value": str(i)},
                      {"key": "velocity", "value": f"{v[0]:.3f}, {v[1]:.3f}"}],
            spheres=[{"pose": {"position": at, "orientation": _IDENTITY},
                      "size": _vec(DRONE_DIAMETER, DRONE_DIAMETER, DRONE_DIAMETER / 3),
                      "color": c}],
            arrows=[{"pose": {"position": at, "orientation": _yaw_quat(math.atan2(v[1], v[0]))},
                     "shaft_length": length * 0.8, "shaft_diameter": 0.03,
                     "head_length": length * 0.2, "head_diameter": 0.08, "color": c}],
            texts=[{"pose": {"position": _vec(p[0], p[1], z + 0.3), "orientation": _IDENTITY},
                    "billboard": True, "font_size": 14.0, "scale_invariant": True,
                    "color": _WHITE, "text": str(i)}]))
    return {"deletions": [], "entities": ents}


def _line_list(points: list[dict[str, float]], color: dict[str, float],
               thickness: float) -> dict[str, Any]:
    return {"type": 2, "pose": {"position": _ZERO, "orientation": _IDENTITY},
            "thickness": thickness, "scale_invariant": False, "points": points, "color": color,
            "colors": [], "indices": []}


def links_update(ts: dict[str, int], pos: np.ndarray, recv: np.ndarray, send: np.ndarray,
                 status: np.ndarray, z: float = ALTITUDE,
                 shown: set[str] | None = None) -> dict[str, Any]:
    """SceneUpdate: the links of one step as one line list per fate (``LINK_CLASSES``, entity
    ``links/<class>``): delivered and dropped always, the link models' classes once ``shown``
    (updated in place) holds them or this step has one; link e is ``send[e] -> recv[e]`` with
    code ``status[e]`` (``codec.link_edges``)."""
    def seg(mask: np.ndarray) -> list[dict[str, float]]:
        pts: list[dict[str, float]] = []
        for i, j in zip(recv[mask].tolist(), send[mask].tolist(), strict=True):
            pts += [_vec(pos[j][0], pos[j][1], z), _vec(pos[i][0], pos[i][1], z)]
        return pts

    shown = set(ALWAYS_SHOWN) if shown is None else shown
    shown.update(ALWAYS_SHOWN)
    ents = []
    for name, (codes, rgb, radius) in LINK_CLASSES.items():
        sel = np.isin(status, codes)
        if name not in shown and not sel.any():
            continue
        shown.add(name)
        # two decimals: the documents stay as short as they were before the link models
        color = {"r": round(rgb[0] / 255, 2), "g": round(rgb[1] / 255, 2),
                 "b": round(rgb[2] / 255, 2), "a": 1.0}
        ents.append(entity(ts, f"links/{name}", lines=[_line_list(seg(sel), color,
                                                                  round(2.5 * radius, 4))]))
    return {"deletions": [], "entities": ents}


def radius_update(ts: dict[str, int], pos: np.ndarray, radius: float,
                  z: float = ALTITUDE) -> dict[str, Any]:
    """SceneUpdate: a flat translucent cylinder of diameter 2R around each agent."""
    return {"deletions": [], "entities": [entity(ts, "link_radius", cylinders=[
        {"pose": {"position": _vec(p[0], p[1], z), "orientation": _IDENTITY},
         "size": _vec(2 * radius, 2 * radius, 0.01), "bottom_scale": 1.0, "top_scale": 1.0,
         "color": _RADIUS_COLOR} for p in pos])]}


def frame_transforms(ts: dict[str, int], pos: np.ndarray, cameras: bool,
                     z: float = ALTITUDE) -> dict[str, Any]:
    """FrameTransforms: world -> agent_i, and (``cameras``) agent_i -> its 4 optical frames."""
    tfs = [{"timestamp": ts, "parent_frame_id": WORLD_FRAME, "child_frame_id": agent_frame(i),
            "translation": _vec(p[0], p[1], z), "rotation": _IDENTITY}
           for i, p in enumerate(pos)]
    if cameras:
        rots = [(name, quat_from_matrix(optical_rotation(az))) for name, az in CAMERAS]
        tfs += [{"timestamp": ts, "parent_frame_id": agent_frame(i),
                 "child_frame_id": camera_frame(i, name), "translation": _ZERO, "rotation": q}
                for i in range(len(pos)) for name, q in rots]
    return {"transforms": tfs}


def calibration(ts: dict[str, int], i: int, camera: str, width: int,
                height: int) -> dict[str, Any]:
    """CameraCalibration of one view: 90 deg horizontal FOV, f = W/2 px, no distortion."""
    f, cx, cy = width / 2, width / 2, height / 2
    return {"timestamp": ts, "frame_id": camera_frame(i, camera), "width": width,
            "height": height, "distortion_model": "plumb_bob", "D": [0.0] * 5,
            "K": [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
            "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "P": [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]}


def palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours (HSV wheel), the same as the Rerun view's."""
    import colorsys

    return np.array([[int(255 * c) for c in colorsys.hsv_to_rgb(i / max(n, 1), 0.75, 0.95)]
                     for i in range(n)], np.uint8)


# ------------------------------------------------------------------------------------- deriver
@dataclass(frozen=True)
class Derived:
    """One Foxglove document to record: topic, schema name, document, channel metadata."""

    topic: str
    schema: str
    doc: dict[str, Any]
    metadata: dict[str, str]


class FoxgloveChannels:
    """Turns recorded vgai documents into Foxglove documents (see the module docstring).

    Feed it every document in arrival order with ``derive(key, doc, log_time_ns)``; it keeps
    only what the next step needs (the links and message counts of the current steps).
    ``configure(flock)`` gives it the link radius (disk model) once the run config is known.
    """

    def __init__(self, ts: float = T_S, camera_views: bool = True) -> None:
        self.ts = ts
        self.camera_views = camera_views
        """Also write each camera view as its own RawImage (``image_topic``): what the 3-D
        panel needs to show images on their frusta, at the cost of the strip's bytes again."""
        self.radius: float | None = None
        self._links: dict[int, tuple[str, np.ndarray]] = {}
        self._msgs: dict[int, dict[str, int]] = {}
        self._cameras = False
        self._colors = np.zeros((0, 3), np.uint8)
        self._shown: set[str] = set(ALWAYS_SHOWN)

    def configure(self, flock: dict[str, Any]) -> None:
        """Use the run's FlockConfig (a dict): T_s, and the link radius if ``comm`` is disk."""
        self.ts = float(flock.get("ts", self.ts))
        comm = flock.get("comm", DISK)
        self.radius = float(flock["radius"]) if comm == DISK and "radius" in flock else None

    def channels(self, run: str, n: int, images: bool) -> list[tuple[str, str, dict[str, str]]]:
        """(topic, schema name, metadata) of every channel ``derive`` will give a run of ``n``
        agents (with camera images: ``images``), for a live server to advertise them before
        step 0; ``configure`` first, for the link radius."""
        state, links = P.world_key(run, "state"), P.world_key(run, "links")
        out = [(TF_TOPIC, "foxglove.FrameTransforms", {"source": state}),
               (DRONES_TOPIC, "foxglove.SceneUpdate", {"source": state}),
               (LINKS_TOPIC, "foxglove.SceneUpdate", {"source": links}),
               (METRICS_TOPIC, METRICS_SCHEMA_NAME, {"source": state}),
               (COUNTERS_TOPIC, COUNTERS_SCHEMA_NAME, {"source": P.world_key(run, "end")})]
        if self.radius is not None:
            out.append((RADIUS_TOPIC, "foxglove.SceneUpdate", {"source": state}))
        for i in range(n if images else 0):
            for name, _ in CAMERAS:
                meta = {"source": f"{P.agent_key(run, i, 'obs')}/image", "camera": name}
                out.append((calibration_topic(i, name), "foxglove.CameraCalibration", meta))
                if self.camera_views:
                    out.append((image_topic(i, name), codec.RAW_IMAGE, meta))
        return out

    def derive(self, key: str, doc: dict[str, Any], log_time: int,
               image: np.ndarray | None = None) -> list[Derived]:
        """The Foxglove documents a vgai document gives rise to (often none); ``image`` is an
        ``obs`` document's camera strip (``codec.to_doc``'s second value)."""
        typ, t = doc.get("type"), doc.get("t", 0)
        ts = stamp(log_time)
        if typ in ("obs", "inbox", "action", "outbox"):
            c = self._msgs.setdefault(t, {})
            c[typ] = c.get(typ, 0) + 1
            if typ == "obs" and "image_shape" in doc:
                self._cameras = True
                h, w4 = doc["image_shape"][:2]
                i, w = doc["agent"], w4 // len(CAMERAS)
                out = []
                for k, (name, _) in enumerate(CAMERAS):
                    meta = {"source": f"{key}/image", "camera": name}
                    out.append(Derived(calibration_topic(i, name), "foxglove.CameraCalibration",
                                       calibration(ts, i, name, w, h), meta))
                    if image is not None and self.camera_views:
                        view = image[:, k * w:(k + 1) * w]
                        out.append(Derived(image_topic(i, name), codec.RAW_IMAGE,
                                           codec.image_doc(view, log_time, camera_frame(i, name)),
                                           meta))
                return out
            return []
        if typ in P.LINK_TYPES:
            self._links[t] = (key, codec.link_edges(doc)[1:], codec.link_detail(doc))
            return []
        if typ == "state":
            return self._state(key, doc, t, ts)
        if typ == "end":
            names = doc.get("counter_names", [])
            flat = {str(k): int(v) for k, v in zip(names, doc.get("counters", []), strict=False)}
            flat.setdefault("steps", int(t))
            return [Derived(COUNTERS_TOPIC, COUNTERS_SCHEMA_NAME, flat, {"source": key})]
        return []

    def _state(self, key: str, doc: dict[str, Any], t: int, ts: dict[str, int]
               ) -> list[Derived]:
        pos, vel = codec.array(doc, "positions"), codec.array(doc, "velocities")
        if len(self._colors) != len(pos):
            self._colors = palette(len(pos))
        src = {"source": key}
        out = [Derived(TF_TOPIC, "foxglove.FrameTransforms",
                       frame_transforms(ts, pos, self._cameras), src),
               Derived(DRONES_TOPIC, "foxglove.SceneUpdate",
                       drones_update(ts, pos, vel, self._colors), src)]
        if self.radius is not None:
            out.append(Derived(RADIUS_TOPIC, "foxglove.SceneUpdate",
                               radius_update(ts, pos, self.radius), src))
        metrics: dict[str, Any] = {
            "t": int(t), "sim_time": round(t * self.ts, 9),
            "spread": float(velocity_spread(vel)),
            "fallback": int(np.count_nonzero(codec.array(doc, "fallback")))}
        if "cost" in doc:
            metrics["cost"] = float(codec.array(doc, "cost")[0])
        lk = self._links.pop(t, None)
        for old in [s for s in self._links if s < t]:  # links of a step whose state never came
            del self._links[old]
        if lk is not None:
            lkey, (recv, send, status), detail = lk
            if detail is not None:  # the ns-3 backend's rx power, SNR and drop reasons
                metrics.update(codec.link_detail_metrics(status, detail))
            out.append(Derived(LINKS_TOPIC, "foxglove.SceneUpdate",
                               links_update(ts, pos, recv, send, status, shown=self._shown),
                               {"source": lkey}))
            for code in P.LinkStatus:
                if code != P.LinkStatus.NO_LINK:
                    metrics[f"links_{code.name.lower()}"] = int(np.count_nonzero(status == code))
        for typ, c in sorted(self._msgs.pop(t, {}).items()):
            metrics[f"msgs_{typ}"] = c
        for old in [s for s in self._msgs if s < t]:
            del self._msgs[old]
        out.append(Derived(METRICS_TOPIC, METRICS_SCHEMA_NAME, metrics, src))
        return out


__all__ = ["CAMERAS", "LINK_CLASSES", "SCHEMAS", "WORLD_FRAME", "Derived", "FoxgloveChannels",
           "calibration", "calibration_topic", "frame_transforms", "image_topic",
           "optical_rotation", "quat_from_matrix", "stamp"]
