"""docker-compose.yml: what ``vgai compose`` generates for the default N (so it cannot go
stale), valid against the Compose specification, one agent service, user and credential per
host, every service command a real ``vgai`` subcommand whose arguments parse (knobs set or
not), the same topology run without Docker (a ``vgai router --acl`` process in place of the
eclipse/zenoh image, processes instead of containers) ending the way ``--exit-code-from world``
needs, the image's build context and build arguments; and, where a Docker engine with Compose
v2 is reachable, the real thing (scripts/compose_smoke.sh, marked ``docker``)."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import pytest
from compose_harness import (
    ComposeRun,
    agent_hosts,
    compose_doc,
    compose_text,
    interpolate,
    vgai_services,
)
from recording_harness import ROOT

from vgai.cli import COMMANDS, build_parser
from vgai.cli_config import config_from_args
from vgai.commands.compose_cmd import DEFAULT_HOSTS, DEFAULT_N, render
from vgai_agent.zoo import checkpoint_arg
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.recording import load_run
from vgai_world.runtime.runtime_config import RuntimeConfig
from vgai_world.runtime.transport import free_port

_SPECS = [Path(os.environ.get("VGAI_COMPOSE_SPEC", "/nonexistent")),
          ROOT.parent / "shared" / "schemas" / "compose-spec.json",
          ROOT / "shared" / "schemas" / "compose-spec.json",
          Path("/work/shared/schemas/compose-spec.json")]
SPEC = next((p for p in _SPECS if p.is_file()), _SPECS[-1])
"""The Compose specification's JSON Schema from shared/ (beside the clone in CI)."""
_compose = compose_doc


