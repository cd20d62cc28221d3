"""Helpers of the recording tests (a uniquely named module, so imports never pick another
directory's conftest): a Zenoh router in the test process; recorder, world and agents as real
``vgai`` processes on free loopback ports, all terminated (then killed) at teardown."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from vgai_world.core.config import FlockConfig
from vgai_world.runtime.processes import stop_all
from vgai_world.runtime.transport import Endpoints, free_port, open_session

ROOT = Path(__file__).resolve().parents[2]


class Topology:
    """Processes of one or more runs around a router session owned by the test."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.session = open_session(Endpoints(mode="router", listen=[self.endpoint]))
        self.procs: list[subprocess.Popen] = []

    def spawn(self, argv: list[str], log: Path, cwd: Path | None = None) -> subprocess.Popen:
        env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
        with open(log, "wb") as f:
            p = subprocess.Popen([sys.executable, "-m", "vgai", *argv],
                                 cwd=cwd or ROOT, stdout=f, stderr=subprocess.STDOUT, env=env,
                                 start_new_session=True)
        self.procs.append(p)
        return p

    def wait_token(self, key: str, timeout: float = 30.0) -> None:
        """Until liveliness token ``key`` is visible at the router (declared after the
        subscribers of its session, so those are routed too)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if any(r.ok is not None for r in self.session.liveliness().get(key, timeout=1.0)):
                return
            time.sleep(0.05)  # poll interval of a condition with a deadline
        raise AssertionError(f"liveliness token {key} did not appear within {timeout} s")

    def close(self) -> None:
        stop_all(self.procs)
        self.session.close()


@dataclass
class RecordedRun:
    run: str
    cfg: FlockConfig
    mcap: Path
    world_out: Path
    recorder_log: str
    recorder_rc: int
    dir: Path


def record_run(topo: Topology, d: Path, run: str = "rec", n: int = 4, steps: int = 15,
               chunk_size: int = 4096, cfg: FlockConfig | None = None) -> RecordedRun:
    """Recorder first (waited for at the router), then world and agents; waits for all.
    ``cfg`` replaces the default FlockConfig(n, steps, seed=1) (e.g. with link models on)."""
    cfg = cfg or FlockConfig(n=n, steps=steps, seed=1)
    n = cfg.n
    cfg_path = d / "config.json"
    cfg_path.write_text(json.dumps(cfg.to_dict()))
    mcap = d / "recordings" / run / "run.mcap"
    rec = topo.spawn(["record", "--run", run, "--connect", topo.endpoint, "--config",
                      str(cfg_path), "--out", str(mcap), "--chunk-size", str(chunk_size),
                      "--timeout", "120"], d / "recorder.log")
    topo.wait_token(f"vgai/@v1/{run}/recorder/alive")
    world = topo.spawn(["world", "--run", run, "--config", str(cfg_path), "--connect",
                        topo.endpoint, "--controller", "local", "--out", str(d / "world"),
                        "--wait-timeout", "60"], d / "world.log")
    agents = topo.spawn(["agent", "--run", run, "--ids", f"0:{n}", "--config", str(cfg_path),
                         "--connect", topo.endpoint, "--controller", "local"], d / "agents.log")
    assert world.wait(timeout=120) == 0, (d / "world.log").read_text()[-3000:]
    agents.wait(timeout=30)
    rc = rec.wait(timeout=60)
    return RecordedRun(run, cfg, mcap, d / "world", (d / "recorder.log").read_text(), rc, d)


def vgai(*argv: str, timeout: float = 180, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run a ``vgai`` command to completion (stdout and stderr captured as text)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=cwd or ROOT,
                          capture_output=True, text=True, timeout=timeout, env=env)
