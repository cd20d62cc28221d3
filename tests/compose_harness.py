"""docker-compose.yml read the way Compose reads it, and its services run as local processes.

``compose_doc(text)`` parses a compose file (the checked-in one by default, or one that ``vgai
compose`` rendered for another N) and ``interpolate`` applies the ``${VAR:-default}``
substitution it uses. ``ComposeRun(tmp, env, text)`` runs its ``vgai`` services without
Docker, as ``docker compose up`` would order them: ``up_to_world()`` starts credentials (healthy:
its ready file), a ``vgai router --acl`` in place of the eclipse/zenoh image with the config the
credentials service wrote, the recorder (healthy: its ready file), optionally the viewer, and
the world; ``start(service)`` then starts any other one, e.g. each agent host. Container paths
and ports become ones under ``tmp`` and on loopback; ``--owner`` and ``--agents-owner`` become
this user (the containers' users, here: one). ``close()`` stops every process it started.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import yaml

from vgai_world.runtime.processes import stop_all
from vgai_world.runtime.transport import free_port

ROOT = Path(__file__).resolve().parents[1]
_VAR = re.compile(r"\$\{(\w+)(?::-([^}]*))?\}")
SECRETS = "/run/vgai-secrets"
"""The credentials volume's mount point in every container."""


def compose_text() -> str:
    return (ROOT / "docker-compose.yml").read_text()


def compose_doc(text: str | None = None) -> dict:
    return yaml.safe_load(compose_text() if text is None else text)


def interpolate(value, env: dict[str, str]):
    """Compose's ${VAR:-default} substitution (the subset the file uses)."""
    if isinstance(value, str):
        return _VAR.sub(lambda m: env.get(m.group(1), m.group(2) or ""), value)
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    return value


def vgai_services(env: dict[str, str], text: str | None = None) -> dict[str, list[str]]:
    """Service name -> its ``vgai`` command's arguments (after ``vgai``), interpolated."""
    out = {}
    for name, svc in interpolate(compose_doc(text), env)["services"].items():
        cmd = svc.get("command")
        if isinstance(cmd, str):
            cmd = shlex.split(cmd)
        if cmd and cmd[0] == "vgai":
            out[name] = cmd[1:]
    return out


def agent_hosts(services: dict) -> list[str]:
    """The agent-host services (``agents-0-2``, ...), in the file's order."""
    return [name for name in services if name.startswith("agents-")]


class ComposeRun:
    """A compose file's ``vgai`` services as local processes (module docstring)."""

    def __init__(self, tmp: Path, env: dict[str, str], text: str | None = None) -> None:
        self.tmp, self.env = tmp, env
        self.port, self.viz_port = free_port(), free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.services = vgai_services(env, text)
        self.secrets = tmp / "secrets"
        self.procs: dict[str, subprocess.Popen] = {}

    def local(self, argv: list[str]) -> list[str]:
        """A service's arguments with container paths and ports made local."""
        argv = [a.replace("tcp/router:7447", self.endpoint)
                 .replace("/tmp/vgai-", f"{self.tmp}/")
                 .replace(SECRETS, str(self.secrets)) for a in argv]
        me = f"{os.getuid()}:{os.getgid()}"  # the container users, here: this one
        for flag in ("--owner", "--agents-owner"):
            if flag in argv:
                argv[argv.index(flag) + 1] = me
        if "--serve" in argv:  # the container's port and address, here on loopback
            argv[argv.index("--serve") + 1] = str(self.viz_port)
            argv[argv.index("--bind") + 1] = "127.0.0.1"
        return argv

    def ready_file(self, service: str) -> Path:
        """Where service's --ready-file lands here."""
        argv = self.local(self.services[service])
        return Path(argv[argv.index("--ready-file") + 1])

    def credentials(self, service: str) -> Path:
        argv = self.local(self.services[service])
        return Path(argv[argv.index("--credentials") + 1])

    def start(self, service: str, argv: list[str] | None = None) -> subprocess.Popen:
        """Start ``service`` (``argv``: its local arguments, default the file's); its log is
        ``tmp/<service>.log``."""
        argv = self.local(self.services[service]) if argv is None else argv
        env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
        with open(self.tmp / f"{service}.log", "wb") as f:
            p = subprocess.Popen([sys.executable, "-m", "vgai", *argv], cwd=self.tmp,
                                 stdout=f, stderr=subprocess.STDOUT, env=env,
                                 start_new_session=True)
        self.procs[service] = p
        return p

    def up_to_world(self, viz: bool = False) -> subprocess.Popen:
        """credentials -> router -> recorder [-> viewer] -> world, each waited for as compose
        does (healthy = ready file); the world's process."""
        self.start("credentials")
        self.wait_for(self.ready_file("credentials").exists, "credentials healthy (ready file)")
        self.start("router", ["router", "--listen", self.endpoint, "--acl",
                              str(self.secrets / "router" / "zenoh.json5")])
        self.start("recorder")
        self.wait_for(self.ready_file("recorder").exists, "recorder healthy (ready file)")
        if viz:
            self.start("viewer")
            self.wait_for(self.ready_file("viewer").exists, "viewer healthy (ready file)")
        return self.start("world")

    def log(self, service: str) -> str:
        return (self.tmp / f"{service}.log").read_text(errors="replace")

    def wait_for(self, cond: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
        t_end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > t_end:
                raise AssertionError(f"{what} within {timeout} s; logs: " + "\n".join(
                    f"{p.name}: {p.read_text()[-800:]}" for p in self.tmp.glob("*.log")))
            time.sleep(0.05)  # poll the condition until its deadline

    def close(self) -> None:
        stop_all(list(self.procs.values()))
