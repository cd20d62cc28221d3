"""``--controller`` / ``--checkpoint`` have one definition (``cli_config.add_controller_args``):
every command that flies or names a controller parses the same values to the same things."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from vgai.cli import COMMANDS, build_parser
from vgai.cli_config import controller_pairs, flock_config
from vgai_agent.zoo import checkpoint_spec, shipped
from vgai_world.core.config import ConfigError

ONE = {"agent": ["--ids", "0:2"], "swarm": [], "world": [], "replay": ["rec.mcap"]}
"""Commands of one controller, with the arguments their parsers require."""
MANY = {"eval": [], "plot": ["--out", "x.png"]}
"""Commands of a comma list of controllers, one --checkpoint per learned one."""
DEFAULTS = {"agent": "local", "swarm": "vis-dagnn-disk-f12", "world": "remote", "replay": None,
            "eval": "centralized,local", "plot": "local"}


def _options(name: str) -> dict[str, argparse.Action]:
    parser, _ = build_parser(name)
    return {o: a for a in parser._actions for o in a.option_strings
            if o in ("--controller", "--checkpoint")}


def test_exactly_these_commands_take_a_controller_and_all_through_the_shared_definition():
    having = {name for name in COMMANDS if _options(name)}
    assert having == set(ONE) | set(MANY)
    for name in having:
        opts = _options(name)
        assert set(opts) == {"--controller", "--checkpoint"}, name
        assert opts["--checkpoint"].type is checkpoint_spec, name
        assert opts["--checkpoint"].metavar == "DIR|NAME", name
        assert opts["--controller"].default == DEFAULTS[name], name


@pytest.mark.parametrize("name", sorted(ONE))
def test_a_one_controller_command_parses_name_and_checkpoint_alike(name: str) -> None:
    parser, _ = build_parser(name)
    base = ONE[name]
    args = parser.parse_args([*base, "--controller", "vis-grnn", "--checkpoint", "runs/x"])
    assert (args.controller, args.checkpoint) == ("vis-grnn", Path("runs/x"))
    args = parser.parse_args([*base, "--checkpoint", ""])  # compose's unset knob
    assert args.checkpoint is None and args.controller == DEFAULTS[name]


@pytest.mark.parametrize("name", sorted(MANY))
def test_a_many_controller_command_pairs_checkpoints_with_learned_names_alike(name: str
                                                                           ) -> None:
    parser, _ = build_parser(name)
    args = parser.parse_args([*MANY[name], "--controller", "local, dagnn,grnn", "--checkpoint",
                              "runs/a", "--checkpoint", "", "--checkpoint", "vis-grnn-disk"])
    assert controller_pairs(args) == [("local", None), ("dagnn", Path("runs/a")),
                                      ("grnn", Path("vis-grnn-disk"))]
    left = parser.parse_args([*MANY[name], "--controller", "local,grnn", "--checkpoint", "a",
                              "--checkpoint", "b"])
    with pytest.raises(ConfigError, match="1 --checkpoint left over"):
        controller_pairs(left)
    for bad, why in ((" , ", "is empty"), ("local,local", "twice")):
        with pytest.raises(ConfigError, match=why):
            controller_pairs(parser.parse_args([*MANY[name], "--controller", bad]))


@pytest.mark.parametrize("name", sorted(MANY))
def test_a_checkpoint_by_name_gives_the_flock_config_its_folder_gives(name: str) -> None:
    """The flock config is the first checkpoint's whether --checkpoint names it or its DIR
    (a shipped KNN checkpoint by name was once scored on the default disk links)."""
    parser, _ = build_parser(name)
    folder = shipped()["dagnn-knn"]
    configs = []
    for c in ("dagnn-knn", str(folder)):  # as eval and plot resolve it
        args = parser.parse_args([*MANY[name], "--controller", "dagnn", "--checkpoint", c])
        configs.append(flock_config(args, checkpoint=controller_pairs(args)[0][1]))
    by_name, by_dir = configs
    assert by_name.comm == "knn" and by_name == by_dir
