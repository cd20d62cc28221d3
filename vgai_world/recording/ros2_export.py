"""A recording as a ROS 2 bag: an MCAP with the ``ros2`` profile, ``ros2msg`` schemas and ``cdr``
messages, which rosbag2 (``ros2 bag info/play``), Foxglove and every MCAP ROS 2 reader open.

``vgai export RUN.mcap --ros2 OUT.mcap`` writes the topics that ``vgai world --ros2`` publishes
live (``runtime.ros2``): per recorded ``world/state`` the poses ``/vgai/drone_<i>/pose`` and one
``/tf``, and per recorded camera strip (``agent/<i>/obs/image``) ``/vgai/drone_<i>/camera/image``;
the same CDR bytes as live (``runtime.ros2_cdr``), with the standard message definitions as
schemas (``ros2_cdr.msgdef``). A message's log and publish time, and its header stamp, are the
recorded ``log_time``. A truncated recording is exported up to its last complete chunk.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

from mcap.writer import CompressionType, Writer

from vgai_world.core.constants import ALTITUDE
from vgai_world.recording import codec
from vgai_world.recording.reader import Recording, iter_messages
from vgai_world.runtime import ros2
from vgai_world.runtime import ros2_cdr as cdr

log = logging.getLogger(__name__)

_OBS_IMAGE = re.compile(r".*/agent/(\d+)/obs/image")


class _Bag:
    def __init__(self, f) -> None:
        self.w = Writer(f, compression=CompressionType.ZSTD)
        self.w.start(profile="ros2", library="vgai")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}

    def put(self, topic: str, rtype: cdr.RosType, payload: bytes, log_time: int) -> None:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(rtype.name)
            if sid is None:
                sid = self._schemas[rtype.name] = self.w.register_schema(
                    name=rtype.name, encoding="ros2msg", data=cdr.msgdef(rtype.name).encode())
            cid = self._channels[topic] = self.w.register_channel(
                topic=topic, message_encoding="cdr", schema_id=sid)
        seq = self.counts.get(topic, 0)
        self.counts[topic] = seq + 1
        self.w.add_message(channel_id=cid, log_time=log_time, publish_time=log_time,
                           data=payload, sequence=seq)


def export_ros2(src: Path, out: Path) -> tuple[dict[str, int], Recording]:
    """Write ``src``'s ROS 2 bag to ``out``; (messages per topic, what the read found)."""
    rec = Recording(Path(src))
    with open(out, "wb") as f:
        bag = _Bag(f)
        try:
            for m in iter_messages(src, rec):
                if m.schema == "vgai.state":
                    pos = codec.array(json.loads(m.data), "positions")
                    xyz = [(float(x), float(y), ALTITUDE) for x, y in pos]
                    for i, p in enumerate(xyz):
                        bag.put(ros2.pose_topic(i), ros2.POSE,
                                cdr.pose_stamped(m.log_time, ros2.WORLD_FRAME, p), m.log_time)
                    bag.put(ros2.TF_TOPIC, ros2.TF, cdr.tf_message(
                        m.log_time, ros2.WORLD_FRAME, [ros2.drone_frame(i)
                                                       for i in range(len(xyz))], xyz),
                            m.log_time)
                elif m.schema == codec.RAW_IMAGE and (hit := _OBS_IMAGE.fullmatch(m.topic)):
                    i = int(hit[1])
                    img = codec.image_from_doc(json.loads(m.data))
                    bag.put(ros2.image_topic(i), ros2.IMAGE,
                            cdr.image(m.log_time, ros2.drone_frame(i), img), m.log_time)
        finally:
            bag.w.finish()
    return bag.counts, rec


__all__ = ["export_ros2"]
