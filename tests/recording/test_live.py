"""The live view: a subscriber process streams a running swarm to Rerun (served over gRPC on a
loopback port, or pushed to a viewer), read back by rerun's own CLI saving the stream to an .rrd,
whose entities and steps are checked; without a display, --spawn fails with exit 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from recording_harness import vgai

from vgai_world.core.config import FlockConfig
from vgai_world.recording.live import rerun_binary
from vgai_world.runtime.transport import free_port

RERUN = rerun_binary()
"""The native viewer/CLI binary of rerun-sdk, started directly: the ``rerun`` console script is
a Python wrapper around it, and signalling the wrapper left the binary behind (running after a
SIGTERM, ``<defunct>`` after a SIGINT)."""
LIVE_ENTITIES = {"/swarm/agents", "/swarm/trails", "/swarm/velocity", "/swarm/links/delivered",
                 "/world3d/agents", "/world3d/velocity", "/world3d/links/delivered",
                 "/metrics/cost", "/metrics/spread", "/counters/delivered", "/summary"}
pytestmark = pytest.mark.skipif(RERUN is None, reason="the rerun binary of rerun-sdk is missing")


def _group_alive(pgid: int) -> bool:
    """Whether any process (a zombie included) is left in process group ``pgid``."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture
def rerun_cli():
    """Starts ``rerun`` CLI processes (no display: they only receive and save), each in a
    session of its own; at teardown stops those still running and checks that nothing of any
    of them is left: not the process, nor anything it started."""
    procs: list[subprocess.Popen] = []
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}

    def start(argv: list[str], log: Path) -> subprocess.Popen:
        # a suite started in the background by a shell without job control (`pytest &`) ignores
        # SIGINT, and SIG_IGN survives exec: the viewer would ignore the test's Ctrl-C. A
        # Python handler in this process is reset to the default in the child.
        ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        if ignored:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            with open(log, "wb") as f:
                p = subprocess.Popen([RERUN, *argv], stdout=f, stderr=subprocess.STDOUT,
                                     env=env, start_new_session=True)
        finally:
            if ignored:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
        procs.append(p)
        return p

    yield start
    for p in procs:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    left = [p.args for p in procs if _group_alive(p.pid)]
    for p in procs:
        if _group_alive(p.pid):
            os.killpg(p.pid, signal.SIGKILL)
    assert not left, f"rerun processes left after the test: {left}"


def _steps_and_entities(rrd: Path) -> tuple[set[str], set[int]]:
    from rerun.chunk import RrdReader

    chunks = list(RrdReader(rrd).stream())
    steps = set()
    for c in chunks:
        if c.entity_path == "/swarm/agents":
            steps |= set(c.to_record_batch().column("step").to_pylist())
    return {c.entity_path for c in chunks}, steps


def _wait_file(path: Path, proc: subprocess.Popen, timeout: float = 60) -> None:
    t_end = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, f"exited with {proc.returncode} before it was ready"
        assert time.monotonic() < t_end, f"{path} did not appear within {timeout} s"
        time.sleep(0.05)  # poll the ready file until its deadline


def test_live_view_serves_every_step_to_a_connected_client(topology, rerun_cli, tmp_path):
    n, steps, run = 4, 10, "lv"
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps(FlockConfig(n=n, steps=steps, seed=4).to_dict()))
    port = free_port()
    ready = tmp_path / "viz.ready"
    viz = topology.spawn(["viz", "--live", "--run", run, "--connect", topology.endpoint,
                          "--serve", str(port), "--ready-file", str(ready), "--timeout", "120"],
                         tmp_path / "viz.log")
    _wait_file(ready, viz)
    topology.wait_token(f"vgai/@v1/{run}/viewer/alive")
    out = tmp_path / "client.rrd"
    client = rerun_cli(["--save", str(out), "--bind", "127.0.0.1", "--port", str(free_port()),
                        f"rerun+http://127.0.0.1:{port}/proxy"], tmp_path / "client.log")
    world = topology.spawn(["world", "--run", run, "--config", str(cfg), "--connect",
                            topology.endpoint, "--controller", "local"], tmp_path / "world.log")
    topology.spawn(["agent", "--run", run, "--ids", f"0:{n}", "--config", str(cfg), "--connect",
                    topology.endpoint, "--controller", "local"], tmp_path / "agents.log")
    assert world.wait(timeout=120) == 0, (tmp_path / "world.log").read_text()[-2000:]
    assert viz.wait(timeout=60) == 0, (tmp_path / "viz.log").read_text()[-2000:]
    assert f"{steps} steps (run ended)" in (tmp_path / "viz.log").read_text()
    assert client.wait(timeout=30) == 0  # the stream ends with the server: it saves and exits
    entities, logged = _steps_and_entities(out)
    assert LIVE_ENTITIES <= entities, LIVE_ENTITIES - entities
    assert logged == set(range(steps))


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # `rerun --save` stopped by SIGINT
def test_swarm_viz_streams_to_a_viewer_url(rerun_cli, tmp_path):
    port = free_port()
    out = tmp_path / "viewer.rrd"
    log = tmp_path / "viewer.log"
    viewer = rerun_cli(["--save", str(out), "--bind", "127.0.0.1", "--port", str(port)], log)
    t_end = time.monotonic() + 30
    while "Listening for gRPC connections" not in log.read_text(errors="replace"):
        assert viewer.poll() is None, log.read_text()
        assert time.monotonic() < t_end, f"rerun did not listen within 30 s: {log.read_text()}"
        time.sleep(0.05)  # poll its log until it listens
    r = vgai("swarm", "--n", "4", "--steps", "10", "--controller", "local", "--run", "sv",
             "--viz", f"rerun+http://127.0.0.1:{port}/proxy", cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "live view of run sv: 10 steps (run ended)" in r.stderr, r.stderr[-2000:]
    viewer.send_signal(signal.SIGINT)  # a listening `rerun --save` runs until Ctrl-C
    assert viewer.wait(timeout=30) == -signal.SIGINT  # the binary itself: no wrapper between
    entities, logged = _steps_and_entities(out)
    assert LIVE_ENTITIES <= entities and logged == set(range(10))


def test_spawn_without_a_display_is_a_one_line_error(recorded, tmp_path):
    env_cmd = ["viz", str(recorded.mcap), "--out", str(tmp_path / "r.rrd"), "--spawn"]
    saved = {k: os.environ.pop(k) for k in ("DISPLAY", "WAYLAND_DISPLAY") if k in os.environ}
    try:
        r = vgai(*env_cmd)
        s = vgai("swarm", "--n", "4", "--steps", "2", "--controller", "local", "--viz",
                 cwd=tmp_path)
    finally:
        os.environ.update(saved)
    assert r.returncode == 2 and (tmp_path / "r.rrd").is_file(), r.stderr
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("vgai viz:")]
    assert len(err) == 1 and "no display" in err[0]
    assert s.returncode == 2 and "no display" in s.stderr and "--viz serve:PORT" in s.stderr
