"""Harness of the runtime and robust tests (fixtures re-exported by tests/conftest.py): a router,
world and agents as real processes.

``swarm`` (a fixture) opens a Zenoh router session in the test process on a free loopback port;
``swarm.start(...)`` launches ``vgai world`` and ``vgai agent`` processes that connect to it as
clients, and ``handle.wait()`` returns the world's files. The test process can watch any key and
inject messages through ``swarm.session``. Every process started is terminated (then killed) at
teardown, pass or fail, so no test leaves an orphan; a process that lost its world also exits by
itself (``vgai agent`` stops when the world's liveliness token goes away).

``RouterSwarm(tmp, secure)`` (fixtures ``acl_swarm`` and ``open_swarm``) is what ``vgai swarm``
runs: ``start`` writes the run's credentials (``vgai secure init``), starts ``vgai router`` as a
process (with ``--acl`` when secure) and gives the world and every host its own credentials;
``swarm.session`` is then a client with the recorder's (an observer: it may watch everything
and put nothing) and ``swarm.client(name)`` opens a session as any principal (None: none).
With ``tls`` (fixture ``tls_swarm``) the files are ``vgai secure init --tls``'s and every link
is ``tls/``.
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
from vgai_world.core.trajectory import Trajectory
from vgai_world.runtime.processes import stop_all
from vgai_world.runtime.run_files import load_links
from vgai_world.runtime.security import RunSecrets, host_user, run_principals, write_run_secrets
from vgai_world.runtime.transport import Endpoints, free_port, open_session

ROOT = Path(__file__).resolve().parents[1]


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

    def _prepare(self, run: str, hosts: list) -> None:
        """Before a run's processes start (RouterSwarm: its router and credentials)."""

    def _credentials(self, name: str) -> list[str]:
        """The flags giving principal ``name`` its credentials (none here)."""
        return []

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
              checkpoint: Path | None = None, agents: bool = True,
              agent_args: tuple[str, ...] = (), **runtime: object) -> RunHandle:
        """World + agent hosts of one run (``hosts``: agent ids per process, default one
        process per agent; "auto": one agent that claims its id and asks the world for the
        config). ``runtime`` are RuntimeConfig fields; FlockConfig extras go in
        ``runtime['flock']`` as a dict; ``agent_args``: extra ``vgai agent`` flags."""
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
        hosts = hosts if hosts is not None else [[i] for i in range(n)]
        self._prepare(run, hosts)
        world = self._spawn(["world", "--run", run, "--config", str(out / "config.json"),
                             *self._world_endpoint(), "--controller", controller, *ckpt,
                             "--out", str(out), *rt_argv], out / "world.log")
        handle = RunHandle(run, cfg, out, world)
        self._world_started(handle)
        if agents:
            self.start_hosts(handle, hosts, controller, checkpoint, agent_args)
        return handle

    def start_hosts(self, handle: RunHandle, hosts: list[list[int] | str],
                    controller: str = "local", checkpoint: Path | None = None,
                    agent_args: tuple[str, ...] = ()) -> None:
        """Agent-host processes for ``handle``'s run (``start`` with ``agents=False`` first)."""
        out, run = handle.out, handle.run
        first = len({id(p) for p in handle.agents.values()})
        for k, ids in enumerate(hosts, start=first):
            # "auto": a compose-style replica: id and config both come from the world
            which = (["--id", "auto", "--config", "world"] if ids == "auto" else
                     ["--ids", ",".join(map(str, ids)), "--config", str(out / "config.json")])
            argv = ["agent", "--run", run, *which, "--connect", self.endpoint,
                    "--controller", controller, "--world-timeout", "30",
                    *([] if ids == "auto" else self._credentials(host_user(ids)))]
            if checkpoint is not None:
                argv += ["--checkpoint", str(checkpoint)]
            argv += list(agent_args)
            p = self._spawn(argv, out / f"agents{k}.log")
            handle.agents.update({i: p for i in ([-1 - k] if ids == "auto" else ids)})

    def _world_endpoint(self) -> list[str]:
        """How the world joins: a client of this router."""
        return ["--connect", self.endpoint, *self._credentials("world")]

    def _world_started(self, handle: RunHandle) -> None:
        """After the world process started, before any host."""

    def close(self) -> None:
        stop_all(self.procs)
        self.session.close()


