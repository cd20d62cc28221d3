"""Turn an MCAP recording into a Rerun recording (.rrd, with a blueprint) and a PNG figure, put
several runs side by side in one, or stream a run to Rerun or Foxglove while it goes (--live).

    vgai viz recordings/r1/run.mcap --out recordings/r1/run.rrd
    vgai viz recordings/r1/run.mcap --out run.rrd --png run.png
    vgai viz recordings/a/run.mcap recordings/b/run.mcap --out cmp.rrd --png cmp.png   # compare
    vgai viz recordings/r1/run.mcap --spawn          # open the viewer (needs a display)
    rerun recordings/r1/run.rrd                      # ... or later, with rerun-sdk's viewer
    vgai viz --live --run r1 --connect tcp/127.0.0.1:7447 --serve 9877   # then, anywhere:
    rerun rerun+http://127.0.0.1:9877/proxy
    vgai viz --live --run r1 --connect tcp/127.0.0.1:7447 --viewer rerun+http://127.0.0.1:9876/proxy
    vgai viz --live --run r1 --connect tcp/127.0.0.1:7447 --foxglove   # Foxglove: ws://127.0.0.1:8765

The .rrd holds the swarm in 2-D (agents, trails, velocity arrows) and 3-D (agents at their
altitude, camera frusta), each step's radio links (delivered green, dropped red), camera images
if recorded, the cost curve and message counters, on a `step` timeline (entities listed in
vgai_world/recording/viz.py). A truncated recording is shown up to its last complete chunk,
with a warning.

Several recordings (the same seed under two radios, two controllers, ...) go into one .rrd
(--out required) on one shared `step` timeline: each run's entities under `runs/<name>/`
(name: the recording's run id, else its file stem; a repeated name gets `-2`, `-3`, ...), a
blueprint with one 2-D swarm view per run side by side and every run's cost on one plot; --png
draws one trajectory panel per run (one scale for all) above one cost plot of every run
(vgai_world/recording/compare.py). One recording gives exactly the single-run output.

--live subscribes to the run's world outputs over Zenoh (a process of its own,
like the recorder) and logs the same entities as the run goes (vgai_world/recording/live.py).
--foxglove (with or without a Rerun sink) also serves them to Foxglove from a foxglove-sdk
WebSocket server: the recording's channels, live (vgai_world/recording/foxglove_live.py); the
layout vgai_world/recording/foxglove_layout.json shows the 3-D swarm, cameras and cost plot.
Rerun needs the Rerun SDK, an optional extra: `pip install 'vgai[viz]'`; Foxglove needs
foxglove-sdk: `pip install 'vgai[foxglove]'` (the dev install has both; the container image has
foxglove-sdk only).
"""

from __future__ import annotations

import argparse
import logging
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from vgai.cli_config import DEFAULT_FOXGLOVE_PORT, tcp_port
from vgai_world.core.config import ConfigError
from vgai_world.runtime.processes import EXIT_DELAY_HELP, hold
from vgai_world.runtime.transport import add_endpoint_args, endpoints_from_args, open_session

