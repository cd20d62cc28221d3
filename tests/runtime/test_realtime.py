"""Real-time mode over real processes and real Zenoh: the world steps on a wall clock, late
actions get the fallback with their lateness recorded, and the recording replays exactly."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from vgai_world.recording import codec
from vgai_world.recording.reader import iter_messages
from vgai_world.runtime.protocol import LinkStatus

ROOT = Path(__file__).resolve().parents[2]


def _vgai(*argv: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_realtime_run_records_lateness_and_replays_with_check(tmp_path):
    mcap, out = tmp_path / "rt.mcap", tmp_path / "out"
    # 5 ms ticks: agents fall behind, skip to their newest observation and miss ticks (~70% of
    # agent-steps late here), yet enough frames get through for the delay model to hold some in
    # flight; at 2 ms a loaded machine could miss every tick, leaving none. Whatever the
    # timing, every action they did send must replay exactly
    run = _vgai("swarm", "--n", "4", "--steps", "40", "--seed", "2", "--hosts", "2",
                "--controller", "local",
                "--realtime", "--time-scale", "0.5", "--fallback", "hold", "--json",
                "--record", str(mcap), "--out", str(out),
                "--link-model", "delay.enabled=true,delay.jitter=uniform")
    assert run.returncode == 0, run.stderr[-3000:]
    doc = json.loads(run.stdout)
    c = doc["counters"]
    with np.load(out / "links.npz") as z:
        lateness, fallback = z["lateness"], z["fallback"]
    assert lateness.shape == (40, 4) and c["late"] + c["absent"] == int(fallback.sum())
    assert ((lateness > 0) == fallback).all() and doc["late_fraction"] == (lateness > 0).mean()
    recorded, in_flight = {}, 0
    for m in iter_messages(mcap):
        if m.schema == "vgai.state":
            recorded[m.doc["t"]] = codec.array(m.doc, "lateness")
        elif m.schema == "vgai.link_edges":  # the link models' fates are in the recording
            in_flight += int((codec.link_edges(m.doc)[3] == LinkStatus.IN_FLIGHT).sum())
    assert in_flight == c["in_flight"] > 0
    assert sorted(recorded) == list(range(40))
    assert (np.stack([recorded[t] for t in range(40)]) == lateness).all()
    check = _vgai("replay", str(mcap), "--replace", "world", "--check")
    assert check.returncode == 0, check.stdout + check.stderr[-3000:]
    assert "replay check passed" in check.stdout + check.stderr
    rrd = tmp_path / "rt.rrd"  # vgai viz draws the delayed links in their own colour
    viz = _vgai("viz", str(mcap), "--out", str(rrd))
    assert viz.returncode == 0, viz.stderr[-3000:]
    from rerun.chunk import RrdReader

    entities = {ch.entity_path for ch in RrdReader(rrd).stream()}
    assert {"/swarm/links/in_flight", "/counters/in_flight"} <= entities