def test_the_checked_in_file_is_what_vgai_compose_generates():
    """docker-compose.yml's generated blocks are ``vgai compose``'s output for the default N and
    H (the command's own path, stdout): regenerate with ``vgai compose --out
    docker-compose.yml`` after changing the generator."""
    r = subprocess.run([sys.executable, "-m", "vgai", "compose"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout == compose_text(), "docker-compose.yml is stale: run `vgai compose --out " \
                                       "docker-compose.yml`"
    hosts = agent_hosts(_compose()["services"])
    assert hosts == ["agents-0-2", "agents-2-4", "agents-4-6", "agents-6-8"]
    assert (DEFAULT_N, DEFAULT_HOSTS) == (8, 4)


@pytest.mark.parametrize("n, h", [(3, 1), (5, 2), (16, 4), (6, 6)])
def test_another_n_is_one_service_user_and_credential_per_host(n, h):
    """``vgai compose --n N --hosts H``: H agent services with ``vgai swarm``'s contiguous
    blocks covering 0..N-1 once, each its own uid and credentials file, the credentials
    service writing exactly those users owned by those uids, and the world and recorder told N;
    the file stays valid and renders back to itself."""
    text = render(compose_text(), n, h)
    assert render(text, n, h) == text
    doc = compose_doc(text)
    if SPEC.is_file():
        jsonschema.Draft7Validator(json.loads(SPEC.read_text())).validate(doc)
    services = vgai_services({}, text)
    hosts = agent_hosts(services)
    assert len(hosts) == h
    ids, uids, creds = [], [], set()
    for name in hosts:
        args = build_parser("agent")[0].parse_args(services[name][1:])
        a, b = (int(x) for x in args.ids.split(":"))
        assert name == f"agents-{a}-{b}" if b - a > 1 else name == f"agents-{a}"
        ids += range(a, b)
        assert args.credentials == Path(f"/run/vgai-secrets/{name}/credentials")
        creds.add(args.credentials)
        uids.append(interpolate(doc["services"][name]["user"], {}).split(":")[0])
    assert ids == list(range(n)) and len(creds) == h and len(set(uids)) == h
    assert "1000" not in uids and "0" not in uids  # not the world's (VGAI_UID), not root
    init = build_parser("secure")[0].parse_args(services["credentials"][1:])
    assert (init.n, init.hosts) == (n, h) and not init.claim_ids
    assert [o.split(":")[0] for o in init.agents_owner.split(",")] == uids
    world = build_parser("world")[0].parse_args(services["world"][1:])
    assert config_from_args(world, FlockConfig).n == n
    rec = build_parser("record")[0].parse_args(services["recorder"][1:])
    assert json.loads(rec.config)["n"] == n


def test_compose_generator_refuses_bad_input_in_one_line(tmp_path):
    for argv, why in ((["--n", "4", "--hosts", "5"], "1..N (--n 4)"),
                      (["--n", "1"], "at least 2 agents"),
                      (["--n", "8", "--hosts", "0"], "1..N"),
                      (["--agent-uid", "0"], "unprivileged uid"),
                      (["--base", str(tmp_path / "none.yml")], "--base")):
        r = subprocess.run([sys.executable, "-m", "vgai", "compose", *argv], cwd=ROOT,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and why in r.stderr, (argv, r.stderr)
        assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    with pytest.raises(ConfigError, match="generated block"):
        render("services: {}\n")


def test_compose_file_matches_the_compose_specification():
    if not SPEC.is_file():
        pytest.skip(f"compose-spec.json not found in {[str(p) for p in _SPECS]}")
    doc = _compose()
    jsonschema.Draft7Validator(json.loads(SPEC.read_text())).validate(doc)
    services = doc["services"]
    hosts = agent_hosts(services)
    assert {"router", "world", "recorder"} <= set(services) and hosts
    assert interpolate(services["router"]["image"], {}).startswith("eclipse/zenoh:")
    assert interpolate(services["router"]["image"], {"ZENOH_IMAGE": "m/z:1"}) == "m/z:1"
    for name, svc in services.items():
        assert svc.get("init") is True, name
        assert svc.get("stop_grace_period"), name
    for name in ("world", "recorder", *hosts):
        svc = services[name]
        assert "./recordings:/app/recordings" in svc["volumes"]
        assert "./checkpoints:/checkpoints:ro" in svc["volumes"]
        assert set(svc["build"]["args"]) == {"BASE_IMAGE", "PIP_INDEX_URL", "TORCH_INDEX"}
        if name in hosts:  # each agent host its own uid: 1001, 1002, ...
            uid = str(1001 + hosts.index(name))
            assert interpolate(svc["user"], {"VGAI_GID": "20"}) == f"{uid}:20", name
            assert services[name]["depends_on"]["world"]["condition"] == "service_started"
        else:
            assert interpolate(svc["user"], {}) == "1000:1000", name
            assert interpolate(svc["user"], {"VGAI_UID": "501", "VGAI_GID": "20"}) == "501:20"
    # access control: the credentials service first; every container mounts its volume
    # read-only, the router's config comes from it
    mounts = [v for name in ("router", "world", "recorder", *hosts)
              for v in services[name]["volumes"] if isinstance(v, dict)]
    assert len(mounts) == 3 + len(hosts) and all(m["source"] == "credentials" and m["read_only"]
                                                 for m in mounts)
    # ... healthy once written, and up until compose stops it: under --exit-code-from world
    # any container's exit (a one-shot service's exit 0 included) would end the run at once
    creds = services["credentials"]
    assert services["router"]["depends_on"]["credentials"]["condition"] == "service_healthy"
    assert "--stay" in creds["command"]
    assert creds["healthcheck"]["test"][-1] == \
        creds["command"][creds["command"].index("--ready-file") + 1]
    assert creds["user"] == "0:0" and "credentials" in doc["volumes"]
    assert not any("deploy" in services[h] for h in hosts)  # no replicas of one identity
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


_vgai_services = vgai_services


def _knobs(tmp_path: Path) -> dict[str, str]:
    """Every knob the file documents, set to something other than its default."""
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "config.json").write_text("{}")
    return {"VGAI_STEPS": "30", "VGAI_SEED": "3", "VGAI_RUN": "big",
            "VGAI_CONTROLLER": "vis-grnn", "VGAI_CHECKPOINT": str(ckpt), "VGAI_WAIT": "30",
            "VGAI_START_WAIT": "900"}


@pytest.mark.parametrize("knobs", [False, True])
def test_every_service_command_is_a_vgai_subcommand_whose_arguments_parse(tmp_path, knobs):
    env = _knobs(tmp_path) if knobs else {}
    services = _vgai_services(env)
    hosts = agent_hosts(services)
    assert set(services) == {"credentials", "world", "recorder", "viewer", *hosts}
    parsed = {}
    for name, argv in services.items():
        assert argv[0] in COMMANDS, f"service {name}: {argv[0]!r} is not a vgai subcommand"
        parser, _ = build_parser(argv[0])
        try:
            parsed[name] = parser.parse_args(argv[1:])
        except SystemExit as e:
            pytest.fail(f"service {name}: `vgai {' '.join(argv)}` does not parse ({e})")
    world, agent, recorder = parsed["world"], parsed[hosts[0]], parsed["recorder"]
    viewer = parsed["viewer"]
    rt = config_from_args(world, RuntimeConfig)
    init = parsed["credentials"]
    assert init.action == "init" and not init.claim_ids and init.run == rt.run == recorder.run
    for name, user in (("world", "world"), ("recorder", "recorder"), ("viewer", "viewer"),
                       *((h, h) for h in hosts)):
        assert parsed[name].credentials == init.out / user / "credentials", name
        if name != "viewer":  # (it starts after the recorder, with zenohd up)
            assert parsed[name].connect_timeout >= 30, name  # zenohd may still be starting
    every = [parsed[n].credentials for n in services if n != "credentials"]
    assert len(set(every)) == len(every), "two services share a credential"
    assert all(parsed[h].id is None and parsed[h].run == rt.run for h in hosts)  # --ids
    router_cmd = interpolate(_compose(), env)["services"]["router"]["command"]
    assert router_cmd[router_cmd.index("-c") + 1] == str(init.router_path / "zenoh.json5")
    assert rt.wait_recorder is True
    assert min(*(parsed[h].exit_delay for h in hosts), recorder.exit_delay,
               viewer.exit_delay) > 0, \
        "the world must exit first"
    assert viewer.live and viewer.run == rt.run and (viewer.serve, viewer.bind) == (9877,
                                                                                    "0.0.0.0")
    if knobs:
        fl = config_from_args(world, FlockConfig)
        assert (fl.n, fl.steps, fl.seed, rt.run) == (8, 30, 3, "big")  # N: the file's
        assert world.controller == agent.controller == "vis-grnn"
        assert world.checkpoint == agent.checkpoint == Path(env["VGAI_CHECKPOINT"])
        assert (rt.wait_timeout, rt.start_timeout) == (30.0, 900.0)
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
    for name in ("world", agent_hosts(services)[0]):
        args = build_parser(services[name][0])[0].parse_args(services[name][1:])
        if str(args.config) == "world":  # an agent host takes the world's config (its comm)
            args.config = None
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


@pytest.mark.parametrize("viz", [True, False])
def test_compose_topology_runs_without_docker(tmp_path, viz):
    """credentials (healthy = ready file, and staying up) -> router with its access control
    -> recorder (healthy = ready file) [-> viewer of the viz profile, healthy = ready file] ->
    world -> one process per agent host, as ``vgai compose --n 3 --hosts 2`` writes the file,
    each with its own credentials; then what ``docker compose up --exit-code-from world`` does:
    the first process to exit (it must be the world, with status 0) stops all the others, the
    credentials one included, which must exit 0. The viewer served every step."""
    n, steps, run = 3, 10, "composetest"
    c = ComposeRun(tmp_path, {"VGAI_STEPS": str(steps), "VGAI_RUN": run},
                   render(compose_text(), n, 2))
    hosts = agent_hosts(c.services)
    assert hosts == ["agents-0-2", "agents-2"]
    try:
        world = c.up_to_world(viz=viz)
        agents = [c.start(h) for h in hosts]
        assert world.wait(timeout=120) == 0, c.log("world")[-2000:]
        time.sleep(0.5)  # compose reacts to the world's exit; nobody else may have exited first
        rest = [p for name, p in c.procs.items() if name not in ("world", "router")]
        assert [p.poll() for p in rest] == [None] * len(rest), "the world was not first out"
        for p in rest:
            p.send_signal(signal.SIGTERM)
        assert c.procs["credentials"].wait(timeout=30) == 0, c.log("credentials")[-2000:]
        assert not c.ready_file("credentials").exists()
        assert c.procs["recorder"].wait(timeout=30) == 0, c.log("recorder")[-2000:]
        assert [p.wait(timeout=30) for p in agents] == [0] * len(hosts)
        if viz:
            assert c.procs["viewer"].wait(timeout=30) == 0, c.log("viewer")[-2000:]
            assert f"live view of run {run}: {steps} steps (run ended)" in c.log("viewer")
        data = load_run(tmp_path / "recordings" / run / "run.mcap")
        assert data.n == n and len(data.steps) == steps and data.end is not None
        assert all(len(data.actions[t]) == n for t in range(steps))
    finally:
        c.close()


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
