"""Turn an MCAP recording into a Rerun recording (.rrd, with a blueprint) and a PNG figure.

    vgai viz recordings/r1/run.mcap --out recordings/r1/run.rrd
    vgai viz recordings/r1/run.mcap --out run.rrd --png run.png
    vgai viz recordings/r1/run.mcap --spawn          # open the viewer (needs a display)

The .rrd holds the swarm in 2-D (agents, trails, velocity arrows), each step's radio links
(delivered green, dropped red), camera images if recorded, the cost curve and message counters,
on a `step` timeline (entities listed in vgai_world/recording/viz.py). A truncated recording is
shown up to its last complete chunk, with a warning.
"""

from __future__ import annotations

import argparse
import logging
import subprocess
import sys
from pathlib import Path

from vgai_world.core.config import ConfigError

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", type=Path, help="recordings/<run>/run.mcap")
    p.add_argument("--out", type=Path, default=None,
                   help="the .rrd to write (default: next to the recording, run.rrd)")
    p.add_argument("--spawn", action="store_true",
                   help="open the written .rrd in the Rerun viewer (python -m rerun)")
    p.add_argument("--png", type=Path, default=None,
                   help="also write a static trajectory figure here (no viewer needed)")


def run(args: argparse.Namespace) -> int:
    from vgai_world.recording.reader import load_run
    from vgai_world.recording.viz import write_png, write_rrd

    if not args.recording.is_file():
        raise ConfigError(f"{args.recording}: no such recording; record one with `vgai record` "
                          f"or `vgai swarm --record`")
    from vgai_world.runtime.paths import check_out_file, keep_old

    out = check_out_file(args.out or args.recording.with_suffix(".rrd"), "--out")
    try:
        data = load_run(args.recording)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    keep_old(out)  # an earlier .rrd is kept beside the new one, as recordings are
    write_rrd(data, out)
    note = (f" (truncated recording: {data.recording.problem}; shown up to its last complete "
            f"chunk)" if data.recording.truncated else "")
    print(f"wrote {out}: run {data.run}, N={data.n}, {len(data.steps)} steps{note}")
    if args.png is not None:
        write_png(data, args.png)
        print(f"wrote {args.png}")
    if args.spawn:
        try:
            subprocess.Popen([sys.executable, "-m", "rerun", str(out)], start_new_session=True)
        except OSError as e:
            log.error("could not start the Rerun viewer (%s); open %s with `rerun %s`", e, out,
                      out)
            return 1
    return 0
