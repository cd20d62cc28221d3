"""docker-compose.yml: valid against the Compose specification, every service command a real
``vgai`` subcommand whose arguments parse (knobs set or not), the same topology run without
Docker (a Python router session in place of the eclipse/zenoh image, processes instead of
containers) ending the way ``--exit-code-from world`` needs, the image's build context and
build arguments; and, where a Docker engine with Compose v2 is reachable, the real thing
(scripts/compose_smoke.sh, marked ``docker``)."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import pytest
import yaml
from recording_harness import ROOT

from vgai.cli import COMMANDS, build_parser
from vgai.cli_config import config_from_args
from vgai_agent.zoo import checkpoint_arg
from vgai_world.core.config import FlockConfig
from vgai_world.recording import load_run
from vgai_world.runtime.processes import stop_all
from vgai_world.runtime.runtime_config import RuntimeConfig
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
    assert interpolate(services["router"]["image"], {}).startswith("eclipse/zenoh:")
    assert interpolate(services["router"]["image"], {"ZENOH_IMAGE": "m/z:1"}) == "m/z:1"
    for name, svc in services.items():
        assert svc.get("init") is True, name
        assert svc.get("stop_grace_period"), name
    for name in ("world", "recorder", "agent"):
        svc = services[name]
        assert "./recordings:/app/recordings" in svc["volumes"]
        assert "./checkpoints:/checkpoints:ro" in svc["volumes"]
        uid, default = ("VGAI_AGENT_UID", "1001") if name == "agent" else ("VGAI_UID", "1000")
        assert interpolate(svc["user"], {}) == f"{default}:1000", name
        assert interpolate(svc["user"], {uid: "501", "VGAI_GID": "20"}) == "501:20"
        assert set(svc["build"]["args"]) == {"BASE_IMAGE", "PIP_INDEX_URL", "TORCH_INDEX"}
    # access control: the credentials service first; every container mounts its volume
    # read-only, the router's config comes from it
    mounts = [v for name in ("router", "world", "recorder", "agent")
              for v in services[name]["volumes"] if isinstance(v, dict)]
    assert len(mounts) == 4 and all(m["source"] == "credentials" and m["read_only"]
                                    for m in mounts)
    # ... healthy once written, and up until compose stops it: under --exit-code-from world
    # any container's exit (a one-shot service's exit 0 included) would end the run at once
    creds = services["credentials"]
    assert services["router"]["depends_on"]["credentials"]["condition"] == "service_healthy"
    assert "--stay" in creds["command"]
    assert creds["healthcheck"]["test"][-1] == \
        creds["command"][creds["command"].index("--ready-file") + 1]
    assert creds["user"] == "0:0" and "credentials" in doc["volumes"]
    assert services["agent"]["deploy"]["replicas"]
    assert (ROOT / "Dockerfile").is_file()
    viewer = services["viewer"]  # the live view: only with --profile viz, waited for then
    assert viewer["profiles"] == ["viz"] and "EXTRAS=viz,foxglove" in viewer["build"]["args"]
    assert viewer["image"] != services["world"]["image"]  # the lean image stays lean
    assert services["world"]["depends_on"]["viewer"] == {"condition": "service_healthy",
                                                         "required": False}
    assert viewer["healthcheck"]["test"][-1] in viewer["command"]  # its ready file
    assert interpolate(viewer["ports"], {}) == ["9877:9877", "8765:8765"]
    fox = viewer["command"].index("--foxglove")
    assert viewer["command"][fox + 1] == "8765"  # the container port published above


def test_dockerfile_takes_mirror_arguments_and_the_context_leaves_bulk_out():
    text = (ROOT / "Dockerfile").read_text()
    for arg in ("BASE_IMAGE", "PIP_INDEX_URL", "TORCH_INDEX"):
        assert re.search(rf"^ARG {arg}=\S+", text, re.M), arg
    assert re.search(r"^FROM \$\{BASE_IMAGE\}", text, re.M)
    assert "-c constraints.txt" in text and "COPY checkpoints" in text
    assert re.search(r"^ARG EXTRAS=$", text, re.M)  # no extra by default
    assert "rerun" not in "".join(ln for ln in text.splitlines() if not ln.startswith("#"))
    # The dependency list the image installs, computed by the Dockerfile's own code.
    joined = text.replace("\\\n", "")
    code = re.search(r'python -c "(.*?)" > /tmp/deps.txt', joined).group(1)
    for extras, rerun in (("", False), ("viz", True)):
        r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                           text=True, timeout=60, env=dict(os.environ, EXTRAS=extras))
        assert r.returncode == 0, r.stderr
        deps = r.stdout.split()
        assert "mcap" in " ".join(deps) and any(d.startswith("torch") for d in deps)
        assert any(d.startswith("rerun-sdk") for d in deps) is rerun, (extras, deps)
    ignored = {ln.strip().rstrip("/") for ln in (ROOT / ".dockerignore").read_text().splitlines()
               if ln.strip() and not ln.startswith("#")}
    assert {".git", ".venv", "runs", "recordings"} <= ignored
    assert not any(p.startswith("checkpoints") for p in ignored), "checkpoints/ ships in the image"
    assert (ROOT / "checkpoints").is_dir()


def _vgai_services(env: dict[str, str]) -> dict[str, list[str]]:
    out = {}
    for name, svc in interpolate(_compose(), env)["services"].items():
        cmd = svc.get("command")
        if isinstance(cmd, str):
            cmd = shlex.split(cmd)
        if cmd and cmd[0] == "vgai":
            out[name] = cmd[1:]
    return out


def _knobs(tmp_path: Path) -> dict[str, str]:
    """Every knob the file documents, set to something other than its default."""
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "config.json").write_text("{}")
    return {"VGAI_N": "16", "VGAI_STEPS": "30", "VGAI_SEED": "3", "VGAI_RUN": "big",
            "VGAI_CONTROLLER": "vis-grnn", "VGAI_CHECKPOINT": str(ckpt), "VGAI_WAIT": "30",
            "VGAI_START_WAIT": "900"}


@pytest.mark.parametrize("knobs", [False, True])
def test_every_service_command_is_a_vgai_subcommand_whose_arguments_parse(tmp_path, knobs):
    env = _knobs(tmp_path) if knobs else {}
    services = _vgai_services(env)
    assert set(services) == {"credentials", "world", "recorder", "agent", "viewer"}
    parsed = {}
    for name, argv in services.items():
        assert argv[0] in COMMANDS, f"service {name}: {argv[0]!r} is not a vgai subcommand"
        parser, _ = build_parser(argv[0])
        try:
            parsed[name] = parser.parse_args(argv[1:])
        except SystemExit as e:
            pytest.fail(f"service {name}: `vgai {' '.join(argv)}` does not parse ({e})")
    world, agent, recorder = parsed["world"], parsed["agent"], parsed["recorder"]
    viewer = parsed["viewer"]
    rt = config_from_args(world, RuntimeConfig)
    init = parsed["credentials"]
    assert init.action == "init" and init.claim_ids and init.run == rt.run == recorder.run
    for name, user in (("world", "world"), ("recorder", "recorder"), ("agent", "agents")):
        assert parsed[name].credentials == init.out / user / "credentials", name
        assert parsed[name].connect_timeout >= 30, name  # zenohd may still be starting
    router_cmd = interpolate(_compose(), env)["services"]["router"]["command"]
    assert router_cmd[router_cmd.index("-c") + 1] == str(init.router_path / "zenoh.json5")
    assert rt.wait_recorder is True
    assert min(agent.exit_delay, recorder.exit_delay, viewer.exit_delay) > 0, \
        "the world must exit first"
    assert viewer.live and viewer.run == rt.run and (viewer.serve, viewer.bind) == (9877,
                                                                                    "0.0.0.0")
    if knobs:
        fl = config_from_args(world, FlockConfig)
        assert (fl.n, fl.steps, fl.seed, rt.run) == (16, 30, 3, "big")
        assert world.controller == agent.controller == "vis-grnn"
        assert world.checkpoint == agent.checkpoint == Path(env["VGAI_CHECKPOINT"])
        assert (rt.wait_timeout, rt.start_timeout) == (30.0, 900.0)
        assert interpolate(_compose()["services"]["agent"]["deploy"]["replicas"], env) == "16"
    else:
        from vgai.commands.swarm_cmd import DEFAULT_CONTROLLER

        # the shipped VGAI that `vgai swarm` flies by default too
        assert world.controller == agent.controller == DEFAULT_CONTROLLER == "vis-dagnn-disk-f12"
        assert world.checkpoint is agent.checkpoint is None
        assert rt.wait_timeout > 60 and rt.start_timeout >= 300


@pytest.mark.parametrize("controller", ["vis-grnn-disk", "grnn", "local"])
def test_controller_knob_takes_any_controller_without_a_checkpoint(controller):
    """VGAI_CONTROLLER alone: a shipped checkpoint's name, a learned architecture (its shipped
    default) or a baseline; world and agents resolve it to the same controller and weights."""
    from vgai_agent.registry import LEARNED
    from vgai_agent.zoo import resolve_controller, shipped

    services = _vgai_services({"VGAI_CONTROLLER": controller})
    got = []
    for name in ("world", "agent"):
        args = build_parser(services[name][0])[0].parse_args(services[name][1:])
        comm = config_from_args(args, FlockConfig).comm
        got.append(resolve_controller(args.controller, args.checkpoint, comm, LEARNED))
    assert got[0] == got[1]
    arch, ckpt = got[0]
    if controller == "local":
        assert (arch, ckpt) == ("local", None)
    else:
        assert arch in LEARNED and ckpt == shipped()[f"{arch}-disk" if controller == "grnn"
                                                     else controller]


def test_checkpoints_by_name(tmp_path, monkeypatch):
    mounted, shipped = tmp_path / "mounted", tmp_path / "shipped"
    for d in (mounted / "mine", shipped / "mine", shipped / "vis-grnn-disk"):
        d.mkdir(parents=True)
        for f in ("config.json", "card.json", "model.pt"):
            (d / f).write_text("{}")
    monkeypatch.setenv("VGAI_CHECKPOINTS", os.pathsep.join([str(mounted), str(shipped)]))
    assert checkpoint_arg("vis-grnn-disk") == shipped / "vis-grnn-disk"
    assert checkpoint_arg("mine") == mounted / "mine"  # the mounted directory comes first
    assert checkpoint_arg(str(shipped / "mine")) == shipped / "mine"
    assert checkpoint_arg("") is None
    with pytest.raises(Exception, match=r"shipped: mine, vis-grnn-disk"):
        checkpoint_arg("nope")


def test_viz_without_rerun_says_how_to_install_it(tmp_path):
    code = ("import sys; sys.modules['rerun'] = None; from vgai.cli import main; "
            "sys.exit(main(['viz', 'x.mcap']))")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=60, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "pip install 'vgai[viz]'" in r.stderr


def test_world_start_wait_is_separate_from_the_wait_between_agents(tmp_path):
    """No agent at all: the world gives up after --start-timeout, not --wait-timeout."""
    argv = [sys.executable, "-m", "vgai", "world", "--run", "slowstart", "--n", "3", "--steps",
            "2", "--listen", f"tcp/127.0.0.1:{free_port()}", "--wait-timeout", "0.5",
            "--start-timeout", "3"]
    t0 = time.monotonic()
    r = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 3 and time.monotonic() - t0 >= 3.0, r.stderr[-2000:]
    assert "agents [0, 1, 2] of run 'slowstart' did not appear" in r.stderr
    assert "within 3 s (--start-timeout" in r.stderr


@pytest.mark.parametrize("ids, viz", [("auto", True), ("explicit", False)])
def test_compose_topology_runs_without_docker(tmp_path, ids, viz):
    """credentials (healthy = ready file, and staying up) -> router with its access control
    -> recorder (healthy = ready file) [-> viewer of the viz profile, healthy = ready file] ->
    world -> N agent replicas, as in the file, each with its own credentials; then what ``docker
    compose up --exit-code-from world`` does: the first process to exit (it must be the world,
    with status 0) stops all the others, the credentials one included, which must exit 0. The
    viewer served every step."""
    n, steps, run = 3, 10, "composetest"
    env = {"VGAI_N": str(n), "VGAI_STEPS": str(steps), "VGAI_RUN": run}
    port, viz_port = free_port(), free_port()
    services = _vgai_services(env)
    ready, viz_ready = tmp_path / "recorder.ready", tmp_path / "viewer.ready"
    creds_ready = tmp_path / "credentials.ready"

    me = f"{os.getuid()}:{os.getgid()}"  # the container users, here: this one

    def local(argv: list[str]) -> list[str]:
        argv = [a.replace("tcp/router:7447", f"tcp/127.0.0.1:{port}")
                 .replace("/tmp/vgai-recorder.ready", str(ready))
                 .replace("/tmp/vgai-viewer.ready", str(viz_ready))
                 .replace("/tmp/vgai-credentials.ready", str(creds_ready))
                 .replace("/run/vgai-secrets", str(tmp_path / "secrets")) for a in argv]
        for flag in ("--owner", "--agents-owner"):
            if flag in argv:
                argv[argv.index(flag) + 1] = me
        if "--serve" in argv:  # the container's port and address, here on loopback
            argv[argv.index("--serve") + 1] = str(viz_port)
            argv[argv.index("--bind") + 1] = "127.0.0.1"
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
        init = start(local(services["credentials"]), "credentials.log")
        wait_for(creds_ready.exists, "credentials healthy (ready file)")
        start(["router", "--listen", f"tcp/127.0.0.1:{port}", "--acl",
               str(tmp_path / "secrets" / "router" / "zenoh.json5")], "router.log")
        recorder = start(local(services["recorder"]), "recorder.log")
        wait_for(ready.exists, "recorder healthy (ready file)")
        viewers = []
        if viz:
            viewers.append(start(local(services["viewer"]), "viewer.log"))
            wait_for(viz_ready.exists, "viewer healthy (ready file)")
        world = start(local(services["world"]), "world.log")
        agents = []
        for k in range(n):
            argv = local(services["agent"])
            if ids == "explicit":
                argv[argv.index("--id") + 1] = str(k)
            agents.append(start(argv, f"agent{k}.log"))
        assert world.wait(timeout=120) == 0, (tmp_path / "world.log").read_text()[-2000:]
        time.sleep(0.5)  # compose reacts to the world's exit; nobody else may have exited first
        rest = [init, recorder, *viewers, *agents]
        assert [p.poll() for p in rest] == [None] * len(rest), "the world was not first out"
        for p in rest:
            p.send_signal(signal.SIGTERM)
        assert init.wait(timeout=30) == 0, (tmp_path / "credentials.log").read_text()[-2000:]
        assert not creds_ready.exists()
        assert recorder.wait(timeout=30) == 0, (tmp_path / "recorder.log").read_text()[-2000:]
        assert [p.wait(timeout=30) for p in agents] == [0] * n
        for p in viewers:
            assert p.wait(timeout=30) == 0, (tmp_path / "viewer.log").read_text()[-2000:]
            assert f"live view of run {run}: {steps} steps (run ended)" in (
                tmp_path / "viewer.log").read_text()
        data = load_run(tmp_path / "recordings" / run / "run.mcap")
        assert data.n == n and len(data.steps) == steps and data.end is not None
        assert all(len(data.actions[t]) == n for t in range(steps))
    finally:
        stop_all(procs)


def _docker_compose_v2() -> str | None:
    """Why the real compose run cannot happen here, or None when it can."""
    if shutil.which("docker") is None:
        return "no docker command"
    for cmd, what in ((["docker", "info"], "no Docker engine reachable"),
                      (["docker", "compose", "version"], "no Compose v2 (docker compose)")):
        try:
            if subprocess.run(cmd, capture_output=True, timeout=20).returncode != 0:
                return what
        except (OSError, subprocess.TimeoutExpired):
            return what
    return None


@pytest.mark.docker
def test_compose_smoke_for_real(tmp_path):
    """scripts/compose_smoke.sh: build, N = 4 x 30 steps through `docker compose up
    --exit-code-from world`, the MCAP decoded, every container's exit status, teardown."""
    why = _docker_compose_v2()
    if why:
        pytest.skip(why)
    r = subprocess.run(["bash", str(ROOT / "scripts" / "compose_smoke.sh")], cwd=ROOT,
                       capture_output=True, text=True, timeout=1800,
                       env=dict(os.environ, PYTHON=sys.executable, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, (r.stdout[-3000:], r.stderr[-3000:])
    assert "compose smoke: ok" in r.stdout
