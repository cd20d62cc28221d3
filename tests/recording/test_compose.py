"""docker-compose.yml: valid against the Compose specification, every service command a real
``vgai`` subcommand whose arguments parse, and the same topology run without Docker (a Python
router session in place of the eclipse/zenoh image, processes instead of containers)."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import pytest
import yaml
from recording_harness import ROOT

from vgai.cli import COMMANDS, build_parser
from vgai_world.recording import load_run
from vgai_world.runtime.processes import stop_all
from vgai_world.runtime.transport import free_port

_SPECS = [Path(os.environ.get("VGAI_COMPOSE_SPEC", "/nonexistent")),
          ROOT.parent / "shared" / "schemas" / "compose-spec.json",
          ROOT / "shared" / "schemas" / "compose-spec.json",
          Path("/work/shared/schemas/compose-spec.json")]
SPEC = next((p for p in _SPECS if p.is_file()), _SPECS[-1])
"""The Compose specification's JSON Schema from shared/ (beside the clone in CI)."""
_VAR = re.compile(r"\$\{(\w+)(?::-([^}]*))?\}")


def _compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def interpolate(value, env: dict[str, str]):
    """Compose's ${VAR:-default} substitution (the subset the file uses)."""
    if isinstance(value, str):
        return _VAR.sub(lambda m: env.get(m.group(1), m.group(2) or ""), value)
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    return value


def test_compose_file_matches_the_compose_specification():
    if not SPEC.is_file():
        pytest.skip(f"compose-spec.json not found in {[str(p) for p in _SPECS]}")
    doc = _compose()
    jsonschema.Draft7Validator(json.loads(SPEC.read_text())).validate(doc)
    services = doc["services"]
    assert {"router", "world", "recorder", "agent"} <= set(services)
    assert services["router"]["image"].startswith("eclipse/zenoh")
    for name, svc in services.items():
        assert svc.get("init") is True, name
        assert svc.get("stop_grace_period"), name
    for name in ("world", "recorder", "agent"):
        assert "./recordings:/app/recordings" in services[name]["volumes"]
    assert services["agent"]["deploy"]["replicas"]
    assert (ROOT / "Dockerfile").is_file()


def _vgai_services(env: dict[str, str]) -> dict[str, list[str]]:
    out = {}
    for name, svc in interpolate(_compose(), env)["services"].items():
        cmd = svc.get("command")
        if isinstance(cmd, str):
            cmd = shlex.split(cmd)
        if cmd and cmd[0] == "vgai":
            out[name] = cmd[1:]
    return out


def test_every_service_command_is_a_vgai_subcommand_whose_arguments_parse():
    services = _vgai_services({})
    assert set(services) == {"world", "recorder", "agent"}
    for name, argv in services.items():
        assert argv[0] in COMMANDS, f"service {name}: {argv[0]!r} is not a vgai subcommand"
        parser, _ = build_parser(argv[0])
        try:
            parser.parse_args(argv[1:])
        except SystemExit as e:
            pytest.fail(f"service {name}: `vgai {' '.join(argv)}` does not parse ({e})")


@pytest.mark.parametrize("ids", ["auto", "explicit"])
def test_compose_topology_runs_without_docker(tmp_path, ids):
    """router -> recorder (healthy = ready file) -> world -> N agent replicas, as in the file."""
    n, steps, run = 3, 10, "composetest"
    env = {"VGAI_N": str(n), "VGAI_STEPS": str(steps), "VGAI_RUN": run}
    port = free_port()
    services = _vgai_services(env)
    ready = tmp_path / "recorder.ready"

    def local(argv: list[str]) -> list[str]:
        argv = [a.replace("tcp/router:7447", f"tcp/127.0.0.1:{port}")
                 .replace("/tmp/vgai-recorder.ready", str(ready)) for a in argv]
        return argv

    procs: list[subprocess.Popen] = []

    def start(argv: list[str], log: str) -> subprocess.Popen:
        penv = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
        with open(tmp_path / log, "wb") as f:
            p = subprocess.Popen([sys.executable, "-m", "vgai", *argv], cwd=tmp_path,
                                 stdout=f, stderr=subprocess.STDOUT, env=penv,
                                 start_new_session=True)
        procs.append(p)
        return p

    def wait_for(cond, what: str, timeout: float = 60.0) -> None:
        t_end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > t_end:
                raise AssertionError(f"{what} within {timeout} s; logs: " + "\n".join(
                    f"{p.name}: {p.read_text()[-800:]}" for p in tmp_path.glob("*.log")))
            time.sleep(0.05)  # poll the condition until its deadline

    try:
        start(["router", "--listen", f"tcp/127.0.0.1:{port}"], "router.log")
        recorder = start(local(services["recorder"]), "recorder.log")
        wait_for(ready.exists, "recorder healthy (ready file)")
        world = start(local(services["world"]), "world.log")
        for k in range(n):
            argv = local(services["agent"])
            if ids == "explicit":
                argv[argv.index("--id") + 1] = str(k)
            start(argv, f"agent{k}.log")
        assert world.wait(timeout=120) == 0, (tmp_path / "world.log").read_text()[-2000:]
        assert recorder.wait(timeout=60) == 0, (tmp_path / "recorder.log").read_text()[-2000:]
        data = load_run(tmp_path / "recordings" / run / "run.mcap")
        assert data.n == n and len(data.steps) == steps and data.end is not None
        assert all(len(data.actions[t]) == n for t in range(steps))
    finally:
        stop_all(procs)
