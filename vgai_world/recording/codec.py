"""Wire message <-> MCAP JSON document, and the JSON Schema of every recorded message type.

Each runtime payload (``vgai_world.runtime.protocol``: a typed envelope of named arrays) is
recorded as one JSON document whose fields are the message's arrays under their names, plus
``_arrays``, the exact dtype and shape of each array in wire order, so ``to_wire(to_doc(p)) ==
p`` byte for byte (float64 goes through JSON's shortest round-trip repr; float32 values are
exact in float64). Camera strips (uint8 arrays of an ``obs``) are split off into a
``foxglove.RawImage`` document on a sibling channel (``<key>/image``) so Foxglove/Lichtblick
show them; the ``obs`` document keeps ``image_shape`` and replay joins the two again
(``to_wire(doc, image=...)``).
"""

from __future__ import annotations

import base64
import json
from typing import Any

import numpy as np

from vgai_world.runtime import protocol

RAW_IMAGE = "foxglove.RawImage"
"""Schema name Foxglove/Lichtblick recognise for uncompressed images."""

_DT = {"u1": np.dtype("<u1"), "f4": np.dtype("<f4"), "f8": np.dtype("<f8"),
       "u4": np.dtype("<u4"), "i4": np.dtype("<i4"), "u8": np.dtype("<u8")}
_DT_NAME = {v: k for k, v in _DT.items()}

FIELDS: dict[str, tuple[tuple[str, ...], str | None]] = {
    "obs": (tuple(f.name for f in protocol.OBS_FIELDS if not f.optional), "image"),
    "inbox": (("senders", "sent_t"), "payloads"),
    "action": (("action",), None),
    "outbox": (("payload",), None),
    "state": (("positions", "velocities", "applied", "fallback", "cost", "lateness"), None),
    "links": (("status",), None),
    "end": (("positions", "velocities", "counters"), None),
    "link_edges": (("receivers", "senders", "codes", "n", "rx_dbm", "snr_db", "reason"), None),
}
"""type -> (names of the leading arrays, name of the list collecting any further arrays)."""
OPTIONAL = {"state": ("lateness",), "link_edges": ("rx_dbm", "snr_db", "reason")}
"""Leading arrays a message may leave off its end (not required in the schema)."""
GENERIC = ((), "arrays")
"""Layout of a message type this build does not know (recorded as-is, still decodable)."""

_NUM = {"type": "number"}
_INT = {"type": "integer"}


def _nested(depth: int, item: dict[str, Any]) -> dict[str, Any]:
    s = item
    for _ in range(depth):
        s = {"type": "array", "items": s}
    return s


_ARRAY_ANY = {"description": "nested lists of numbers (ndim levels), or for large uint8 arrays "
                             "{\"base64\": ...}",
              "anyOf": [{"type": "array"}, {"type": "number"},
                        {"type": "object", "required": ["base64"],
                         "properties": {"base64": {"type": "string",
                                                   "contentEncoding": "base64"}}}]}


def _ints(depth: int) -> dict[str, Any]:
    """Nested lists of integers, or for more than 4096 of them ``{"base64": ...}`` of their
    little-endian bytes (dtype and shape in ``_arrays``): see ``_arr_to_json``."""
    return {"description": "nested lists of integers, or {\"base64\": ...} for > 4096 of them",
            "anyOf": [_nested(depth, _INT),
                      {"type": "object", "required": ["base64"],
                       "properties": {"base64": {"type": "string",
                                                 "contentEncoding": "base64"}}}]}


_INTS = _ints(1)

_PACKED = {"type": "object", "required": ["base64"],
           "properties": {"base64": {"type": "string", "contentEncoding": "base64"}}}
PACKED_PAYLOAD = 8
"""A message payload (an outbox's ``payload``, each of an inbox's ``payloads``) of more values
than this is ``{"base64": ...}`` of its little-endian bytes: the GNN registers a learned
controller sends (64 float32 at N = 50: ~2,000 inbox values an agent a step) made JSON
floats 2 MB a step and ~35 ms of the recorder's time (BENCHMARKS.md, "Recording"), exact
either way. Older recordings hold lists; readers take both."""


def _payload(depth: int) -> dict[str, Any]:
    return {"description": f"numbers, or {{\"base64\": ...}} for > {PACKED_PAYLOAD} of them",
            "anyOf": [_nested(depth, _NUM), _PACKED]}