if TYPE_CHECKING:
    from vgai_world.recording.reader import RunData

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recordings", type=Path, nargs="*", default=[], metavar="RECORDING",
                   help="recordings/<run>/run.mcap (not with --live); several: the runs side by "
                        "side in one .rrd, each under runs/<name>/, on one step timeline")
    p.add_argument("--out", type=Path, default=None,
                   help="the .rrd to write (default: next to the recording, run.rrd; required "
                        "with several recordings; with --live: only if given)")
    p.add_argument("--spawn", action=argparse.BooleanOptionalAction, default=False,
                   help="open the Rerun viewer (the `rerun` binary of rerun-sdk; needs a "
                        "display, else exit 2)")
    p.add_argument("--png", type=Path, default=None,
                   help="also write a static trajectory figure here (no viewer needed; "
                        "several recordings: one panel per run above one cost plot)")
    live = p.add_argument_group("live view")
    live.add_argument("--live", action=argparse.BooleanOptionalAction, default=False,
                      help="stream run --run to Rerun while it goes, from its Zenoh messages")
    live.add_argument("--run", default=None, help="run id to show live (the world's --run)")
    live.add_argument("--serve", type=int, default=None, metavar="PORT",
                      help="serve the stream over gRPC on --bind:PORT (viewers connect with "
                           "`rerun rerun+http://HOST:PORT/proxy`)")
    live.add_argument("--bind", default="127.0.0.1",
                      help="address the --serve server listens on (default 127.0.0.1)")
    live.add_argument("--viewer", default=None, metavar="URL",
                      help="push the stream to a running viewer, e.g. "
                           "rerun+http://127.0.0.1:9876/proxy (what a plain `rerun` listens on)")
    live.add_argument("--foxglove", type=tcp_port, nargs="?", const=DEFAULT_FOXGLOVE_PORT,
                      default=None, metavar="PORT",
                      help="also (or only) serve the run to Foxglove: a foxglove-sdk WebSocket "
                           f"server on --bind:PORT (default {DEFAULT_FOXGLOVE_PORT}); open "
                           "ws://HOST:PORT in Foxglove and import the layout "
                           "vgai_world/recording/foxglove_layout.json")
    live.add_argument("--images", action=argparse.BooleanOptionalAction, default=False,
                      help="also subscribe to the agents' observations to show their cameras")
    live.add_argument("--linger", type=float, default=1.0,
                      help="seconds to keep going after the run's end (default 1; a --serve "
                           "server stops with the process, connected viewers keep the data)")
    live.add_argument("--timeout", type=float, default=None,
                      help="stop after this many seconds even if the run has not ended")
    live.add_argument("--ready-file", type=Path, default=None,
                      help="create this file once subscribed; removed at exit")
    live.add_argument("--exit-delay", type=float, default=0.0, metavar="SECONDS",
                      help=EXIT_DELAY_HELP + "; a --serve server keeps serving the run to "
                           "viewers that connect meanwhile")
    add_endpoint_args(p, default_mode="client")


def _rerun_sinks(args: argparse.Namespace) -> bool:
    return (args.serve is not None or args.viewer is not None or args.spawn
            or args.out is not None)


def run(args: argparse.Namespace) -> int:
    if not (args.live and args.foxglove is not None and not _rerun_sinks(args)):
        try:
            import rerun  # noqa: F401  (optional: the [viz] extra)
        except ImportError:
            raise ConfigError("needs the Rerun SDK, which is not installed: pip install "
                              "'vgai[viz]'") from None
    if args.live:
        return _live(args)
    if args.foxglove is not None:
        raise ConfigError("--foxglove streams a running swarm: use it with --live --run RUN "
                          "(a recording opens in Foxglove as it is: File > Open, run.mcap)")
    if not args.recordings:
        raise ConfigError("give a recording (recordings/<run>/run.mcap), or --live --run RUN")
    for path in args.recordings:  # every path before any is read: a typo costs no waiting
        if not path.is_file():
            raise ConfigError(f"{path}: no such recording; record one with `vgai record` "
                              f"or `vgai swarm --record`")
    if len(args.recordings) > 1:
        return _compare(args)
    from vgai_world.recording.viz import write_png, write_rrd
    from vgai_world.runtime.paths import check_out_file, keep_old

    (recording,) = args.recordings
    out = check_out_file(args.out or recording.with_suffix(".rrd"), "--out")
    data = _load(recording)
    keep_old(out)  # an earlier .rrd is kept beside the new one, as recordings are
    write_rrd(data, out)
    print(f"wrote {out}: run {data.run}, N={data.n}, {len(data.steps)} steps{_note(data)}")
    if args.png is not None:
        write_png(data, args.png)
        print(f"wrote {args.png}")
    if args.spawn:
        _spawn(out)
    return 0


def _load(path: Path) -> RunData:
    from vgai_world.recording.reader import load_run

    try:
        return load_run(path)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _note(data: RunData) -> str:
    return (f" (truncated recording: {data.recording.problem}; shown up to its last complete "
            f"chunk)" if data.recording.truncated else "")


def _spawn(out: Path) -> None:
    from vgai_world.recording.live import NO_DISPLAY, has_display

    if not has_display():
        raise ConfigError(NO_DISPLAY.replace("FILE.rrd", str(out)))
    try:
        subprocess.Popen([sys.executable, "-m", "rerun", str(out)], start_new_session=True)
    except OSError as e:
        raise ConfigError(f"could not start the Rerun viewer ({e}); open {out} with "
                          f"`rerun {out}`") from None


