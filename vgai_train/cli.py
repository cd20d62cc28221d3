"""The ``vgai`` command line: one subcommand per job, each in its own module, imported on use.

    vgai eval --controller centralized,local --n 50 --seeds 0:20
    vgai <command> --help
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

COMMANDS: dict[str, tuple[str, str]] = {
    "eval": ("vgai_train.commands.eval_cmd", "roll controllers out in-process and compare costs"),
}
"""name -> (module with add_arguments(parser) and run(args) -> int, one-line help)."""


def build_parser(name: str) -> tuple[argparse.ArgumentParser, object]:
    module_name, help_text = COMMANDS[name]
    module = importlib.import_module(module_name)
    parser = argparse.ArgumentParser(prog=f"vgai {name}", description=module.__doc__ or help_text,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    module.add_arguments(parser)
    return parser, module


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        lines = ["usage: vgai <command> [options]", "", "commands:"]
        lines += [f"  {k:<10} {h}" for k, (_, h) in COMMANDS.items()]
        lines += ["", "vgai <command> --help shows a command's options."]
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
    from vgai_world.config import ConfigError

    try:
        return int(module.run(args) or 0)
    except ConfigError as e:
        print(f"vgai {name}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vgai {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
