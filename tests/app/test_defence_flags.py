"""``--trim K`` / ``--clip-registers`` (issue 32): one definition
(``cli_config.add_defence_args``) on every command that flies a learned controller, strict
values (one line, exit 2, before any work), and through the real command paths the flags reach
the controllers that fly: ``vgai eval`` (in-process and a worker's ``EvalSpec``) and
``vgai swarm`` (its agent hosts, real processes over Zenoh, and its ``--check``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vgai.cli import COMMANDS, build_parser, main
from vgai_agent.registry import make_controller
from vgai_world.core.config import FlockConfig
from vgai_world.core.rollout import Trajectory, rollout

ROOT = Path(__file__).resolve().parents[2]
FLYING = {"eval", "plot", "swarm", "agent", "replay"}
"""The commands that build (or spawn agents that build) a learned controller."""


def vgai(*argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_exactly_the_commands_that_fly_a_controller_take_the_defences():
    def options(name: str) -> set[str]:
        parser, _ = build_parser(name)
        return {o for a in parser._actions for o in a.option_strings}

    having = {name for name in COMMANDS if "--trim" in options(name)}
    assert having == FLYING
    for name in having:
        assert {"--clip-registers", "--no-clip-registers"} <= options(name), name
        parser, _ = build_parser(name)
        base = {"agent": ["--ids", "0:2"], "replay": ["rec.mcap"], "plot": ["--out", "x.png"]}
        args = parser.parse_args(base.get(name, []))
        assert (args.trim, args.clip_registers) == (0, False), name  # off by default
        args = parser.parse_args([*base.get(name, []), "--trim", "2", "--clip-registers"])
        assert (args.trim, args.clip_registers) == (2, True), name


@pytest.mark.parametrize("argv, why", [
    (["eval", "--controller", "grnn-disk", "--trim", "-1"], "--trim: '-1': give 0"),
    (["eval", "--controller", "grnn-disk", "--trim", "1.5"], "--trim: '1.5': use a whole"),
    (["eval", "--controller", "grnn-disk", "--trim", "one"], "--trim: 'one': use an integer"),
    (["eval", "--controller", "grnn-disk", "--clip-registers", "maybe"],
     "unrecognized arguments: maybe"),
    (["eval", "--controller", "centralized,local", "--trim", "1"],
     "--trim 1: centralized, local is no learned controller"),
    (["plot", "--controller", "local", "--out", "/tmp/vgai_defence.png", "--clip-registers"],
     "--clip-registers: local is no learned controller"),
    (["swarm", "--controller", "local", "--trim", "1", "--clip-registers"],
     "--trim 1 --clip-registers: local is no learned controller"),
    (["agent", "--controller", "ros2", "--ids", "0:2", "--trim", "2"],
     "--trim 2: ros2 is no learned controller"),
    (["agent", "--controller", "local", "--ids", "0:2", "--world-timeout", "600", "--trim",
      "1"], "--trim 1: local is no learned controller"),
])
def test_bad_defences_are_one_line_exit_2_before_work(argv, why):
    t0 = time.monotonic()
    out = vgai(*argv)
    lines = out.stderr.splitlines()
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert len(lines) == 1 and why in lines[0], out.stderr[-3000:]
    assert "Traceback" not in out.stderr and out.stdout == "", out.stdout[-1000:]
    assert time.monotonic() - t0 < 60  # the agent refused before waiting for a world


def test_eval_flies_its_learned_controllers_with_the_defences(monkeypatch, capsys,
                                                              quiet_one_thread):
    from vgai.commands import eval_cmd

    built = []

    def spy(name, cfg, checkpoint=None, **options):
        ctrl = make_controller(name, cfg, checkpoint=checkpoint, **options)
        built.append((name, options, ctrl))
        return ctrl

    monkeypatch.setattr(eval_cmd, "make_controller", spy)
    argv = ["eval", "--controller", "local,grnn-disk", "--n", "10", "--steps", "30",
            "--seeds", "3", "--json"]

    def costs(*flags: str) -> dict[str, float]:
        built.clear()
        assert main([*argv, *flags]) == 0
        doc = json.loads(capsys.readouterr().out)
        return {name: c["per_seed"][0]["cost"] for name, c in doc["controllers"].items()}

    plain = costs()
    assert [o for _, o, _ in built] == [{}, {}]
    robust = costs("--trim", "1", "--clip-registers")
    (local, lo, _), (gnn, go, ctrl) = built
    assert (local, lo) == ("local", {})  # no neighbour aggregation to trim: left alone
    assert gnn == "grnn-disk" and go == {"trim": 1, "clip_registers": True}
    assert ctrl.trim == 1 and ctrl.bounds.source.startswith("calibrated")
    assert robust["local"] == plain["local"]
    assert robust["grnn-disk"] != plain["grnn-disk"]  # the trimmed sum flew


def test_a_parallel_evaluations_workers_build_the_same_defences(quiet_one_thread):
    from vgai_train import evaluate as ev

    cfg = FlockConfig(n=8, steps=10)
    spec = ev.EvalSpec(cfg.to_dict(), (("local", None), ("grnn-disk", None)),
                       learned_options=(("trim", 1), ("clip_registers", True)))
    (local_res, gnn_res) = ev.eval_task((spec, 3))
    local, gnn = ev._WORKER["controllers"]
    assert not hasattr(local, "trim") and gnn.trim == 1 and gnn.bounds is not None
    want = rollout(cfg, make_controller("grnn-disk", cfg, trim=1, clip_registers=True), seed=3)
    assert gnn_res.cost == pytest.approx(want.cost, rel=1e-12)


def test_swarm_hosts_and_check_fly_with_the_defences(tmp_path, quiet_one_thread):
    """Real processes over Zenoh: the hosts' trajectory is the in-process rollout of the
    trimmed, clipped controller (``--check`` passes), and not the plain one's."""
    out = tmp_path / "run"
    run = vgai("swarm", "--controller", "grnn-disk", "--n", "6", "--steps", "25", "--seed",
               "3", "--hosts", "2", "--trim", "1", "--clip-registers", "--check", "--json",
               "--out", str(out), timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    doc = json.loads(run.stdout)
    assert doc["defences"] == {"trim": 1, "clip_registers": True}
    assert doc["max_position_diff"] <= 1e-6
    traj, _ = Trajectory.load(out / "trajectory.npz")
    cfg = FlockConfig.from_dict(json.loads((out / "config.json").read_text()))
    plain = rollout(cfg, make_controller("grnn-disk", cfg), seed=cfg.seed)
    assert np.abs(plain.positions - traj.positions).max() > 1e-3
