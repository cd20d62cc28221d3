"""Weights the zoo already holds for a cell: a shipped checkpoint trained with exactly its
configs (``shipped_match``) and that checkpoint's card numbers, or a shipped cell
(``checkpoints/experiments/<setting>/<key>/``, ``ship_cell`` copies one there)."""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vgai_train.config import TrainConfig
from vgai_train.experiments.cells import budget_of
from vgai_world.core.config import FlockConfig

log = logging.getLogger(__name__)

SHIP_LIMIT = 2 << 20
"""Largest model.pt (bytes) that ``--ship`` copies into the repository: a perfect-state GRNN
cell is 0.35 MB and a VGAI (CNN + GRNN) cell 1.5 MiB, so both ship; a DAGNN cell is 12.7 MB
(26 of them would be a third of a GB of git history)."""
CELLS_DIR = "experiments"
"""Subfolder of the zoo (``checkpoints/``) that holds the shipped cells, per setting."""


STARTS = ("init_cnn", "init_gnn", "init_policy")
"""TrainConfig fields naming the weights a run started from."""


def by_start_names(train: dict[str, Any]) -> dict[str, Any]:
    """``train`` (a TrainConfig dict) with each start weights file (``STARTS``) named by its
    run's folder, however its path was written: a run started from a shipped copy of another
    run (``cell_runs.starts_in_zoo``) started from the same run."""
    return {k: (Path(v).parent.name if k in STARTS and v else v) for k, v in train.items()}


def _identity(train: dict[str, Any]) -> dict[str, Any]:
    from vgai_train.trainer import RUNTIME_ONLY

    keep = {k: v for k, v in train.items() if k not in RUNTIME_ONLY}
    keep["mlp"], keep["readout"] = list(keep.get("mlp", [])), list(keep.get("readout", []))
    return keep


def shipped_match(flock: FlockConfig, train: TrainConfig, any_seed: bool = False
                  ) -> Path | None:
    """The shipped checkpoint trained with exactly this cell's configs (training budget
    aside: a shipped one is the full-budget run of its cell), or None. A vision cell asked
    for more updates per phase than the checkpoint had is another run, not that checkpoint
    (``--budget 1000`` under a recipe shipped at 500 trains). Candidates:
    ``<arch>-<comm>``, then the variants ``<arch>-<comm>-*`` (e.g. ``vis-dagnn-disk-f12``,
    Table III's F = 12 cell). ``any_seed``: at whichever training seed it shipped (the one
    its validation chose), i.e. the shipped run of this cell's recipe."""
    from vgai_agent import zoo

    zoo_ = zoo.shipped()
    name = f"{train.arch}-{flock.comm}"
    for cand in [name] + [k for k in zoo_ if k.startswith(name + "-")]:
        if cand in zoo_ and _same_training(zoo_[cand], flock, train, any_seed) and not (
                train.vision and (budget_of(zoo_[cand]) or 0) < train.updates):
            return zoo_[cand]
    return None


def _same_training(ckpt: Path, flock: FlockConfig, train: TrainConfig,
                   any_seed: bool = False) -> bool:
    from vgai_agent import zoo

    meta = zoo.read_config(ckpt)
    mine = flock.to_dict()
    theirs = FlockConfig.from_dict(meta["flock"]).to_dict()
    mine.pop("seed", None)
    theirs.pop("seed", None)
    if mine != theirs:
        return False
    ignore = {"updates", "dagger_updates"}  # the budget: shipped runs are full-budget
    t_mine = by_start_names({k: v for k, v in _identity(train.to_dict()).items()
                             if k not in ignore})
    t_theirs = TrainConfig.from_dict(meta["train"]).to_dict()
    t_theirs = by_start_names({k: v for k, v in _identity(t_theirs).items() if k not in ignore})
    # the vision recipes differ in ways the paper preset does not give (render size, frames,
    # aux losses): for vision rows the architecture, K, F, the training seed, and what a
    # recipe (recipes.RECIPES) sets: the learning rate schedule, the runs the CNN and the
    # whole policy started from (by their folders' names, by_start_names), the episodes and
    # DAgger rounds, the augmentation
    keys = (("arch", "taps", "features", "seed", "lr_schedule", "warmup", "init_cnn",
             "init_policy", "n_expert", "n_dagger", "rounds", "beta", "augment", "augment_p",
             "augment_noise")
            if train.vision else tuple(t_mine))
    if any_seed:
        keys = tuple(k for k in keys if k != "seed")
    return all(t_mine.get(k) == t_theirs.get(k) for k in keys)