def _compare(args: argparse.Namespace) -> int:
    from vgai_world.recording.compare import run_names, write_compare_png, write_compare_rrd
    from vgai_world.runtime.paths import check_out_file, keep_old

    if args.out is None:  # no one recording's directory is the obvious home of a comparison
        raise ConfigError(f"{len(args.recordings)} recordings go into one .rrd: give --out "
                          f"FILE.rrd")
    out = check_out_file(args.out, "--out")
    if args.png is not None:
        check_out_file(args.png, "--png")
    runs = [_load(path) for path in args.recordings]
    names = run_names(runs)
    keep_old(out)
    write_compare_rrd(runs, names, out)
    print(f"wrote {out}: {len(runs)} runs side by side, under runs/<name>/")
    for path, data, name in zip(args.recordings, runs, names, strict=True):
        print(f"  {name}: {path}, run {data.run}, N={data.n}, {len(data.steps)} "
              f"steps{_note(data)}")
    if args.png is not None:
        write_compare_png(runs, names, args.png)
        print(f"wrote {args.png}: one panel per run, one cost plot")
    if args.spawn:
        _spawn(out)
    return 0


def _live(args: argparse.Namespace) -> int:
    from vgai_world.recording.live import LiveSink, LiveViewer, RerunSink, make_stream
    from vgai_world.runtime.protocol import ProtocolError, check_run

    if args.run is None:
        raise ConfigError("--live needs --run RUN (the world's run id)")
    try:
        check_run(args.run)
    except ProtocolError as e:
        raise ConfigError(f"--run: {e}") from None
    if not _rerun_sinks(args) and args.foxglove is None:
        raise ConfigError("--live needs a sink: --serve PORT, --viewer URL, --spawn or --out "
                          "FILE.rrd (Rerun), or --foxglove [PORT]")
    if not args.listen and not args.connect:
        args.connect = ["tcp/127.0.0.1:7447"]
    sinks: list[LiveSink] = []
    rec = url = fox = None
    try:
        ep = endpoints_from_args(args, default_mode="client")
        if _rerun_sinks(args):
            rec, url = make_stream(args.run, serve=args.serve, bind=args.bind,
                                   connect=args.viewer, spawn=args.spawn, save=args.out)
            sinks.append(RerunSink(rec, args.run))
        if args.foxglove is not None:
            from vgai_world.recording.foxglove_live import FoxgloveSink, start_server

            ctx, fox = start_server(args.run, args.foxglove, args.bind)
            sinks.append(FoxgloveSink(ctx, args.run))
    except (ValueError, RuntimeError) as e:
        raise ConfigError(str(e)) from None
    try:
        session = open_session(ep)
    except ConnectionError as e:
        if fox is not None:
            fox.stop()
        raise ConfigError(str(e)) from None
    stopped = threading.Event()
    with session, LiveViewer(session, args.run, sinks, images=args.images) as viewer:
        def _stop(signum: int, _frame: object) -> None:
            log.info("live view: %s, stopping", signal.Signals(signum).name)
            stopped.set()
            viewer.stop()

        old = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
        if url is not None:
            print(f"live view of run {args.run}: rerun {url}", file=sys.stderr, flush=True)
        if fox is not None:
            host = "127.0.0.1" if args.bind in ("0.0.0.0", "::") else args.bind
            print(f"live view of run {args.run}: Foxglove ws://{host}:{fox.port} (open "
                  f"connection > Foxglove WebSocket)", file=sys.stderr, flush=True)
        if args.ready_file is not None:
            args.ready_file.parent.mkdir(parents=True, exist_ok=True)
            args.ready_file.write_text(f"{args.run}\n")
        try:
            reason = viewer.serve(linger=args.linger, timeout=args.timeout)
            if reason == "run ended":
                hold(args.exit_delay, stopped)  # a --serve server keeps serving meanwhile
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            if args.ready_file is not None:
                args.ready_file.unlink(missing_ok=True)
    if rec is not None:
        rec.flush()
        rec.disconnect()
    if fox is not None:
        fox.stop()
    print(f"live view of run {args.run}: {len(viewer.steps)} steps ({reason})")
    return 0
