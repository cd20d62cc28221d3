"""Harness for the runtime tests: a router in this process, world and agents as real processes.

``swarm`` (a fixture) opens a Zenoh router session in the test process on a free loopback port;
``swarm.start(...)`` launches ``vgai world`` and ``vgai agent`` processes that connect to it as
clients, and ``handle.wait()`` returns the world's files. The test process can watch any key and
inject messages through ``swarm.session``. Every process started is terminated (then killed) at
teardown, pass or fail, so no test leaves an orphan; a process that lost its world also exits by
itself (``vgai agent`` stops when the world's liveliness token goes away).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from vgai_world.core.config import FlockConfig
from vgai_world.core.rollout import Trajectory
from vgai_world.runtime.processes import stop_all
from vgai_world.runtime.run_files import load_links
from vgai_world.runtime.transport import Endpoints, free_port, open_session

ROOT = Path(__file__).resolve().parents[2]


@dataclass
class RunHandle:
    run: str
    cfg: FlockConfig
    out: Path
    world: subprocess.Popen
    agents: dict[int, subprocess.Popen] = field(default_factory=dict)
    """agent id -> the process hosting it."""

    def wait(self, timeout: float = 60.0, expect_rc: int = 0) -> RunResult:
        try:
            rc = self.world.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"world of {self.run} still running after {timeout} s:\n"
                                 f"{_tail(self.out / 'world.log')}") from None
        assert rc == expect_rc, f"world exited {rc}:\n{_tail(self.out / 'world.log')}"
        if rc != 0:
            return None  # type: ignore[return-value]
        for p in set(self.agents.values()):
            p.wait(timeout=15)
        return RunResult.load(self.out)


@dataclass
class RunResult:
    traj: Trajectory
    status: np.ndarray
    fallback: np.ndarray
    summary: dict

    @property
    def counters(self) -> dict[str, int]:
        return self.summary["counters"]

    @classmethod
    def load(cls, out: Path) -> RunResult:
        traj, _ = Trajectory.load(out / "trajectory.npz")
        links = load_links(out / "links.npz")  # either links.npz format
        status, fallback = links["status"], links["fallback"]
        return cls(traj, status, fallback, json.loads((out / "summary.json").read_text()))


class Swarm:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.session = open_session(Endpoints(mode="router", listen=[self.endpoint]))
        self.procs: list[subprocess.Popen] = []

    def _spawn(self, argv: list[str], log: Path) -> subprocess.Popen:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        with open(log, "wb") as f:
            p = subprocess.Popen([sys.executable, "-m", "vgai", *argv], cwd=ROOT,
                                 stdout=f, stderr=subprocess.STDOUT, env=env,
                                 start_new_session=True)
        self.procs.append(p)
        return p

    def start(self, run: str = "t", n: int = 4, steps: int = 20, seed: int = 0,
              hosts: list[list[int] | str] | None = None, controller: str = "local",
              checkpoint: Path | None = None, agents: bool = True, **runtime: object
              ) -> RunHandle:
        """World + agent hosts of one run (``hosts``: agent ids per process, default one
        process per agent; "auto": one agent that claims its id and asks the world for the
        config). ``runtime`` are RuntimeConfig fields; FlockConfig extras go in
        ``runtime['flock']`` as a dict."""
        flock = dict(runtime.pop("flock", {}))  # type: ignore[arg-type]
        cfg = FlockConfig(n=n, steps=steps, seed=seed, **flock)
        out = self.tmp / run
        out.mkdir(parents=True)
        (out / "config.json").write_text(json.dumps(cfg.to_dict()))
        rt = {"deadline": 5.0, "wait_timeout": 30.0, **runtime}
        rt_argv = [a for k, v in rt.items()
                   for a in (f"--{k.replace('_', '-')}", str(v).lower() if isinstance(v, bool)
                             else str(v))]
        ckpt = ["--checkpoint", str(checkpoint)] if checkpoint is not None else []
        world = self._spawn(["world", "--run", run, "--config", str(out / "config.json"),
                             "--connect", self.endpoint, "--controller", controller, *ckpt,
                             "--out", str(out), *rt_argv], out / "world.log")
        handle = RunHandle(run, cfg, out, world)
        if agents:
            for k, ids in enumerate(hosts if hosts is not None else [[i] for i in range(n)]):
                # "auto": a compose-style replica: id and config both come from the world
                which = (["--id", "auto", "--config", "world"] if ids == "auto" else
                         ["--ids", ",".join(map(str, ids)), "--config", str(out / "config.json")])
                argv = ["agent", "--run", run, *which, "--connect", self.endpoint,
                        "--controller", controller, "--world-timeout", "30"]
                if checkpoint is not None:
                    argv += ["--checkpoint", str(checkpoint)]
                p = self._spawn(argv, out / f"agents{k}.log")
                handle.agents.update({i: p for i in ([-1 - k] if ids == "auto" else ids)})
        return handle

    def close(self) -> None:
        stop_all(self.procs)
        self.session.close()


def _tail(path: Path, n: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return f"(no {path})"


@pytest.fixture
def swarm(tmp_path: Path):
    s = Swarm(tmp_path)
    try:
        yield s
    finally:
        s.close()
        leftovers = [p.pid for p in s.procs if p.poll() is None]
        assert not leftovers, f"processes still running after teardown: {leftovers}"
