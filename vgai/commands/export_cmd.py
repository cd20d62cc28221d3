"""Write a recording in another format: a ROS 2 bag (MCAP with ros2msg schemas and CDR messages).

    vgai export recordings/r1/run.mcap --ros2 recordings/r1/ros2.mcap
    ros2 bag info recordings/r1/ros2.mcap       # on a machine with ROS 2; Foxglove opens it too

The bag holds the topics `vgai world --ros2` publishes live: /vgai/drone_<i>/pose
(geometry_msgs/msg/PoseStamped), /tf (tf2_msgs/msg/TFMessage) and, for a recording with camera
strips, /vgai/drone_<i>/camera/image (sensor_msgs/msg/Image); docs/ROS2.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vgai_world.core.config import ConfigError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", type=Path, help="recordings/<run>/run.mcap")
    p.add_argument("--ros2", type=Path, required=True, metavar="OUT.mcap",
                   help="write the ROS 2 bag here (an existing file is kept beside it under a "
                        "timestamped name)")


def run(args: argparse.Namespace) -> int:
    from vgai_world.recording.ros2_export import export_ros2
    from vgai_world.runtime.paths import check_out_file, keep_old

    if not args.recording.is_file():
        raise ConfigError(f"{args.recording}: no such recording; record one with `vgai record` "
                          f"or `vgai swarm --record`")
    out = check_out_file(args.ros2, "--ros2")
    if out.resolve() == args.recording.resolve():
        raise ConfigError("--ros2: that is the recording itself; give another file")
    keep_old(out)
    counts, rec = export_ros2(args.recording, out)
    if not counts:
        out.unlink()
        raise ConfigError(f"{args.recording}: no world state in the recording, nothing to "
                          f"export" + (f" ({rec.problem})" if rec.truncated else ""))
    note = (f" (truncated recording: {rec.problem}; exported its complete chunks)"
            if rec.truncated else "")
    print(f"wrote {out}: {sum(counts.values())} messages on {len(counts)} topics{note}")
    return 0
