"""ROS 2 over Zenoh without ROS: the swarm as rmw_zenoh topics that ROS 2 tools see.

rmw_zenoh (ROS 2's Zenoh middleware, ros2/rmw_zenoh ``docs/design.md``) maps ROS 2 onto plain
Zenoh, so a vgai process can speak it directly. The contract, as that design document gives it:

- **Data key** of a topic: ``<domain>/<fully qualified topic, no leading slash>/<DDS type
  name>/<RIHS01 type hash>``, e.g. ``0/vgai/drone_3/pose/geometry_msgs::msg::dds_::PoseStamped_
  /RIHS01_10f3...``. The payload is the message in CDR (``ros2_cdr``).
- **Attachment** of every sample: int64 sequence number, int64 source timestamp (ns since the
  UNIX epoch), uint8 GID length (16), the publisher's 16-byte GID; little-endian, 33 bytes.
- **Liveliness tokens** (the ROS graph): a node ``@ros2_lv/<domain>/<zid>/<node id>/<node id>/NN/
  <enclave>/<namespace>/<node>`` and per publisher (``MP``) or subscription (``MS``)
  ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>/<topic>/
  <DDS type>/<hash>/<qos>``, where names are mangled (``/`` -> ``%``; an empty one is ``%``),
  ``<zid>`` is the Zenoh session id and ``<qos>`` the compact QoS, ``::,10:,:,:,,`` for the
  defaults (reliable, volatile, keep last 10).

vgai's topics (docs/ROS2.md):

- ``/vgai/drone_<i>/pose`` (geometry_msgs/msg/PoseStamped, frame ``world``): drone i at (x, y,
  flight altitude), identity orientation (the drones do not rotate);
- ``/tf`` (tf2_msgs/msg/TFMessage): ``world`` -> ``drone_<i>`` for every drone, one message per
  step;
- ``/vgai/drone_<i>/camera/image`` (sensor_msgs/msg/Image, frame ``drone_<i>``): drone i's camera
  strip (its four views side by side, the strip the CNN sees), when the run renders images;
- ``/vgai/drone_<i>/cmd`` (geometry_msgs/msg/Twist), subscribed by ``vgai agent --controller
  ros2``: an external ROS 2 node flies drone i (``ros2_agent``).

A step's messages carry its publication time as header stamp and source timestamp.
"""

from __future__ import annotations

import hashlib
import struct
import time
from typing import Any

import numpy as np
import zenoh

from vgai_world.core.constants import ALTITUDE
from vgai_world.runtime import ros2_cdr as cdr
from vgai_world.runtime.declarations import undeclare_all
from vgai_world.runtime.ros2_cdr import TYPES, RosType

DEFAULT_DOMAIN = 0
"""ROS_DOMAIN_ID when none is given (ROS 2's default)."""
QOS_DEFAULT = "::,10:,:,:,,"
"""rmw_zenoh's compact QoS of the default profile: reliable, volatile, keep last 10."""
WORLD_FRAME = "world"
ATTACHMENT = struct.Struct("<qqB16s")
LV_PREFIX = "@ros2_lv"

POSE = TYPES["geometry_msgs/msg/PoseStamped"]
TF = TYPES["tf2_msgs/msg/TFMessage"]
IMAGE = TYPES["sensor_msgs/msg/Image"]
TWIST = TYPES["geometry_msgs/msg/Twist"]
TF_TOPIC = "/tf"


def pose_topic(i: int) -> str:
    return f"/vgai/drone_{i}/pose"


def image_topic(i: int) -> str:
    return f"/vgai/drone_{i}/camera/image"


def cmd_topic(i: int) -> str:
    return f"/vgai/drone_{i}/cmd"


def drone_frame(i: int) -> str:
    return f"drone_{i}"


def check_domain(domain: int) -> int:
    """A ROS_DOMAIN_ID (0-232, ROS 2's range); ValueError with the range otherwise."""
    if not isinstance(domain, int) or isinstance(domain, bool) or not 0 <= domain <= 232:
        raise ValueError(f"ROS domain {domain!r}: use an integer in 0..232 (ROS_DOMAIN_ID)")
    return domain


def mangle(name: str) -> str:
    """A name in a liveliness token: ``/`` -> ``%``, empty -> ``%``."""
    return name.replace("/", "%") or "%"


def topic_key(domain: int, topic: str, rtype: RosType) -> str:
    """The Zenoh key of ``topic``'s samples."""
    return f"{domain}/{topic.strip('/')}/{rtype.dds}/{rtype.rihs01}"


def node_token(domain: int, zid: str, node_id: int, node: str, namespace: str = "") -> str:
    return f"{LV_PREFIX}/{domain}/{zid}/{node_id}/{node_id}/NN/%/{mangle(namespace)}/{node}"


