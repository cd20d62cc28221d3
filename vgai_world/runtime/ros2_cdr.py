"""The ROS 2 messages vgai speaks, in CDR: what rmw_zenoh (and every DDS RMW) puts on the wire.

Encoding: a 4-byte encapsulation header ``00 01 00 00`` (CDR, little-endian; XCDR1, what ROS 2
writes), then the fields in order, each primitive aligned to its own size (at most 8) counted
from the byte after the header; a string is a uint32 length that counts its terminating NUL,
the bytes, the NUL; a sequence a uint32 count, then its elements. The message definitions are
the standard ones (ROS 2 Jazzy; unchanged since Humble):

- ``builtin_interfaces/msg/Time``: int32 sec, uint32 nanosec
- ``std_msgs/msg/Header``: Time stamp, string frame_id
- ``geometry_msgs/msg/PoseStamped``: Header, Pose (Point position: 3 float64; Quaternion
  orientation: 4 float64, x y z w)
- ``tf2_msgs/msg/TFMessage``: TransformStamped[] (Header, string child_frame_id, Transform:
  Vector3 translation, Quaternion rotation)
- ``sensor_msgs/msg/Image``: Header, uint32 height, uint32 width, string encoding, uint8
  is_bigendian, uint32 step, uint8[] data
- ``geometry_msgs/msg/Twist``: Vector3 linear, Vector3 angular (each 3 float64)

``TYPES`` holds each one's DDS type name and RIHS01 type hash (REP-2011), the two parts of an
rmw_zenoh key expression; the tests check every encoding with rosbags' CDR deserializer and
every hash with its RIHS01 implementation.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

HEADER = b"\x00\x01\x00\x00"
"""Encapsulation: CDR_LE, options 0."""


@dataclass(frozen=True)
class RosType:
    """A ROS 2 message type as rmw_zenoh names it."""

    name: str
    """``pkg/msg/Name``, what ``ros2 topic echo`` shows."""
    rihs01: str
    """Its type hash, ``RIHS01_<64 hex digits>``."""

    @property
    def dds(self) -> str:
        """The DDS type name: ``pkg::msg::dds_::Name_``."""
        pkg, kind, short = self.name.split("/")
        return f"{pkg}::{kind}::dds_::{short}_"


TYPES: dict[str, RosType] = {t.name: t for t in (
    RosType("geometry_msgs/msg/PoseStamped",
            "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"),
    RosType("tf2_msgs/msg/TFMessage",
            "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"),
    RosType("sensor_msgs/msg/Image",
            "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"),
    RosType("geometry_msgs/msg/Twist",
            "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"),
)}


_SEP = "=" * 80
_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/Transform": ("geometry_msgs/Vector3 translation\n"
                                "geometry_msgs/Quaternion rotation"),
    "geometry_msgs/TransformStamped": ("std_msgs/Header header\nstring child_frame_id\n"
                                       "geometry_msgs/Transform transform"),
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "sensor_msgs/Image": ("std_msgs/Header header\nuint32 height\nuint32 width\n"
                          "string encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data"),
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
}
"""The standard .msg definitions (comments left out), by ``pkg/Name``."""


def msgdef(name: str) -> str:
    """The ``ros2msg`` schema text of ``pkg/msg/Name`` (what rosbag2 writes into an MCAP): its
    definition, then every type it uses, each after a line of 80 ``=`` and ``MSG: pkg/Name``."""
    pkg, _, short = name.split("/")
    root = f"{pkg}/{short}"
    order: list[str] = []

    def visit(t: str) -> None:
        for line in _DEFS[t].splitlines():
            dep = line.split()[0].removesuffix("[]")
            if "/" in dep and dep not in order:
                order.append(dep)
                visit(dep)

    visit(root)
    parts = [_DEFS[root]] + [f"{_SEP}\nMSG: {dep}\n{_DEFS[dep]}" for dep in order]
    return "\n".join(parts) + "\n"


class CdrError(ValueError):
    """A CDR payload that is not the message it should be (truncated, wrong header, ...)."""


class _Writer:
    def __init__(self) -> None:
        self.buf = bytearray(HEADER)

    def _align(self, n: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - 4) % n)

    def put(self, fmt: str, *values: float | int) -> None:
        """Pack ``values`` (one struct format letter, optionally repeated: "3d", "iI"), aligned
        to the first field's size."""
        self._align(struct.calcsize("<" + next(c for c in fmt if c.isalpha())))
        self.buf += struct.pack("<" + fmt, *values)

    def string(self, s: str) -> None:
        b = s.encode()
        self.put("I", len(b) + 1)
        self.buf += b + b"\x00"

    def header(self, stamp_ns: int, frame_id: str) -> None:
        self.put("iI", *divmod(int(stamp_ns), 10**9))
        self.string(frame_id)


