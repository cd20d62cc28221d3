"""Issue 12: a run's access control and credentials (vgai secure init, vgai swarm's default)."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from argparse import Namespace
from pathlib import Path

import pytest

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.runtime.runtime_config import RuntimeConfig
from vgai_world.runtime.security import (
    Principal,
    access_control,
    read_credentials,
    run_principals,
    write_run_secrets,
)

ROOT = Path(__file__).resolve().parents[2]


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_secrets_are_private_distinct_and_new_every_time(tmp_path):
    principals = run_principals([[0, 1], [2, 3]])
    assert [p.name for p in principals] == ["world", "agents-0-2", "agents-2-4", "recorder",
                                            "viewer"]
    files = write_run_secrets(tmp_path / "s", "r1", principals)
    paths = [files.router_config, files.users, *files.credentials.values()]
    assert all(_mode(p) == 0o600 for p in paths) and _mode(files.root) == 0o700
    assert all(_mode(p.parent) == 0o700 for p in paths)
    creds = {n: read_credentials(p) for n, p in files.credentials.items()}
    assert all(user == n for n, (user, _) in creds.items())
    assert len({pw for _, pw in creds.values()}) == len(creds)
    dictionary = files.users.read_text().split()
    assert sorted(dictionary) == sorted(f"{u}:{pw}" for u, pw in creds.values())
    doc = json.loads(files.router_config.read_text())
    assert doc["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(files.users.resolve())
    assert not any(pw in files.router_config.read_text() for _, pw in creds.values())
    again = write_run_secrets(tmp_path / "s", "r1", principals)
    assert read_credentials(again.credentials["world"]) != creds["world"]


def test_a_host_may_only_put_and_hear_its_own_agents():
    acl = access_control("r1", run_principals([[0, 1], [2, 3]]))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    policy = next(p for p in acl["policies"] if p["subjects"] == ["agents-0-2"])
    mine = [rules[r] for r in policy["rules"]]
    puts = {k for r in mine if "put" in r["messages"] and r["flows"] == ["ingress"]
            for k in r["key_exprs"]}
    # its agents' own keys and its own batch keys (host/agents-0-2/...), nothing else
    assert puts == {f"vgai/@v1/r1/agent/{i}/{leaf}" for i in (0, 1)
                    for leaf in ("action", "outbox")} | {
        "vgai/@v1/r1/host/agents-0-2/reply"}
    subs = {k for r in mine if "declare_subscriber" in r["messages"]
            and r["flows"] == ["ingress"] for k in r["key_exprs"]}
    assert subs == {f"vgai/@v1/r1/agent/{i}/{leaf}" for i in (0, 1)
                    for leaf in ("obs", "inbox")} | {"vgai/@v1/r1/world/end"} | {
        f"vgai/@v1/r1/host/agents-0-2/{leaf}" for leaf in ("obs", "inbox")}
    tokens = {k for r in mine if "liveliness_token" in r["messages"]
              and r["flows"] == ["ingress"] for k in r["key_exprs"]}
    assert tokens == {"vgai/@v1/r1/agent/0/alive", "vgai/@v1/r1/agent/1/alive",
                      "vgai/@v1/r1/host/agents-0-2/alive"}
    queries = {k for r in mine if "query" in r["messages"] and r["flows"] == ["ingress"]
               for k in r["key_exprs"]}
    assert queries == {"vgai/@v1/r1/world/config"}  # never world/ids: nothing to claim
    # no principal may act for every agent (issue 32: compose's shared 'agents' user)
    wild = [k for r in acl["rules"] if r["id"].startswith("agents-")
            and r["messages"] != ["liveliness_query"] for k in r["key_exprs"] if "*" in k]
    assert not wild, wild  # (asking who of agent/*/alive is up is every host's)
    with pytest.raises(ConfigError, match="share one user"):
        run_principals(None)
    with pytest.raises(ConfigError, match="needs its ids"):
        access_control("r1", [Principal("agents", "agents", None)])
    heard = {k for r in mine if "put" in r["messages"] and r["flows"] == ["egress"]
             for k in r["key_exprs"]}
    assert heard == subs
    rec = next(p for p in acl["policies"] if p["subjects"] == ["recorder"])
    assert not any("put" in rules[r]["messages"] and rules[r]["flows"] == ["ingress"]
                   for r in rec["rules"])


def test_bad_credentials_files_are_config_errors(tmp_path):
    f = tmp_path / "c"
    for text, why in (("", "one line USER:PASSWORD"), ("nocolon\n", "one line USER:PASSWORD"),
                      ("a:b\nc:d\n", "one line USER:PASSWORD")):
        f.write_text(text)
        f.chmod(0o600)
        with pytest.raises(ConfigError, match=why):
            read_credentials(f)
    with pytest.raises(ConfigError, match="cannot read it"):
        read_credentials(tmp_path / "missing")
    with pytest.raises(ConfigError, match="no id may be in two hosts"):
        run_principals([[0, 1], [1, 2]])


def test_swarm_gives_each_process_only_its_own_credentials(tmp_path):
    from vgai.commands.swarm_cmd import _commands

    files = write_run_secrets(tmp_path / "s", "r1", run_principals([[0, 1], [2, 3]]))
    args = Namespace(controller="local", checkpoint=None, verbose=False, record="",
                     out=tmp_path, secure=True, trim=0, clip_registers=False)
    cmds = _commands(args, FlockConfig(n=4), RuntimeConfig(run="r1"), tmp_path, 7447, 2,
                     ["--serve", "9877"], files)

    def creds(argv: list[str]) -> list[str]:
        return [argv[i + 1] for i, a in enumerate(argv) if a == "--credentials"]
    c = files.credentials
    world = cmds["world"]  # the router: its access control, no credentials of its own
    assert world[world.index("--acl") + 1] == str(files.router_config) and not creds(world)
    assert world[world.index("--listen") + 1] == "tcp/127.0.0.1:7447"
    assert [creds(a) for a in cmds["agents"]] == [[str(c["agents-0-2"])], [str(c["agents-2-4"])]]
    assert creds(cmds["record"]) == [str(c["recorder"])]
    assert creds(cmds["viz"]) == [str(c["viewer"])]
    every = " ".join(" ".join(a) for a in [world, cmds["record"], cmds["viz"], *cmds["agents"]])
    assert not any(read_credentials(p)[1] in every for p in c.values())


def test_secure_swarm_records_and_matches_the_rollout_and_logs_no_password(tmp_path):
    secrets = tmp_path / "secrets"
    out = subprocess.run(
        [sys.executable, "-m", "vgai", "swarm", "--n", "4", "--steps", "15", "--hosts", "2",
         "--controller", "local", "--check", "--json", "--verbose", "--secrets", str(secrets),
         "--record", str(tmp_path / "run.mcap")],
        cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-3000:]
    doc = json.loads(out.stdout)
    assert doc["max_position_diff"] < 1e-9 and doc["counters"]["received_action"] == 60
    passwords = [read_credentials(p)[1] for p in secrets.glob("*/credentials")]
    assert len(passwords) == 5
    assert not any(pw in out.stderr + out.stdout for pw in passwords)


def test_secure_init_prints_paths_never_passwords(tmp_path):
    out = subprocess.run([sys.executable, "-m", "vgai", "secure", "init", "--run", "r1", "--n",
                          "8", "--hosts", "3", "--out", str(tmp_path / "s")], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "agents-0-3" in out.stdout and "agents-5-8" in out.stdout
    for p in (tmp_path / "s").glob("*/credentials"):
        assert read_credentials(p)[1] not in out.stdout + out.stderr
    bad = subprocess.run([sys.executable, "-m", "vgai", "secure", "init", "--run", "r1", "--n",
                          "4", "--hosts", "2", "--out", str(tmp_path / "t"), "--owner", "me"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--owner 'me'" in bad.stderr and "Traceback" not in bad.stderr
    for argv, why in ((["--claim-ids"], "--claim-ids is gone"),
                      (["--n", "4", "--hosts", "2", "--agents-owner", "1:1,2:2,3:3"],
                       "3 agent owners for 2 agent hosts")):
        bad = subprocess.run([sys.executable, "-m", "vgai", "secure", "init", "--run", "r1",
                              *argv, "--out", str(tmp_path / "u")],
                             cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and why in bad.stderr, bad.stderr
        assert bad.stderr.strip().count("\n") == 0, bad.stderr


@pytest.mark.skipif(os.geteuid() != 0, reason="handing files to other uids needs root")
def test_each_agent_host_reads_only_its_own_credentials(tmp_path):
    """``--agents-owner`` with one UID:GID per host (compose's credentials service): each
    host's directory and file are its own uid's, 0700 / 0600, so a process running as one
    host's uid reads its own file and neither another host's nor the world's."""
    import tempfile

    base = Path(tempfile.mkdtemp(prefix="vgai-owners-"))  # pytest's tmp is root's 0700
    base.chmod(0o755)  # the other uids must reach out/ (0711) at all
    out = base / "s"
    r = subprocess.run([sys.executable, "-m", "vgai", "secure", "init", "--run", "r1", "--n",
                        "4", "--hosts", "2", "--out", str(out), "--owner", "1000:1000",
                        "--agents-owner", "1001:1000,1002:1000"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert (out / "agents-0-2" / "credentials").stat().st_uid == 1001
    assert (out / "agents-2-4" / "credentials").stat().st_uid == 1002
    assert _mode(out / "agents-2-4") == 0o700

    def reads(uid: int, who: str) -> bool:
        code = f"open({str(out / who / 'credentials')!r}).read()"
        return subprocess.run(["python3", "-I", "-c", code], user=uid, group=1000,
                              capture_output=True, timeout=60, cwd="/").returncode == 0
    try:
        assert reads(1001, "agents-0-2") and reads(1002, "agents-2-4")
        assert not reads(1001, "agents-2-4") and not reads(1002, "agents-0-2")
        assert not reads(1001, "world") and not reads(1002, "recorder")
    finally:
        shutil.rmtree(base)
