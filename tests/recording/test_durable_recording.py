"""A recorder on a full disk, or killed with SIGKILL, leaves a file stock MCAP readers open
(issue 32); ``vgai recover`` rewrites a cut file into a complete one.

The disk is a real tmpfs mount (skipped where mounting is not permitted); the recorder, the
world and the agents are real processes over Zenoh (the ``swarm`` fixture: a router session in
this process, peers on explicit loopback endpoints, no scouting).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import SeekingReader, make_reader

from vgai_world.recording.reader import read_recording

ROOT = Path(__file__).resolve().parents[2]


def vgai(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def small_disk(tmp_path):
    """A 192 KiB tmpfs file system, unmounted afterwards."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=192k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode})")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def stock_messages(path: Path) -> list:
    """Every message, read by the mcap package's own reader (what any MCAP tool does)."""
    with open(path, "rb") as f:
        return [(ch.topic, m) for _, ch, m in make_reader(f).iter_messages()]


def state_steps(msgs: list) -> list[int]:
    return [json.loads(m.data)["t"] for topic, m in msgs if topic.endswith("/world/state")]


def has_summary(path: Path) -> bool:
    with open(path, "rb") as f:
        return SeekingReader(f).get_summary() is not None


def test_recorder_on_a_full_disk_stops_with_one_line_and_a_readable_file(swarm, small_disk,
                                                                         tmp_path):
    mcap = small_disk / "run.mcap"
    log = tmp_path / "rec.log"
    rec = swarm._spawn(["record", "--run", "df", "--connect", swarm.endpoint, "--out",
                        str(mcap), "--chunk-size", "4096", "--flush-every", "0.05"], log)
    h = swarm.start(run="df", n=3, steps=3000, hosts=[[0, 1, 2]], wait_recorder=True)
    assert rec.wait(timeout=180) == 1, log.read_text()[-3000:]
    text = log.read_text()
    errors = [ln for ln in text.splitlines() if " ERROR " in ln]
    assert len(errors) == 1 and "Traceback" not in text, text[-3000:]
    m = re.search(r"disk full after step (\d+); the file holds steps 0\.\.(\d+)", errors[0])
    assert m, errors[0]
    at, last = int(m[1]), int(m[2])
    assert 0 < last <= at < 3000, errors[0]
    h.wait(timeout=180)  # the run goes on without its recorder and ends normally
    msgs = stock_messages(mcap)  # no exception: a valid file, without a summary
    assert state_steps(msgs) == list(range(last + 1))
    rec_info, ours = read_recording(mcap)
    assert not rec_info.truncated and len(ours) == len(msgs)
    # the repair adds the summary: indexed reads, the same messages
    fixed = tmp_path / "fixed.mcap"
    out = vgai("recover", str(mcap), "--out", str(fixed))
    assert out.returncode == 0, out.stderr
    assert has_summary(fixed) and len(stock_messages(fixed)) == len(msgs)


def test_record_refuses_a_full_disk_before_the_run(small_disk):
    (small_disk / "filler").write_bytes(b"\0" * (150 << 10))
    out = vgai("record", "--run", "r", "--out", str(small_disk / "run.mcap"), "--connect",
               "tcp/127.0.0.1:1")
    lines = out.stderr.splitlines()
    assert out.returncode == 2 and len(lines) == 1 and "MiB free" in lines[0], out.stderr
    assert not (small_disk / "run.mcap").exists()


def test_sigkilled_recorder_leaves_a_stock_readable_file(swarm, tmp_path):
    from swarm_harness import wait_for

    mcap = tmp_path / "run.mcap"
    rec = swarm._spawn(["record", "--run", "sk", "--connect", swarm.endpoint, "--out",
                        str(mcap), "--flush-every", "0.05"], tmp_path / "rec.log")
    swarm.start(run="sk", n=3, steps=100000, hosts=[[0, 1, 2]], wait_recorder=True)

    def committed_steps() -> int:
        try:  # the file is being written: a read may meet a commit in progress
            return len(state_steps(stock_messages(mcap)))
        except Exception:  # noqa: BLE001
            return 0
    wait_for(lambda: committed_steps() >= 20, "20 steps on disk", rec, timeout=120)
    os.kill(rec.pid, signal.SIGKILL)
    assert rec.wait(timeout=30) == -signal.SIGKILL
    msgs = stock_messages(mcap)
    steps = state_steps(msgs)
    assert len(steps) >= 20 and steps == list(range(len(steps)))
    rec_info, ours = read_recording(mcap)
    assert not rec_info.truncated and len(ours) == len(msgs)


def test_recover_rewrites_a_cut_file_for_stock_readers(tmp_path):
    import numpy as np

    from vgai_world.recording.writer import RunWriter
    from vgai_world.runtime import protocol as P

    src = tmp_path / "run.mcap"
    with RunWriter(src, "cut", 0.01, chunk_size=2048) as w:
        for t in range(60):
            w.write(P.world_key("cut", "state"),
                    P.encode_state(t, np.full((4, 2), t, float), np.zeros((4, 2)),
                                   np.zeros((4, 2)), np.zeros(4, np.uint8), float(t)),
                    1_000_000_000 + t)
    data = src.read_bytes()
    for cut in (len(data) // 3, len(data) // 2 + 7, len(data) - 5):
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(data[:cut])
        with pytest.raises(Exception):  # noqa: B017 - what stock readers do with a cut file
            stock_messages(bad)
        _, kept = read_recording(bad)
        out = vgai("recover", str(bad))
        assert out.returncode == 0 and "cut or damaged" in out.stdout, out.stderr
        assert has_summary(bad) and len(stock_messages(bad)) == len(kept) > 0
        originals = [p for p in tmp_path.iterdir() if p.name.startswith(f"cut{cut}.")
                     and p != bad]
        assert len(originals) == 1 and originals[0].read_bytes() == data[:cut]