class RouterSwarm(Swarm):
    """A ``vgai router`` process, with the run's access control when ``secure`` (module
    docstring); ``world_router``: no such process, the world's own session is the router (with
    ``--acl`` when secure: ``vgai swarm``'s topology), clients connect once the world is up.
    One run per instance."""

    def __init__(self, tmp: Path, secure: bool, world_router: bool = False,
                 tls: bool = False) -> None:
        self.tmp, self.secure, self.world_router, self.tls = tmp, secure, world_router, tls
        self.endpoint = f"{'tls' if tls else 'tcp'}/127.0.0.1:{free_port()}"
        self.procs = []
        self.session = None  # type: ignore[assignment]
        self.secrets: RunSecrets | None = None
        self.router: subprocess.Popen | None = None
        self._sessions: list = []
        self._prepared: str | None = None

    def prepare(self, run: str, hosts: list) -> None:
        """Credentials (one principal per host in ``hosts``) and router for ``run``
        (``start`` calls it; call it first to connect clients, e.g. as a host that runs in the
        test process, before the run's processes start)."""
        self._prepare(run, hosts)

    def _prepare(self, run: str, hosts: list) -> None:
        if self._prepared is not None:
            if self._prepared != run:
                raise AssertionError("RouterSwarm runs one run; use another fixture")
            return  # prepared (for all its hosts) before the run's processes start
        self._prepared = run
        # hosts 'auto' claim their ids: open runs only (access control binds a host to its
        # ids when its credentials are made, issue 32)
        assert "auto" not in hosts, "hosts 'auto' have no credentials of their own to give"
        principals = run_principals([list(h) for h in hosts])
        if self.tls:
            from vgai_world.runtime.tls import write_tls_secrets

            self.secrets = write_tls_secrets(self.tmp / "secrets", run, principals)
        else:
            self.secrets = write_run_secrets(self.tmp / "secrets", run, principals)
        if self.world_router:
            return
        ready = self.tmp / "router.ready"
        self.router = self._spawn(["router", "--listen", self.endpoint, "--ready-file",
                                   str(ready), *self._acl()], self.tmp / "router.log")
        wait_for(ready.exists, "router listening", self.router)
        self.session = self.client("recorder")

    def _acl(self) -> list[str]:
        assert self.secrets is not None
        return ["--acl", str(self.secrets.router_config)] if self.secure else []

    def _world_endpoint(self) -> list[str]:
        if self.world_router:
            return ["--listen", self.endpoint, *self._acl()]
        return super()._world_endpoint()

    def _world_started(self, handle: RunHandle) -> None:
        if self.world_router and self.session is None:
            self.session = self.client("recorder", connect_timeout=60)  # once it listens

    def _credentials(self, name: str) -> list[str]:
        if not self.secure:
            return []
        assert self.secrets is not None
        return ["--credentials", str(self.secrets.credentials[name])]

    def client(self, name: str | None, connect_timeout: float = 10.0):
        """A client session as principal ``name`` (None: without credentials); closed at
        teardown."""
        creds = None
        if self.secure and name is not None:
            assert self.secrets is not None
            creds = self.secrets.credentials[name]
        s = open_session(Endpoints(mode="client", connect=[self.endpoint], credentials=creds,
                                   connect_timeout=connect_timeout))
        self._sessions.append(s)
        return s

    def close(self) -> None:
        stop_all([p for p in self.procs if p is not self.router])
        for s in self._sessions:
            s.close()
        if self.router is not None:
            stop_all([self.router])


def wait_for(cond, what: str, proc: subprocess.Popen | None = None, timeout: float = 60.0
             ) -> None:
    """Poll ``cond()`` until true; AssertionError if ``proc`` exits first or time runs out."""
    import time

    t_end = time.monotonic() + timeout
    while not cond():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"{what}: the process exited with {proc.returncode}")
        if time.monotonic() > t_end:
            raise AssertionError(f"not {what} within {timeout} s")
        time.sleep(0.05)  # poll the condition until its deadline


def _tail(path: Path, n: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return f"(no {path})"


def _fixture(s: Swarm):
    try:
        yield s
    finally:
        s.close()
        leftovers = [p.pid for p in s.procs if p.poll() is None]
        assert not leftovers, f"processes still running after teardown: {leftovers}"


@pytest.fixture
def swarm(tmp_path: Path):
    yield from _fixture(Swarm(tmp_path))


@pytest.fixture
def acl_swarm(tmp_path: Path):
    """A router process with the run's access control; every process has its credentials."""
    yield from _fixture(RouterSwarm(tmp_path, secure=True))


@pytest.fixture
def world_acl_swarm(tmp_path: Path):
    """``vgai swarm``'s topology: the world is the router, with the run's access control."""
    yield from _fixture(RouterSwarm(tmp_path, secure=True, world_router=True))


@pytest.fixture
def tls_swarm(tmp_path: Path):
    """A router process over TLS with mutual authentication (``vgai secure init --tls``)."""
    yield from _fixture(RouterSwarm(tmp_path, secure=True, tls=True))


@pytest.fixture
def open_swarm(tmp_path: Path):
    """The same topology without access control (what ``vgai swarm --no-secure`` protects)."""
    yield from _fixture(RouterSwarm(tmp_path, secure=False))