def pose_stamped(stamp_ns: int, frame_id: str, xyz: tuple[float, float, float],
                 quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)) -> bytes:
    """A geometry_msgs/msg/PoseStamped."""
    w = _Writer()
    w.header(stamp_ns, frame_id)
    w.put("3d", *map(float, xyz))
    w.put("4d", *map(float, quat))
    return bytes(w.buf)


def tf_message(stamp_ns: int, parent: str, children: list[str], xyz: np.ndarray) -> bytes:
    """A tf2_msgs/msg/TFMessage: ``parent`` -> each child at its row of ``xyz`` (k, 3), no
    rotation."""
    w = _Writer()
    w.put("I", len(children))
    for child, p in zip(children, np.asarray(xyz, float), strict=True):
        w.header(stamp_ns, parent)
        w.string(child)
        w.put("3d", *map(float, p))
        w.put("4d", 0.0, 0.0, 0.0, 1.0)
    return bytes(w.buf)


def image(stamp_ns: int, frame_id: str, img: np.ndarray) -> bytes:
    """A sensor_msgs/msg/Image of a uint8 (H, W) (``mono8``) or (H, W, 3) (``rgb8``) array."""
    img = np.ascontiguousarray(img, np.uint8)
    h, w_ = img.shape[:2]
    c = 1 if img.ndim == 2 else img.shape[2]
    enc = {1: "mono8", 3: "rgb8", 4: "rgba8"}.get(c)
    if enc is None:
        raise CdrError(f"an image of {c} channels has no ROS encoding here (mono8, rgb8, rgba8)")
    w = _Writer()
    w.header(stamp_ns, frame_id)
    w.put("II", h, w_)
    w.string(enc)
    w.put("B", 0)
    w.put("I", w_ * c)
    w.put("I", img.size)
    w.buf += img.tobytes()
    return bytes(w.buf)


def twist(linear: tuple[float, float, float], angular: tuple[float, float, float] = (0, 0, 0)
          ) -> bytes:
    """A geometry_msgs/msg/Twist."""
    w = _Writer()
    w.put("3d", *map(float, linear))
    w.put("3d", *map(float, angular))
    return bytes(w.buf)


TWIST_SIZE = 4 + 48


def read_twist(payload: bytes) -> tuple[np.ndarray, np.ndarray]:
    """(linear, angular) of a CDR geometry_msgs/msg/Twist, each float64 (3,); CdrError on a
    payload that is not one (it is exactly 52 bytes, little- or big-endian CDR)."""
    if len(payload) != TWIST_SIZE:
        raise CdrError(f"a geometry_msgs/msg/Twist is {TWIST_SIZE} bytes of CDR, got "
                       f"{len(payload)}")
    kind = payload[:2]
    if kind not in (b"\x00\x01", b"\x00\x00"):
        raise CdrError(f"encapsulation {payload[:4].hex()}: expected plain CDR (00 01 00 00 "
                       f"little-endian or 00 00 00 00 big-endian)")
    v = np.frombuffer(payload, "<f8" if kind == b"\x00\x01" else ">f8", 6, 4).astype(float)
    if not np.all(np.isfinite(v)):
        raise CdrError("a Twist with a non-finite component")
    return v[:3], v[3:]


__all__ = ["HEADER", "TWIST_SIZE", "TYPES", "CdrError", "RosType", "image", "msgdef",
           "pose_stamped", "read_twist", "tf_message", "twist"]