def entity_token(domain: int, zid: str, node_id: int, entity_id: int, kind: str, node: str,
                 topic: str, rtype: RosType, qos: str = QOS_DEFAULT, namespace: str = "") -> str:
    """The liveliness token of a publisher (``kind`` MP) or subscription (MS) on ``topic``."""
    if kind not in ("MP", "MS"):
        raise ValueError(f"entity kind {kind!r}: MP (publisher) or MS (subscription)")
    return (f"{LV_PREFIX}/{domain}/{zid}/{node_id}/{entity_id}/{kind}/%/{mangle(namespace)}/"
            f"{node}/{mangle(topic)}/{rtype.dds}/{rtype.rihs01}/{qos}")


def gid_of(token: str) -> bytes:
    """A 16-byte GID for an entity: the first 16 bytes of the SHA-256 of its liveliness token
    (unique per session and entity, stable across its samples)."""
    return hashlib.sha256(token.encode()).digest()[:16]


def attachment(seq: int, stamp_ns: int, gid: bytes) -> bytes:
    return ATTACHMENT.pack(seq, stamp_ns, 16, gid)


def read_attachment(b: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp ns, GID) of an rmw_zenoh attachment; ValueError."""
    if len(b) != ATTACHMENT.size:
        raise ValueError(f"an rmw_zenoh attachment is {ATTACHMENT.size} bytes, got {len(b)}")
    seq, ts, n, gid = ATTACHMENT.unpack(b)
    if n != 16:
        raise ValueError(f"attachment GID length {n}, expected 16")
    return seq, ts, gid


class _Publisher:
    def __init__(self, session: zenoh.Session, key: str, token: str) -> None:
        self.pub = session.declare_publisher(key)
        self.token = session.liveliness().declare_token(token)
        self.gid = gid_of(token)
        self.seq = 0

    def put(self, payload: bytes, stamp_ns: int) -> None:
        self.seq += 1
        self.pub.put(payload, attachment=attachment(self.seq, stamp_ns, self.gid))

    def undeclare(self) -> None:
        undeclare_all((self.token, self.pub))


class Ros2Publisher:
    """Publishes a run's poses, transforms and (with ``images``) camera strips as the ROS 2
    topics of the module docstring, on ``session``; a context manager that declares the node's
    and every publisher's liveliness token (so ``ros2 node list`` / ``ros2 topic list`` with
    rmw_zenoh_cpp see them) and withdraws them at exit."""

    def __init__(self, session: zenoh.Session, n: int, domain: int = DEFAULT_DOMAIN,
                 images: bool = False, node: str = "vgai_world") -> None:
        self.session, self.n, self.domain = session, n, check_domain(domain)
        self.images, self.node = images, node
        self.zid = str(session.zid())
        self._pubs: dict[str, _Publisher] = {}
        self._node_token: Any = None

    def __enter__(self) -> Ros2Publisher:
        self._node_token = self.session.liveliness().declare_token(
            node_token(self.domain, self.zid, 0, self.node))
        topics = [(TF_TOPIC, TF)] + [(pose_topic(i), POSE) for i in range(self.n)]
        topics += [(image_topic(i), IMAGE) for i in range(self.n if self.images else 0)]
        for eid, (topic, rtype) in enumerate(topics, start=1):
            self._pubs[topic] = _Publisher(
                self.session, topic_key(self.domain, topic, rtype),
                entity_token(self.domain, self.zid, 0, eid, "MP", self.node, topic, rtype))
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self._pubs.values():
            p.undeclare()
        undeclare_all([self._node_token])

    def state(self, positions: np.ndarray, stamp_ns: int | None = None) -> None:
        """One step's poses and transforms; ``positions`` (n, 2) in metres."""
        stamp = time.time_ns() if stamp_ns is None else int(stamp_ns)
        xyz = np.column_stack([np.asarray(positions, float), np.full(len(positions), ALTITUDE)])
        for i, p in enumerate(xyz):
            self._pubs[pose_topic(i)].put(cdr.pose_stamped(stamp, WORLD_FRAME, tuple(p)), stamp)
        self._pubs[TF_TOPIC].put(cdr.tf_message(stamp, WORLD_FRAME,
                                                [drone_frame(i) for i in range(len(xyz))], xyz),
                                 stamp)

    def camera(self, i: int, strip: np.ndarray, stamp_ns: int | None = None) -> None:
        """Drone i's camera strip (uint8 (H, W) or (H, W, 3)), if this publisher has images."""
        pub = self._pubs.get(image_topic(i))
        if pub is not None:
            stamp = time.time_ns() if stamp_ns is None else int(stamp_ns)
            pub.put(cdr.image(stamp, drone_frame(i), strip), stamp)


__all__ = ["ATTACHMENT", "DEFAULT_DOMAIN", "IMAGE", "POSE", "QOS_DEFAULT", "TF", "TF_TOPIC",
           "TWIST", "WORLD_FRAME", "Ros2Publisher", "attachment", "check_domain", "cmd_topic",
           "drone_frame", "entity_token", "gid_of", "image_topic", "mangle", "node_token",
           "pose_topic", "read_attachment", "topic_key"]
