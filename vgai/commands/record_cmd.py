"""Record every message of a distributed run to MCAP (docs/RECORDING.md).

    vgai record --run r1 --connect tcp/127.0.0.1:7447 --out recordings/r1/run.mcap
    vgai record --run r1 --connect tcp/router:7447 --config runs/r1/config.json

Subscribes to vgai/@v1/<run>/** and writes one MCAP channel per key (JSON + JSON Schema, camera
strips as foxglove.RawImage, zstd chunks) plus Foxglove-native channels of the swarm (/tf,
/swarm/drones, /swarm/links, ...). It stops after the world's end message (or on
SIGTERM / SIGINT / --timeout), always finishing the file before it drops its liveliness token
(a world run with --wait-recorder waits for that), and prints what it received against
what the world reports sending. Exit status 1 if anything the world reports is missing.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path

from vgai.cli_config import non_negative_float, positive_float
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.constants import T_S
from vgai_world.runtime.paths import check_out_file
from vgai_world.runtime.processes import EXIT_DELAY_HELP, hold
from vgai_world.runtime.protocol import ProtocolError, check_run
from vgai_world.runtime.transport import add_endpoint_args, endpoints_from_args, open_session

log = logging.getLogger(__name__)

MIN_CHUNK = 1024


def chunk_bytes(text: str) -> int:
    """argparse type: a chunk size in bytes, at least ``MIN_CHUNK``."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give a number of bytes, e.g. 1048576"
                                         ) from None
    if v < MIN_CHUNK:
        raise argparse.ArgumentTypeError(f"{text!r}: use at least {MIN_CHUNK} bytes")
    return v


def check_room(out: Path, chunk_size: int) -> None:
    """ConfigError when the file system of ``out`` has no room for two chunks: a recorder
    started there would stop at its first step (docs/RECORDING.md, "Nothing lost")."""
    import shutil

    base = out.absolute().parent
    while not base.exists() and base != base.parent:
        base = base.parent
    free = shutil.disk_usage(base).free
    if free < 2 * chunk_size:
        raise ConfigError(f"--out {out}: only {free / 2**20:.2f} MiB free on its file system "
                          f"({base}), less than two --chunk-size chunks "
                          f"({2 * chunk_size / 2**20:.2f} MiB); free some space or record to "
                          f"another disk")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--run", required=True, help="run id to record (the world's --run)")
    p.add_argument("--out", type=Path, default=None,
                   help="MCAP file to write (default recordings/<run>/run.mcap)")
    p.add_argument("--config", default=None, metavar="JSON",
                   help="the run's resolved FlockConfig (a JSON file or string); the world's "
                        "published config is used when this is not given")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd",
                   help="chunk compression (default zstd)")
    p.add_argument("--chunk-size", type=chunk_bytes, default=1 << 20,
                   help="bytes per MCAP chunk before compression (default 1 MiB)")
    p.add_argument("--flush-every", type=positive_float, default=0.5,
                   help="seconds between chunk flushes, i.e. the most a crash can lose")
    p.add_argument("--linger", type=non_negative_float, default=0.5,
                   help="quiet seconds to wait after the world's end message (default 0.5)")
    p.add_argument("--timeout", type=positive_float, default=None,
                   help="stop after this many seconds even if the run has not ended")
    p.add_argument("--ready-file", type=Path, default=None,
                   help="create this file once subscribed (a compose healthcheck waits on it); "
                        "removed when the recorder stops")
    p.add_argument("--log-time", choices=("wall", "sim"), default="wall",
                   help="MCAP log_time clock: wall = the run's start + t x T_s, so players show "
                        "the run in real time (default); sim = t x T_s from 0 (starts in 1970)")
    p.add_argument("--foxglove", action=argparse.BooleanOptionalAction, default=True,
                   help="also write the Foxglove-native channels (/tf, /swarm/...)")
    p.add_argument("--camera-views", action=argparse.BooleanOptionalAction, default=True,
                   help="with --foxglove: also each camera view as its own image "
                        "(/agent_<i>/<camera>/image, what Foxglove's 3-D panel shows on the "
                        "frusta); --no-camera-views saves their bytes (a vision recording is "
                        "~1.7x larger with them)")
    p.add_argument("--json", action=argparse.BooleanOptionalAction, default=False,
                   help="print the report as JSON on stdout")
    p.add_argument("--exit-delay", type=float, default=0.0, metavar="SECONDS",
                   help=EXIT_DELAY_HELP)
    add_endpoint_args(p, default_mode="client")


