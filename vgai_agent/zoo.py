"""The model zoo: trained controllers shipped in the repository, loadable by name.

Layout: ``checkpoints/<name>/`` at the repository root (or ``$VGAI_CHECKPOINTS/<name>/``, as in
the container image), one folder per controller:

- ``model.pt``: the weights (a state_dict; floating tensors stored in half precision when
  that leaves the evaluation unchanged within the tolerance the card states);
- ``config.json``: the training run's resolved config (``flock``, ``train``, ``render``,
  ``image_shape``), exactly as ``vgai train`` wrote it;
- ``card.json`` and ``README.md``: the training command, seed, wall time, machine, and the
  held-out result table the checkpoint earned (``vgai_train.ship`` writes them).

Names are ``<arch>-<comm>`` (``vis-grnn-disk``, ``dagnn-knn``, ...), or ``<arch>-<comm>-<variant>``
for another training of the same architecture (``grnn-disk-loss50``: fine-tuned under packet
loss; never a default). ``--checkpoint`` accepts a
name or a directory; a learned controller named without a checkpoint uses the shipped one for
its architecture and the run's link model (``default_checkpoint``). Pure pathlib/json: the agent
host resolves names without loading any engine.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from vgai_world.core.config import ConfigError
from vgai_world.core.topology import DISK

ENV = "VGAI_CHECKPOINTS"
"""Environment variable naming the zoo folder (overrides the repository's ``checkpoints/``); an
os.pathsep-separated list is searched in order (the image: ``/checkpoints:/app/checkpoints``,
a mounted folder before the shipped one)."""


def zoo_dirs() -> list[Path]:
    """Every zoo folder, first match wins: the entries of $VGAI_CHECKPOINTS, else ``zoo_dir()``."""
    dirs = [Path(d) for d in os.environ.get(ENV, "").split(os.pathsep) if d]
    return dirs or [zoo_dir()]


def zoo_dir() -> Path:
    """Where shipped checkpoints live (``vgai_train.ship`` writes here): the first entry of
    $VGAI_CHECKPOINTS, else the source tree's checkpoints/, else ./checkpoints."""
    dirs = [d for d in os.environ.get(ENV, "").split(os.pathsep) if d]
    if dirs:
        return Path(dirs[0])
    repo = Path(__file__).resolve().parents[1] / "checkpoints"
    return repo if repo.is_dir() else Path.cwd() / "checkpoints"


def shipped() -> dict[str, Path]:
    """name -> folder of every shipped checkpoint (a folder with card.json and model.pt), over
    ``zoo_dirs()`` (an earlier folder's checkpoint shadows a later one of the same name)."""
    out: dict[str, Path] = {}
    for root in zoo_dirs():
        if not root.is_dir():
            continue
        for p in sorted(root.iterdir()):
            if (p / "card.json").is_file() and (p / "model.pt").is_file():
                out.setdefault(p.name, p)
    return dict(sorted(out.items()))


def resolve(value: str | Path) -> Path:
    """A checkpoint directory from a directory path or a shipped checkpoint's name."""
    path = Path(value)
    if path.is_dir():
        return path
    zoo = shipped()
    if str(value) in zoo:
        return zoo[str(value)]
    known = ", ".join(zoo) or f"none in {os.pathsep.join(map(str, zoo_dirs()))}"
    raise ConfigError(f"checkpoint {str(value)!r}: no such directory and no shipped checkpoint of "
                      f"that name (shipped: {known}); pass a vgai train output DIR or a name")


def checkpoint_arg(value: str) -> Path | None:
    """argparse ``type=`` for --checkpoint: a shipped name or a directory, checked at once; ''
    means none (compose passes an unset knob that way)."""
    if not value:
        return None
    try:
        return resolve(value)
    except ConfigError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def checkpoint_spec(value: str) -> Path | None:
    """argparse ``type=`` for the runtime commands' --checkpoint: the DIR or name as given,
    resolved (``resolve``) where it is used, so command lines parse anywhere; '' means none."""
    return Path(value) if value else None


def default_checkpoint(arch: str, comm: str) -> Path:
    """The shipped checkpoint a learned controller named without --checkpoint uses."""
    name = f"{arch}-{comm}"
    zoo = shipped()
    if name in zoo:
        return zoo[name]
    raise ConfigError(f"controller {arch!r} is learned and no checkpoint {name!r} is shipped "
                      f"(shipped: {', '.join(zoo) or 'none'}); pass --checkpoint NAME or a "
                      f"vgai train output DIR")


def read_config(checkpoint: Path) -> dict[str, Any]:
    """A checkpoint's config.json, with a clear error when it is missing or not JSON."""
    path = Path(checkpoint) / "config.json"
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{checkpoint}: no config.json (not a vgai train output directory)"
                          ) from None
    except (OSError, json.JSONDecodeError) as e:
        raise ConfigError(f"{path}: unreadable ({e}); restore it from the run or retrain"
                          ) from None
    if not isinstance(meta, dict) or not isinstance(meta.get("train"), dict) \
            or "arch" not in meta["train"]:
        raise ConfigError(f"{path}: not a vgai train config (needs a 'train' section with "
                          f"'arch')")
    return meta


def arch_of(checkpoint: Path) -> str:
    """The architecture a checkpoint was trained as (its config's train.arch)."""
    return str(read_config(checkpoint)["train"]["arch"])


def trained_differently(meta: dict[str, Any], flock: dict[str, Any],
                        render: dict[str, Any] | None = None) -> list[str]:
    """Settings that differ between a checkpoint's training run and this run: N, steps, the
    link model (comm, radius / k_nn), the setting (dynamics) and, for vision, the camera
    image size."""
    trained = meta.get("flock") or {}
    keys = ["n", "steps", "comm", "radius" if flock.get("comm") == DISK else "k_nn"]
    out = [f"{k}: trained {trained.get(k)!r}, now {flock.get(k)!r}" for k in keys
           if k in trained and k in flock and trained[k] != flock[k]]
    # written only outside the paper setting (FlockConfig.to_dict), so a missing key is 'paper'
    if trained and trained.get("dynamics", "paper") != flock.get("dynamics", "paper"):
        out.append(f"dynamics: trained {trained.get('dynamics', 'paper')!r}, now "
                   f"{flock.get('dynamics', 'paper')!r}")
    if render and meta.get("render"):
        for k in ("width", "height", "gray"):
            if k in render and meta["render"].get(k) != render[k]:
                out.append(f"render.{k}: trained {meta['render'].get(k)!r}, now {render[k]!r}")
    return out


def resolve_controller(name: str, checkpoint: str | Path | None, comm: str,
                       learned: tuple[str, ...]) -> tuple[str, Path | None]:
    """(registered controller name, checkpoint DIR or None) for a command line's
    ``--controller NAME [--checkpoint X]``: a shipped checkpoint's name becomes its
    architecture and folder; a learned architecture without a checkpoint gets the shipped
    default for ``comm``. The world, the agent hosts and ``swarm --check`` call this, so they
    all load (and render for) the same weights."""
    if name not in learned and name in shipped():
        if checkpoint is not None:
            raise ConfigError(f"controller {name!r} is a shipped checkpoint already; drop its "
                              f"--checkpoint {checkpoint}")
        path = shipped()[name]
        return arch_of(path), path
    if name in learned:
        return name, resolve(checkpoint) if checkpoint is not None else \
            default_checkpoint(name, comm)
    return name, None if checkpoint is None else resolve(checkpoint)
