"""The command line: `vgai --version`, `python -m vgai`, flags generated from the config
dataclasses (help, choices from the registries, one boolean spelling), the child-process
command lines `vgai swarm` builds parse with the children's own parsers."""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from vgai.cli import build_parser, main
from vgai.cli_config import dest
from vgai_agent.registry import LEARNED
from vgai_train.config import TrainConfig
from vgai_world.core.config import COMM_MODELS, FlockConfig
from vgai_world.render.render_config import RenderConfig
from vgai_world.runtime.command_line import flag, option_argv, vgai_command
from vgai_world.runtime.runtime_config import RuntimeConfig

ROOT = Path(__file__).resolve().parents[2]


def test_version_and_python_m_vgai(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("vgai ")
    r = subprocess.run([sys.executable, "-m", "vgai", "--version"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.startswith("vgai "), r.stderr
    r = subprocess.run([sys.executable, "-m", "vgai"], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "commands:" in r.stdout


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in parser._actions for s in a.option_strings}


@pytest.mark.parametrize("command, classes, skipped", [
    ("train", (TrainConfig, FlockConfig, RenderConfig), {"seed", "degrade", "degrade_seed"}),
    ("eval", (FlockConfig,), {"seed"}),
    ("swarm", (FlockConfig, RuntimeConfig), set()),
    ("world", (FlockConfig, RuntimeConfig), set()),
    ("render", (FlockConfig, RenderConfig), set()),
])
def test_every_config_field_has_a_flag(command, classes, skipped):
    opts = _options(build_parser(command)[0])
    for cls in classes:
        for f in dataclasses.fields(cls):
            if f.name in skipped and cls is not TrainConfig:
                continue
            assert flag(f.name) in opts, f"{command}: no {flag(f.name)} for {cls.__name__}"
            if str(f.type) == "bool":
                assert "--no-" + f.name.replace("_", "-") in opts


def test_help_and_choices_come_from_the_dataclasses_and_registries():
    opts = _options(build_parser("train")[0])
    assert tuple(opts["--arch"].choices) == LEARNED
    assert tuple(opts["--comm"].choices) == COMM_MODELS
    assert "Adam learning rate" in opts["--lr"].help
    assert opts["--lr"].dest == dest(TrainConfig, "lr")
    render_help = build_parser("render")[0].format_help()
    assert "Default: paper (144x256" in " ".join(render_help.split())


def test_boolean_flags_one_spelling_old_one_still_accepted():
    parser = build_parser("world")[0]
    for argv, want in ((["--wait-recorder"], True), (["--no-wait-recorder"], False),
                       (["--wait-recorder", "true"], True), (["--wait-recorder", "false"], False),
                       (["--wait-recorder=no"], False), ([], None)):
        args = parser.parse_args(argv)
        assert getattr(args, dest(RuntimeConfig, "wait_recorder")) is want, argv
    rec = build_parser("record")[0]
    args = rec.parse_args(["--run", "r", "--foxglove", "false"])
    assert args.foxglove is False


def test_option_argv_spelling():
    assert option_argv({"wait_recorder": True, "images": False, "n": 8, "x": None,
                        "connect": ["a", "b"], "mlp": (64, 64)}) == [
        "--wait-recorder", "--no-images", "--n", "8", "--connect", "a", "--connect", "b",
        "--mlp", "64,64"]


def test_swarm_child_command_lines_parse_with_the_children_parsers(tmp_path):
    from vgai.commands import swarm_cmd

    parser = build_parser("swarm")[0]
    args = parser.parse_args(["--n", "4", "--record", "--checkpoint", "ck", "--viz", "serve:9"])
    cfg, rcfg = FlockConfig(n=4), RuntimeConfig(run="r1", budget_bytes=480)
    cmds = swarm_cmd._commands(args, cfg, rcfg, tmp_path, 7447, 2, ["--serve", "9"])
    lines = [cmds["world"], cmds["record"], cmds["viz"], *cmds["agents"]]
    assert len(cmds["agents"]) == 2
    for argv in lines:
        assert argv[:3] == [sys.executable, "-m", "vgai"]
        child = build_parser(argv[3])[0]
        ns = child.parse_args(argv[4:])
        if argv[3] == "world":
            assert getattr(ns, dest(RuntimeConfig, "wait_recorder")) is True
            assert getattr(ns, dest(RuntimeConfig, "budget_bytes")) == 480
    assert vgai_command("agent", quiet=True)[-1] == "--quiet"