def _config(spec: str | None) -> dict | None:
    if spec is None:
        return None
    try:
        text = Path(spec).read_text() if not spec.lstrip().startswith("{") else spec
        data = json.loads(text)
    except (OSError, json.JSONDecodeError) as e:
        raise ConfigError(f"--config {spec}: cannot read it as JSON ({e})") from None
    flock = data.get("flock", data)
    FlockConfig.from_dict(flock)  # validate: unknown keys and bad values are errors
    return data


def run(args: argparse.Namespace) -> int:
    from vgai_world.recording.recorder import Recorder
    from vgai_world.recording.writer import RunWriter

    try:
        check_run(args.run)
    except ProtocolError as e:
        raise ConfigError(f"--run: {e}") from None
    cfg = _config(args.config)
    out = args.out or Path("recordings") / args.run / "run.mcap"
    if not args.listen and not args.connect:
        args.connect = ["tcp/127.0.0.1:7447"]
    try:
        ep = endpoints_from_args(args, default_mode="client")
    except ValueError as e:
        raise ConfigError(str(e)) from None
    ts = float((cfg or {}).get("flock", cfg or {}).get("ts", T_S))
    check_out_file(out, "--out")
    check_room(out, args.chunk_size)
    try:
        writer = RunWriter(out, args.run, ts, chunk_size=args.chunk_size,
                           compression=args.compression, flush_every_s=args.flush_every,
                           log_time=args.log_time, foxglove=args.foxglove,
                           camera_views=args.camera_views)
    except OSError as e:
        raise ConfigError(f"--out {out}: cannot create the recording ({e.strerror}); choose a "
                          f"writable path") from None
    stop = threading.Event()
    rec: Recorder | None = None

    def _stop(signum: int, _frame: object) -> None:
        if not stop.is_set():
            log.info("recorder: %s, finishing %s", signal.Signals(signum).name, out)
        stop.set()
        if rec is not None:
            rec.stop()

    # Installed for the whole run: a stop signal while the file is being finished is noted, not
    # fatal, and ends --exit-delay's wait.
    old = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        with writer:
            try:
                session = open_session(ep)
            except ConnectionError as e:
                raise ConfigError(str(e)) from None
            with session, Recorder(session, args.run, writer, cfg) as rec:
                if stop.is_set():  # a stop signal came while connecting
                    rec.stop()
                print(f"recording run {args.run} to {out}", file=sys.stderr, flush=True)
                if args.ready_file is not None:
                    args.ready_file.parent.mkdir(parents=True, exist_ok=True)
                    args.ready_file.write_text(f"{args.run}\n")
                try:
                    reason = rec.serve(linger=args.linger, timeout=args.timeout)
                finally:
                    if args.ready_file is not None:
                        args.ready_file.unlink(missing_ok=True)
                rep = rec.finish()
                writer.close()  # the file is complete before the liveliness token goes
        _report(args, out, reason, rep)
        hold(args.exit_delay, stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    missing = any(rep["received"].get(k, 0) < v for k, v in rep["expected"].items())
    return 1 if missing or reason == "disk full" else 0


def _report(args: argparse.Namespace, out: Path, reason: str, rep: dict) -> None:
    from vgai_world.recording.recorder import format_report

    log.info("recorder stopped: %s", reason)
    if args.json:
        print(json.dumps(dict(rep, out=str(out), reason=reason), indent=1))
    else:
        print(f"recorded {out} ({reason})")
        print(format_report(rep), flush=True)
