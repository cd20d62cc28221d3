"""Rewrite a cut or damaged MCAP recording into a complete file (indexes, summary, footer).

    vgai recover recordings/r1/run.mcap                 # in place; the original kept beside it
    vgai recover recordings/r1/run.mcap --out /other/disk/run.mcap

What the file's readable chunks hold is copied as it was (schemas, channels, messages,
metadata); a chunk that does not decode is left out and named. `vgai replay` and `vgai viz`
read cut files too, but stock MCAP tools need the summary this writes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vgai_world.core.config import ConfigError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", type=Path, help="the recording to repair, e.g. "
                                                "recordings/<run>/run.mcap")
    p.add_argument("--out", type=Path, default=None,
                   help="write the repaired file here (default: in place of the recording, "
                        "which is kept beside it under a timestamped name)")


def run(args: argparse.Namespace) -> int:
    from vgai_world.recording.recover import recover
    from vgai_world.runtime.paths import check_out_file, keep_old

    src: Path = args.recording
    if not src.is_file():
        raise ConfigError(f"{src}: no such recording")
    with open(src, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise ConfigError(f"{src}: not an MCAP file (no MCAP magic at its start)")
    out = check_out_file(args.out if args.out is not None else src, "--out")
    in_place = out.resolve() == src.resolve()
    tmp_out = out.with_name(f"{out.stem}.recovered{out.suffix}") if in_place else out
    if not in_place:
        keep_old(out)
    try:
        res = recover(src, tmp_out)
    except OSError as e:
        raise ConfigError(f"--out {out}: cannot write the repaired file ({e.strerror}); give "
                          f"--out on a file system with room") from None
    if in_place:
        kept = keep_old(src)
        tmp_out.rename(src)
        where = f"{src} (the original kept as {kept})"
    else:
        where = str(out)
    how = (f"it was cut or damaged: {res.problem}; {res.lost_chunks} unreadable chunk(s) left "
           f"out" if res.truncated or res.lost_chunks else
           "it was complete but had no summary" if not res.had_summary else
           "it was already complete: rewritten unchanged")
    print(f"recovered {res.messages} messages on {res.channels} channels into {where} ({how})")
    return 0
