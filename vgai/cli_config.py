"""Command-line flags generated from the config dataclasses, and config files.

One generator, ``add_config_args``, turns a config dataclass (FlockConfig, TrainConfig,
RenderConfig, RuntimeConfig) into one ``--field-name`` flag per field: the type from the
annotation, the help from the field's docstring, the choices from the registries
(``field_choices``), booleans as ``--flag`` / ``--no-flag`` (the older ``--flag true|false``
still works: ``normalize_bool_flags``). The spelling is ``vgai_world.runtime.command_line.flag``,
the one child processes are started with. Every flag defaults to None, so a flag that was not
given is known, and one that was given always wins, even when it equals the default.

``--config FILE`` (``add_config_file_args``) reads TOML (``.toml``) or JSON in the sections a
run's ``config.json`` has (``flock``, ``train``, ``render``; ``runtime`` for the runtime
commands); a file without sections is the first section's fields. Unknown sections and keys are
errors. Precedence, lowest first: the dataclass defaults, a preset or checkpoint, the file, the
flags. ``--print-config`` prints the resolved sections as JSON that ``--config`` reads back.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from vgai_world.core.config import (
    ConfigError,
    FlockConfig,
    field_docs,
    known_fields,
    parse_index_list,
)
from vgai_world.runtime.command_line import flag, negated_flag

SECTIONS = {"FlockConfig": "flock", "TrainConfig": "train", "RenderConfig": "render",
            "RuntimeConfig": "runtime"}
"""Config dataclass -> its section in config files, --print-config and flag destinations."""

BOOL_WORDS = {"1": True, "true": True, "yes": True, "on": True,
              "0": False, "false": False, "no": False, "off": False}


def field_choices(cls: type) -> dict[str, Sequence[str]]:
    """Allowed values of the string fields of ``cls``, from the registries that define them."""
    name = cls.__name__
    if name == "FlockConfig":
        from vgai_world.core import config as core

        return {"comm": core.COMM_MODELS, "knn_symmetry": core.KNN_SYMMETRY,
                "gso": core.GSO_KINDS, "potential": core.POTENTIALS, "init_disc": core.INIT_DISCS,
                "dynamics": core.DYNAMICS}
    if name == "TrainConfig":
        from vgai_agent.architectures import learned_names
        from vgai_agent.models.cnn import CNN_REGISTRY
        from vgai_train.config import LR_SCHEDULES, PRECISIONS

        return {"arch": learned_names(), "cnn": tuple(sorted(CNN_REGISTRY)),
                "precision": PRECISIONS, "lr_schedule": LR_SCHEDULES}
    if name == "RenderConfig":
        from vgai_world.render.degrade import DEGRADATIONS
        from vgai_world.render.scene import ENVIRONMENTS

        return {"env": ENVIRONMENTS, "degrade": DEGRADATIONS}
    if name == "RuntimeConfig":
        from vgai_world.runtime.runtime_config import FALLBACKS

        return {"fallback": FALLBACKS}
    return {}


def dest(cls: type, name: str) -> str:
    """Where the flag of field ``name`` of ``cls`` lands in the argparse namespace."""
    return f"{SECTIONS.get(cls.__name__, cls.__name__)}.{name}"


def add_config_args(parser: argparse.ArgumentParser, cls: type, skip: tuple[str, ...] = (),
                    title: str | None = None, defaults: str | Mapping[str, str] | None = None
                    ) -> None:
    """Add ``--field-name`` for each field of dataclass ``cls`` but ``skip``. The help shows the
    dataclass default, or ``defaults`` (e.g. "the preset's"; a mapping: per field) where
    another layer supplies it."""
    docs, choices = field_docs(cls), field_choices(cls)
    group = parser.add_argument_group(title or f"{cls.__name__} ({SECTIONS.get(cls.__name__)} "
                                               f"section of --config)")
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        shown = (defaults if isinstance(defaults, str) else (defaults or {}).get(f.name)
                 ) or _show(f.default)
        help_text = f"{docs.get(f.name, '')} (default: {shown})".replace("%", "%%")
        kw: dict[str, Any] = {"dest": dest(cls, f.name), "default": None, "help": help_text}
        if str(f.type) == "bool":
            group.add_argument(flag(f.name), action=argparse.BooleanOptionalAction, **kw)
            continue
        typ = {"int": integer, "float": float}.get(str(f.type), str)
        if f.name in choices:
            kw["choices"] = tuple(choices[f.name])
        group.add_argument(flag(f.name), type=typ, metavar=_metavar(f, kw.get("choices")), **kw)


def add_config_file_args(parser: argparse.ArgumentParser, sections: Sequence[str],
                         ignore: Sequence[str] = (), help: str | None = None) -> None:
    """``--config FILE`` (sections ``sections``; ``ignore``: sections of a run's config.json
    this command does not use) and ``--print-config``."""
    names = ", ".join(f"[{s}]" for s in sections)
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help=help or f"config file, TOML (.toml) or JSON, with sections {names} "
                                     f"(e.g. a run's config.json, or --print-config's output); "
                                     f"a file without sections is [{sections[0]}]; flags "
                                     f"override its values")
    parser.add_argument("--print-config", action="store_true",
                        help="print the resolved config (every section) as JSON and exit; "
                             "--config reads it back")
    parser.set_defaults(_config_sections=tuple(sections), _config_ignore=tuple(ignore))


def read_config_file(path: Path) -> dict[str, Any]:
    """A config file's document: TOML for ``.toml``, else JSON; ConfigError if unreadable."""
    path = Path(path)
    kind = "TOML" if path.suffix == ".toml" else "JSON"
    try:
        text = path.read_text()
        data = tomllib.loads(text) if kind == "TOML" else json.loads(text)
    except (OSError, json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"--config {path}: cannot read it as {kind} ({e})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"--config {path}: expected a table of sections, got "
                          f"{type(data).__name__}")
    return data