def card_result(ckpt: Path, flock: FlockConfig, seeds: Sequence[int]) -> dict[str, Any] | None:
    """A shipped checkpoint's own card numbers when they were scored on ``seeds`` in this
    column's config (N, link model, steps, paper setting), else None."""
    path = ckpt / "card.json"
    if not path.is_file() or flock.published:
        return None
    card = json.loads(path.read_text())
    ev = card.get("eval") or {}
    if (ev.get("seeds") != list(seeds) or ev.get("n") != flock.n or ev.get("comm") != flock.comm
            or ev.get("steps") != flock.steps):
        return None
    got = (ev.get("normalized_cost") or {}).get(ckpt.name)
    if not got:
        return None
    return {k: got[k] for k in ("normalized_mean", "normalized_std", "cost_mean",
                                "final_spread_mean", "converged_fraction") if k in got}


def shipped_cell(dynamics: str, key: str) -> Path | None:
    """The shipped cell ``<zoo>/experiments/<dynamics>/<key>/``, or None."""
    from vgai_agent import zoo

    for root in zoo.zoo_dirs():
        path = root / CELLS_DIR / dynamics / key
        if (path / "model.pt").is_file() and (path / "config.json").is_file():
            return path
    return None


def ship_cell(run: Path, dynamics: str, key: str, root: Path | None = None) -> Path | None:
    """Copy a finished run's config, weights (fp32, as trained: the table's numbers stay
    exactly reproducible) and training record into the zoo's cells; None when the model is
    larger than ``SHIP_LIMIT``. An existing shipped cell is left as it is."""
    import shutil

    from vgai_agent import zoo

    if (run / "model.pt").stat().st_size > SHIP_LIMIT:
        return None
    dest = (root or zoo.zoo_dir()) / CELLS_DIR / dynamics / key
    if (dest / "model.pt").is_file():
        return dest
    tmp = dest.with_name(dest.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name in ("config.json", "model.pt", "register_bounds.json", "summary.json",
                 "curve.csv"):
        if (run / name).is_file():
            shutil.copy2(run / name, tmp / name)
    tmp.rename(dest)  # all or nothing: a half-copied cell is never found
    log.info("shipped %s -> %s", run, dest)
    return dest

def seed_checkpoints(ckpt: Path, dynamics: str) -> dict[int, Path | None]:
    """Training seed -> weights of each run a shipped checkpoint's card records
    (``ship --record-seeds``; one seed, its own, where it records none): the checkpoint for
    the seed it shipped; for another, the shipped cell of its run's folder name
    (``checkpoints/experiments/<dynamics>/<name>/``, the copy ``--ship`` made, which every
    checkout has), else its run where this machine has it, else None (a 12.7 MB CNN + DAGNN
    seed lives in runs/ only)."""
    from vgai_agent import zoo

    card_path = ckpt / "card.json"
    card = json.loads(card_path.read_text()) if card_path.is_file() else {}
    rec = card.get("train_seeds")
    if not rec:
        return {int(zoo.read_config(ckpt)["train"]["seed"]): ckpt}
    out: dict[int, Path | None] = {}
    for seed, run in zip(rec["seeds"], rec["runs"], strict=True):
        path = Path(run)
        if seed == rec["chosen"]:
            out[seed] = ckpt
        else:
            out[seed] = shipped_cell(dynamics, path.name) or (
                path if (path / "model.pt").is_file() else None)
    return out


__all__ = ["CELLS_DIR", "SHIP_LIMIT", "STARTS", "by_start_names", "card_result",
           "seed_checkpoints", "ship_cell", "shipped_cell", "shipped_match"]