_FIELD_SCHEMAS: dict[str, dict[str, Any]] = {
    "position": _nested(1, _NUM), "velocity": _nested(1, _NUM),
    "senders": _INTS, "sent_t": _nested(1, _INT),
    "payloads": {"type": "array", "items": _payload(1)}, "action": _nested(1, _NUM),
    "payload": _payload(1),
    "positions": _nested(2, _NUM), "velocities": _nested(2, _NUM), "applied": _nested(2, _NUM),
    "fallback": _INTS, "lateness": _INTS, "status": _ints(2),
    "counters": _nested(1, _INT),
    "receivers": _INTS, "codes": _INTS, "n": _nested(1, _INT),
    "rx_dbm": {**_nested(1, _NUM), "description": "received power (dBm) per link, -999: none"},
    "snr_db": {**_nested(1, _NUM), "description": "SNR or SINR (dB) per link, -999: none"},
    "reason": {**_INTS, "description": "ns-3's drop reason per link (protocol.ns3_reason)"},
    "arrays": {"type": "array", "items": _ARRAY_ANY},
    "image_shape": _nested(1, _INT),
}


def json_schema(type_: str) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of the recorded document of message type ``type_``."""
    names, rest = FIELDS.get(type_, GENERIC)
    props: dict[str, Any] = {
        "type": {"const": type_} if type_ in FIELDS else {"type": "string"},
        "version": _INT, "t": _INT,
        "agent": {**_INT, "description": "agent index; -1 for world-wide messages"},
        "_arrays": {"type": "array", "description": "wire layout: name, dtype, shape per array",
                    "items": {"type": "object", "required": ["name", "dtype", "shape"],
                              "properties": {"name": {"type": "string"},
                                             "dtype": {"enum": sorted(_DT)},
                                             "shape": _nested(1, _INT)}}},
    }
    fields = list(names) + ([rest] if rest else [])
    for f in fields:
        props[f] = _FIELD_SCHEMAS.get(f, _ARRAY_ANY)
    if type_ == "obs":
        props["image_shape"] = _FIELD_SCHEMAS["image_shape"]
    if type_ == "end":
        props["counter_names"] = {"type": "array", "items": {"type": "string"}}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": f"vgai.{type_}", "type": "object",
            "required": ["type", "version", "t", "agent", "_arrays",
                         *(k for k in names if k not in OPTIONAL.get(type_, ()))],
            "properties": props}


RAW_IMAGE_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": RAW_IMAGE, "description": "A raw image (Foxglove schema, JSON encoding)",
    "type": "object",
    "required": ["timestamp", "frame_id", "width", "height", "encoding", "step", "data"],
    "properties": {
        "timestamp": {"type": "object", "required": ["sec", "nsec"],
                      "properties": {"sec": _INT, "nsec": _INT}},
        "frame_id": {"type": "string"}, "width": _INT, "height": _INT,
        "encoding": {"type": "string"}, "step": _INT,
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}


def schema_bytes(schema: dict[str, Any]) -> bytes:
    return json.dumps(schema, sort_keys=True).encode()


def _arr_to_json(a: np.ndarray, payload: bool = False) -> Any:
    """Nested lists, or {"base64": little-endian bytes} for an integer array of more than 4096
    elements (camera strips, dense link matrices, large link lists) and a message ``payload``
    of more than ``PACKED_PAYLOAD``: compact and exact."""
    if (a.dtype.kind in "ui" and a.size > 4096) or (payload and a.size > PACKED_PAYLOAD):
        return {"base64": base64.b64encode(np.ascontiguousarray(a).tobytes()).decode()}
    return a.tolist()


def _arr_from_json(v: Any, dtype: str, shape: list[int]) -> np.ndarray:
    dt = _DT[dtype]
    if isinstance(v, dict):
        a = np.frombuffer(base64.b64decode(v["base64"]), dtype=dt)
    else:
        a = np.asarray(v, dtype=np.float64 if dt.kind == "f" else np.int64).astype(dt)
    return a.reshape(shape)


def to_doc(env: protocol.Envelope) -> tuple[dict[str, Any], np.ndarray | None]:
    """(JSON document, camera image or None) of a decoded envelope."""
    names, rest = FIELDS.get(env.type, GENERIC)
    doc: dict[str, Any] = {"type": env.type, "version": protocol.VERSION, "t": env.t,
                           "agent": -1 if env.agent == protocol.WORLD else env.agent}
    layout, extra, image = [], [], None
    for k, a in enumerate(env.arrays):
        name = names[k] if k < len(names) else rest
        layout.append({"name": name, "dtype": _DT_NAME[a.dtype], "shape": list(a.shape)})
        if k < len(names):
            doc[name] = _arr_to_json(a, payload=name == "payload")
        elif env.type == "obs":
            image = a
            doc["image_shape"] = list(a.shape)
        else:
            extra.append(_arr_to_json(a, payload=env.type == "inbox"))
    if rest and env.type != "obs":
        doc[rest] = extra
    if env.type == "end":
        doc["counter_names"] = list(protocol.COUNTERS)
    doc["_arrays"] = layout
    return doc, image


def to_wire(doc: dict[str, Any], image: np.ndarray | None = None) -> bytes:
    """The exact wire payload a document was recorded from (``image`` for an obs with one)."""
    names, rest = FIELDS.get(doc["type"], GENERIC)
    arrays, k_rest = [], 0
    for k, spec in enumerate(doc["_arrays"]):
        if k < len(names):
            arrays.append(_arr_from_json(doc[spec["name"]], spec["dtype"], spec["shape"]))
        elif doc["type"] == "obs":
            if image is None:
                raise ValueError(f"obs t={doc['t']} agent={doc['agent']}: its image is missing")
            arrays.append(np.asarray(image, np.uint8).reshape(spec["shape"]))
        else:
            arrays.append(_arr_from_json(doc[rest][k_rest], spec["dtype"], spec["shape"]))
            k_rest += 1
    agent = protocol.WORLD if doc["agent"] == -1 else doc["agent"]
    return protocol.encode(doc["type"], doc["t"], agent, arrays)


def image_doc(img: np.ndarray, stamp_ns: int, frame_id: str) -> dict[str, Any]:
    """A foxglove.RawImage document (mono8 or rgb8) of a uint8 camera strip."""
    img = np.ascontiguousarray(img, np.uint8)
    h, w = img.shape[:2]
    c = 1 if img.ndim == 2 else img.shape[2]
    enc = {1: "mono8", 3: "rgb8", 4: "rgba8"}.get(c, "mono8")
    return {"timestamp": {"sec": stamp_ns // 10**9, "nsec": stamp_ns % 10**9},
            "frame_id": frame_id, "width": w, "height": h, "encoding": enc, "step": w * c,
            "data": base64.b64encode(img.tobytes()).decode()}


def image_from_doc(doc: dict[str, Any]) -> np.ndarray:
    """The uint8 (H, W) or (H, W, C) array of a foxglove.RawImage document."""
    c = {"mono8": 1, "rgb8": 3, "bgr8": 3, "rgba8": 4}.get(doc["encoding"], 1)
    a = np.frombuffer(base64.b64decode(doc["data"]), np.uint8)
    shape = (doc["height"], doc["width"]) if c == 1 else (doc["height"], doc["width"], c)
    return a.reshape(shape)


def link_edges(doc: dict[str, Any]) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """(n, receivers, senders, codes) of a world/links document of either type: ``link_edges``
    (what worlds publish) or the older dense ``links`` (its non-NO_LINK entries, row-major).
    Links are sorted by (receiver, sender); ids int64, codes uint8 ``LinkStatus``."""
    if doc["type"] == "links":
        status = array(doc, "status")
        recv, send = np.nonzero(status)
        return len(status), recv, send, status[recv, send]
    if doc["type"] != "link_edges":
        raise ValueError(f"a {doc['type']!r} document is not a world/links message")
    return (int(array(doc, "n")[0]), array(doc, "receivers").astype(np.int64),
            array(doc, "senders").astype(np.int64), array(doc, "codes"))


def link_detail(doc: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(rx_dbm, snr_db with NaN where none, reason) per link of a ``link_edges`` document
    that carries the ns-3 backend's detail; None otherwise."""
    if doc.get("type") != "link_edges" or "rx_dbm" not in doc:
        return None
    rx = array(doc, "rx_dbm").astype(np.float32)
    snr = array(doc, "snr_db").astype(np.float32)
    rx[rx == protocol.NO_VALUE] = np.nan
    snr[snr == protocol.NO_VALUE] = np.nan
    return rx, snr, array(doc, "reason")