def file_section(args: argparse.Namespace, section: str) -> dict[str, Any]:
    """The ``section`` of the --config file (empty without one), checked for unknown sections."""
    path = getattr(args, "config", None)
    sections = getattr(args, "_config_sections", ())
    if path is None or not sections:
        return {}
    if getattr(args, "_config_doc", None) is None:
        data = read_config_file(path)
        known = set(sections) | set(getattr(args, "_config_ignore", ()))
        if not known & set(data):  # no sections: the fields of the first one
            data = {sections[0]: data}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"--config {path}: unknown sections {unknown}; this command "
                              f"reads {list(sections)}")
        for s in sections:
            if not isinstance(data.get(s) or {}, dict):
                raise ConfigError(f"--config {path}: [{s}] must be a table of fields")
        args._config_doc = data
    return dict(args._config_doc.get(section) or {})


def given(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields of ``cls`` passed as flags on this command line."""
    return {f.name: v for f in dataclasses.fields(cls)
            if (v := getattr(args, dest(cls, f.name), None)) is not None}


def config_values(args: argparse.Namespace, cls: type, base: Mapping[str, Any] | None = None
                  ) -> dict[str, Any]:
    """``base`` < the --config file's section of ``cls`` < the flags, as field values."""
    section = SECTIONS.get(cls.__name__, "")
    from_file = known_fields(cls, file_section(args, section),
                             f"--config {getattr(args, 'config', '')} [{section}]")
    return {**(base or {}), **from_file, **given(args, cls)}


def config_from_args(args: argparse.Namespace, cls: type, base: Mapping[str, Any] | None = None,
                     **overrides: Any):
    """``cls`` from ``config_values`` with the non-None ``overrides`` on top."""
    values = config_values(args, cls, base)
    values.update({k: v for k, v in overrides.items() if v is not None})
    return cls(**values)


def flock_config(args: argparse.Namespace, base: Mapping[str, Any] | None = None,
                 checkpoint: Path | str | None = None) -> FlockConfig:
    """A command's FlockConfig: defaults < ``base`` (e.g. the world's) or the ``checkpoint``
    run's flock section (without its seed: the episode's seed is the command's) < --config
    FILE < flags. ``vgai eval`` and ``vgai plot`` resolve a checkpoint's flock with this."""
    if base is not None:
        base = FlockConfig.from_dict(dict(base)).to_dict()
    elif checkpoint is not None:
        base = checkpoint_flock(checkpoint)
    return config_from_args(args, FlockConfig, base=base)


def checkpoint_flock(checkpoint: Path | str) -> dict[str, Any]:
    """The flock section of a checkpoint's config.json (a DIR, or a shipped checkpoint's name
    as ``--checkpoint`` takes it), seed left out ({} without one)."""
    path = Path(checkpoint)
    if not path.is_dir():  # a name: the shipped folder, as make_controller loads it
        from vgai_agent.zoo import shipped

        path = shipped().get(str(checkpoint), path)
    path = path / "config.json"
    if not path.is_file():
        return {}
    try:
        flock = dict(json.loads(path.read_text())["flock"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as e:
        raise ConfigError(f"checkpoint {checkpoint}: cannot read its flock config ({e})") from None
    flock.pop("seed", None)
    return FlockConfig.from_dict(flock).to_dict()


def print_config(*configs: Any, **sections: Any) -> None:
    """Print configs as one JSON document of sections: dataclasses by their class's section,
    keyword arguments (dicts, dataclasses or None) under their names."""
    doc = {SECTIONS.get(type(c).__name__, type(c).__name__): c for c in configs}
    doc.update(sections)
    print(json.dumps({k: _plain(v) for k, v in doc.items()}, indent=2))


def normalize_bool_flags(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """Accept the older ``--flag true|false`` (and ``--flag=false``) spelling of the boolean
    flags: rewritten to ``--flag`` / ``--no-flag``."""
    positive = {s for a in parser._actions if isinstance(a, argparse.BooleanOptionalAction)
                for s in a.option_strings if s.startswith("--") and not s.startswith("--no-")}
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        name, eq, word = tok.partition("=")
        if name in positive and eq and word.lower() in BOOL_WORDS:
            out.append(name if BOOL_WORDS[word.lower()] else _negate(name))
        elif tok in positive and i + 1 < len(argv) and argv[i + 1].lower() in BOOL_WORDS:
            out.append(tok if BOOL_WORDS[argv[i + 1].lower()] else _negate(tok))
            i += 1
        else:
            out.append(tok)
        i += 1
    return out


def parse_seeds(spec: str) -> list[int]:
    """'0:20' -> 0..19, '3' -> [3], '1,4,7' -> [1, 4, 7], '100:120' for held-out seeds."""
    try:
        return parse_index_list(spec, "seeds", "START:STOP (e.g. 0:20) or a comma list "
                                "(e.g. 1,4,7)")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _negate(option: str) -> str:
    return negated_flag(option.removeprefix("--"))


def _plain(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return v.to_dict() if hasattr(v, "to_dict") else dataclasses.asdict(v)
    return v


def _show(default: Any) -> str:
    if isinstance(default, bool):
        return str(default).lower()
    if isinstance(default, tuple):
        return ",".join(map(str, default)) or "none"
    return str(default) if default != "" else "none"


def _metavar(f: dataclasses.Field, choices: Sequence[str] | None) -> str | None:
    if choices:
        return None
    if str(f.type).startswith("tuple"):
        return "W,W,..."
    return {"int": "INT", "float": "X"}.get(str(f.type), "STR")


def smoke_test_warning(name: str, checkpoint: Path | str | None) -> str | None:
    """A warning when ``checkpoint`` is a vision run trained on the ``ci`` preset's budget (or
    less): its weights show the pipeline runs, they do not fly a swarm."""
    from vgai_agent.architectures import is_vision

    if checkpoint is None or not is_vision(name):
        return None
    path = Path(checkpoint) / "config.json"
    try:
        train = json.loads(path.read_text())["train"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError):
        return None
    from vgai_train.config import preset

    ci = preset("ci", name)[1]
    if train.get("updates", ci.updates + 1) <= ci.updates and train.get(
            "n_expert", ci.n_expert + 1) <= ci.n_expert:
        return (f"warning: {checkpoint} is a ci-preset {name} checkpoint: smoke test weights, "
                f"not a trained controller (train with --preset paper for one)")
    return None


def warn_smoke_test(name: str, checkpoint: Path | str | None) -> None:
    """Print ``smoke_test_warning`` to stderr, if there is one."""
    if (msg := smoke_test_warning(name, checkpoint)) is not None:
        print(msg, file=sys.stderr)


def resolve_controller_args(args: argparse.Namespace, comm: str) -> None:
    """Rewrite ``args.controller`` / ``args.checkpoint`` in place to (registered architecture,
    checkpoint DIR or None) by ``vgai_agent.zoo.resolve_controller``, once, right after parsing:
    the world (which renders for the checkpoint), the agent hosts and ``--check`` then see the
    same weights, and child command lines carry the explicit pair."""
    from vgai_agent.architectures import learned_names
    from vgai_agent.zoo import resolve_controller

    args.controller, args.checkpoint = resolve_controller(args.controller, args.checkpoint, comm,
                                                          learned_names())


CONTROLLER_HELP = ("a registered controller (local, a learned architecture such as vis-grnn, "
                   "...) or a shipped checkpoint's name (vis-grnn-disk)")
CHECKPOINT_HELP = ("a learned controller's weights: a vgai train output DIR or a shipped "
                   "checkpoint's name (checkpoints/<name>); without it a learned controller "
                   "flies the shipped one of its architecture and --comm; '' means none")


def add_controller_args(p: argparse.ArgumentParser, default: str | None, *,
                        many: bool = False, controller_help: str = "",
                        checkpoint_help: str = "") -> None:
    """``--controller`` and ``--checkpoint``, the one definition every command that flies (or
    names) a controller uses: the same spelling, value types and base help; a command gives
    only its ``default`` and a sentence on what the controller does there.

    ``many=False``: one controller, ``args.controller`` the name (``default``, may be None),
    ``args.checkpoint`` a Path or None. ``many=True``: a comma list (``controller_pairs``
    splits it) and ``--checkpoint`` repeated, ``args.checkpoint`` a list of Paths in the order
    given. A checkpoint is kept as written (``zoo.checkpoint_spec``: '' is none, as compose
    passes an unset knob) and resolved where it is used, so command lines parse anywhere."""
    from vgai_agent.zoo import checkpoint_spec

    shown = "" if default is None else f" (default {default})"
    what = ("comma list of controllers, each " if many else "") + CONTROLLER_HELP
    p.add_argument("--controller", default=default, metavar="NAMES" if many else "NAME",
                   help=f"{what}{shown}" + (f"; {controller_help}" if controller_help else ""))
    if many:
        p.add_argument("--checkpoint", type=checkpoint_spec, action="append", default=[],
                       metavar="DIR|NAME",
                       help=f"{CHECKPOINT_HELP}; repeat it, one per learned controller in the "
                            f"order --controller lists them"
                            + (f"; {checkpoint_help}" if checkpoint_help else ""))
    else:
        p.add_argument("--checkpoint", type=checkpoint_spec, default=None, metavar="DIR|NAME",
                       help=CHECKPOINT_HELP + (f"; {checkpoint_help}" if checkpoint_help
                                               else ""))


def controller_pairs(args: argparse.Namespace) -> list[tuple[str, Path | None]]:
    """(name, checkpoint or None) per controller of a ``many`` ``--controller`` list: the
    repeated ``--checkpoint``s go to the learned names in order, and a learned name left
    without one gets None (``make_controller`` then flies the shipped default). ConfigError for
    an empty list, a name listed twice, or a checkpoint left over."""
    from vgai_agent.architectures import learned_names

    names = [s.strip() for s in args.controller.split(",") if s.strip()]
    if not names:
        raise ConfigError("--controller is empty; name at least one, e.g. centralized,local")
    if len(set(names)) != len(names):
        raise ConfigError(f"--controller lists a name twice: {names}")
    checkpoints = [c for c in args.checkpoint if c is not None]
    pairs = [(name, checkpoints.pop(0) if name in learned_names() and checkpoints else None)
             for name in names]
    if checkpoints:
        raise ConfigError(f"{len(checkpoints)} --checkpoint left over with no learned controller")
    return pairs


def add_defence_args(p: argparse.ArgumentParser) -> None:
    """``--trim K`` and ``--clip-registers``, the one definition of the learned controllers'
    defences against lying neighbours (issue 32; docs/RUNTIME.md, "Trust model") for every
    command that flies one. Both off by default: every shipped number is without them.
    ``defence_options`` checks them against the controllers and makes the ``make_controller``
    options."""
    g = p.add_argument_group("defences against lying neighbours (learned controllers only)")
    g.add_argument("--trim", type=trim_count, default=0, metavar="K",
                   help="trimmed neighbour aggregation: every sum over neighbours (the "
                        "perfect-state features and the register fold) drops, per coordinate, "
                        "the K largest and K smallest terms and takes |N_i| times the mean of "
                        "the rest, so up to K liars per neighbourhood move it by at most the "
                        "honest terms' spread (vgai_agent.aggregation; default 0: the plain "
                        "sum)")
    g.add_argument("--clip-registers", action=argparse.BooleanOptionalAction, default=False,
                   help="clip each received message's learned registers into the "
                        "checkpoint's register_bounds.json (the range its messages took on "
                        "its training seeds), else into the architecture's bounds (default: "
                        "off)")


def trim_count(text: str) -> int:
    """argparse type of ``--trim``: a whole number >= 0."""
    v = integer(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give 0 (the plain sum) or how many "
                                         f"extreme neighbour terms to drop at each end, e.g. 1")
    return v


def defence_options(args: argparse.Namespace, names: Sequence[str]) -> dict[str, Any]:
    """The ``make_controller`` options of ``--trim`` / ``--clip-registers`` ({} when neither is
    given), for the learned controllers among ``names`` (``is_learned``: a command building
    several applies them to those only). ConfigError, naming the flags, when they are given
    and no controller of ``names`` is learned: the defences act on a GNN's sums over
    neighbours, which the others do not have."""
    opts: dict[str, Any] = {}
    if getattr(args, "trim", 0):
        opts["trim"] = args.trim
    if getattr(args, "clip_registers", False):
        opts["clip_registers"] = True
    from vgai_agent.registry import is_learned

    if opts and not any(is_learned(n) for n in names):
        flags = " ".join(f"--trim {v}" if k == "trim" else "--clip-registers"
                         for k, v in opts.items())
        raise ConfigError(f"{flags}: {', '.join(names)} is no learned controller; the "
                          f"defences act on a GNN's sums over neighbours: fly dagnn, grnn, "
                          f"vis-dagnn, vis-grnn or a shipped checkpoint, or drop {flags}")
    return opts



DEFAULT_FOXGLOVE_PORT = 8765
"""Foxglove's default WebSocket port (``foxglove_live.DEFAULT_PORT``, repeated here so that
building a parser imports no recording module; a test keeps the two equal)."""


def integer(text: str) -> int:
    """argparse type of the config's int fields: an integer, also written 1e8 or 1_000 (a
    count like --n 1e8 then reaches the memory estimate instead of a type error); a value
    with a fraction is refused."""
    try:
        return int(text)
    except ValueError:
        pass
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: use an integer, e.g. 100") from None
    if not math.isfinite(v) or v != int(v):
        raise argparse.ArgumentTypeError(f"{text!r}: use a whole number, e.g. 100")
    return int(v)


def tcp_port(text: str) -> int:
    """argparse type: a TCP port, 0-65535 (0: the system picks a free one)."""
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port < 65536:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port (0-65535; 0: a free one)")
    return port


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (durations)."""
    v = non_negative_float(text)
    if v == 0:
        raise argparse.ArgumentTypeError(f"{text!r}: use a number > 0")
    return v


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0 (tolerances, timeouts)."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: use a number, e.g. 1e-6") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{text!r}: use a finite number >= 0")
    return v
