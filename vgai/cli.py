"""The ``vgai`` command line: one subcommand per job, each in its own module, imported on use.

    vgai eval --controller centralized,local --n 50 --seeds 0:20
    vgai <command> --help
    vgai --version
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

COMMANDS: dict[str, tuple[str, str]] = {
    "eval": ("vgai.commands.eval_cmd", "roll controllers out in-process and compare costs"),
    "render": ("vgai.commands.render_cmd", "contact sheet of one drone's camera views + map"),
    "swarm": ("vgai.commands.swarm_cmd",
              "run a distributed swarm (world, radio, agent processes over Zenoh) on loopback"),
    "world": ("vgai.commands.world_cmd", "run the world process (physics, radio) of a run"),
    "agent": ("vgai.commands.agent_cmd", "run one or more agents of a run in this process"),
    "router": ("vgai.commands.router_cmd", "run a Zenoh router for multi-host runs/compose"),
    "secure": ("vgai.commands.secure_cmd",
               "write a run's Zenoh access control and per-process credentials"),
    "compose": ("vgai.commands.compose_cmd",
                "write docker-compose.yml for N agents: one service and credential per host"),
    "train": ("vgai.commands.train_cmd", "train a DAGNN / GRNN / VGAI controller (DAgger)"),
    "detector": ("vgai.commands.detector_cmd",
                 "render, train, score and ship the drone detector (--cnn detector)"),
    "experiment": ("vgai.commands.experiment_cmd",
                   "fill in one of the paper's tables (train what is missing, evaluate)"),
    "scoreboard": ("vgai.commands.scoreboard_cmd",
                   "per paper table: our cells below, within 15 % of, above the paper's"),
    "plot": ("vgai.commands.plot_cmd", "draw one test trajectory per controller (Fig. 8)"),
    "record": ("vgai.commands.record_cmd", "record every message of a run to MCAP"),
    "recover": ("vgai.commands.recover_cmd",
                "rewrite a cut or damaged MCAP recording into a complete file"),
    "replay": ("vgai.commands.replay_cmd",
               "republish an MCAP recording, or re-drive live agents and --check their actions"),
    "viz": ("vgai.commands.viz_cmd", "turn an MCAP recording into a Rerun .rrd (and a PNG)"),
    "radio": ("vgai.commands.radio_cmd",
              "check the built-in radio against ns-3: sweeps, fitted parameters, RMSE"),
    "export": ("vgai.commands.export_cmd",
               "write a recording as a ROS 2 bag (MCAP, ros2msg + CDR)"),
}
"""name -> (module with add_arguments(parser) and run(args) -> int, one-line help)."""


class Parser(argparse.ArgumentParser):
    """A command's parser: boolean flags are ``--flag`` / ``--no-flag`` and also take the older
    ``--flag true|false`` (vgai.cli_config.normalize_bool_flags)."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        # one line, like every other input error (argparse would print the whole usage first)
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        from vgai.cli_config import normalize_bool_flags

        argv = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(normalize_bool_flags(self, argv), namespace)


def build_parser(name: str) -> tuple[argparse.ArgumentParser, object]:
    module_name, help_text = COMMANDS[name]
    module = importlib.import_module(module_name)
    parser = Parser(prog=f"vgai {name}", description=module.__doc__ or help_text,
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-v", "--verbose", action=argparse.BooleanOptionalAction, default=False,
                        help="debug logging")
    module.add_arguments(parser)
    return parser, module


def version() -> str:
    """The installed distribution's version (pyproject.toml)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("vgai")
    except PackageNotFoundError:  # running from a source tree that was never installed
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--version"]:
        print(f"vgai {version()}")
        return 0
    if not argv or argv[0] in ("-h", "--help"):
        lines = ["usage: vgai <command> [options]", "", "commands:"]
        lines += [f"  {k:<10} {h}" for k, (_, h) in COMMANDS.items()]
        lines += ["", "vgai <command> --help shows a command's options.",
                  "vgai --version shows the version."]
        print("\n".join(lines))
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"vgai: unknown command {name!r}; known: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    parser, module = build_parser(name)
    args = parser.parse_args(rest)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    from vgai_world.core.config import ConfigError

    try:
        return int(module.run(args) or 0)
    except (ConfigError, ConnectionError) as e:
        # a user's mistake (bad value, unreachable router): one line, no traceback
        print(f"vgai {name}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vgai {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