def link_detail_metrics(codes: np.ndarray, detail: tuple[np.ndarray, np.ndarray, np.ndarray]
                        ) -> dict[str, float]:
    """One step's ns-3 link detail as flat numbers for plots: ``radio_rx_dbm`` and
    ``radio_snr_db`` (means over the delivered links that report them) and
    ``radio_drop_<reason>`` (links dropped for each reason, ``protocol.ns3_reason``)."""
    rx, snr, reason = detail
    got = codes == protocol.LinkStatus.DELIVERED
    out: dict[str, float] = {}
    for name, v in (("radio_rx_dbm", rx), ("radio_snr_db", snr)):
        ok = got & np.isfinite(v)
        if ok.any():
            out[name] = round(float(v[ok].mean()), 3)
    for r, c in zip(*np.unique(reason[reason > 0], return_counts=True), strict=True):
        out["radio_drop_" + protocol.ns3_reason(int(r)).replace(" ", "_").replace("-", "_")
            .lower()] = int(c)
    return out


def array(doc: dict[str, Any], name: str) -> np.ndarray:
    """Field ``name`` of a document as a numpy array of its wire dtype."""
    for spec in doc["_arrays"]:
        if spec["name"] == name:
            return _arr_from_json(doc[name], spec["dtype"], spec["shape"])
    raise KeyError(f"{doc['type']} document has no array {name!r}")


__all__ = ["FIELDS", "RAW_IMAGE", "RAW_IMAGE_SCHEMA", "array", "image_doc", "image_from_doc",
           "json_schema", "link_detail", "link_detail_metrics", "link_edges", "schema_bytes",
           "to_doc", "to_wire"]
