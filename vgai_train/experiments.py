"""The paper's tables as data, and the runner that fills them in (``vgai experiment``).

A table (``TABLES``) is a list of columns (one swept value: K - 1, F, v_init, R, K_NN; for the
image-condition Tables VIII and IX a rendering condition, run by ``vgai_train.image_tables``) per
link model, and rows (controllers). Every cell is one controller under one (setting, link
model, value) configuration: ``centralized`` and ``local`` need no training; a learned cell
uses, in order,

1. a shipped checkpoint (``checkpoints/<arch>-<comm>``) whose training config is the cell's
   (the default column of the paper setting), with its card's numbers where the card was
   scored on the same seeds and config (the vision ones: re-rendering 20 episodes costs ~10
   minutes a controller here);
2. a shipped cell, ``checkpoints/experiments/<setting>/<cell key>/`` (a finished run's
   config and fp32 weights, copied there by ``--ship``; only models of at most ``SHIP_LIMIT``
   bytes ship, so the GRNN and CNN + GRNN cells are in the box and the DAGNN cells' 4 x 1024
   MLPs are reproduced by the command);
3. a finished run in ``runs/experiments/<setting>/<cell key>/`` (trained by an earlier call;
   a cell's key names its arch, link model, non-default values and update budget, so one run
   serves every table that has the cell, e.g. the default column of Tables II, IV and V);
4. otherwise it trains that run (``vgai_train.trainer.train_run``: resumable, so an
   interrupted call continues where it stopped) at ``budget`` updates per phase, if the row is
   trainable in this call (perfect-state rows by default; vision rows only with
   ``train_vision``), else the cell stays empty with the reason.

Each column is then evaluated on the held-out seeds (centralized, the normaliser, and every
row with a controller), and results are cached per (config, controller, weights, seeds) in
``runs/experiments/<setting>/eval/``, so columns shared between tables are scored once. The
weights enter the cache key by the hash of their file, not their path: a shipped cell and the
run it was copied from are the same weights and share their scores.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vgai_train.cluster import Cluster, run_tasks
from vgai_train.config import TrainConfig, preset
from vgai_world.core.config import DYNAMICS, ConfigError, FlockConfig

log = logging.getLogger(__name__)

ROW_NAMES = {"local": "Position-based", "dagnn": "DAGNN", "grnn": "GRNN",
             "vis-dagnn": "VGAI (CNN + DAGNN)", "vis-grnn": "VGAI (CNN + GRNN)",
             "vgg-dagnn": "VGAI (VGG + DAGNN)", "vgg-grnn": "VGAI (VGG + GRNN)",
             "det-dagnn": "VGAI (detector + DAGNN)", "det-grnn": "VGAI (detector + GRNN)"}
"""Row names; Table IX's DroNet rows are the vis-* rows (DroNet is the default CNN)."""
LEARNED_ROWS = ("dagnn", "grnn", "vis-dagnn", "vis-grnn")
SHIP_LIMIT = 2 << 20
"""Largest model.pt (bytes) that ``--ship`` copies into the repository: a perfect-state GRNN
cell is 0.35 MB and a VGAI (CNN + GRNN) cell 1.5 MiB, so both ship; a DAGNN cell is 12.7 MB
(26 of them would be a third of a GB of git history)."""
CELLS_DIR = "experiments"
"""Subfolder of the zoo (``checkpoints/``) that holds the shipped cells, per setting."""
FULL_BUDGET = 2000
"""Updates per phase of the shipped perfect-state checkpoints (TrainConfig.updates)."""
ARCH_TRAIN: dict[str, dict[str, Any]] = {"grnn": {"hidden": 128, "readout": (128,)}}
"""Per-architecture training overrides on the paper preset: the shipped GRNNs' H = 128 and
128-unit readout (RESULTS.md: better than the paper-literal H = 64, linear C), so a trained
cell and the shipped default of the same row are the same model."""
CNN_FROM = {"vis-dagnn": "vis-grnn", "vgg-dagnn": "vgg-grnn"}
"""Row -> the row of the same column whose CNN (and feature norm) a cell starts from
(``init_cnn``), in Tables II-VI and IX (there the DroNet CNN + DAGNN's plain column is the
shipped privileged recipe, which learns from scratch, so Table IX warm-starts only where
``image_tables`` says). A CNN + DAGNN trained end to end from scratch never learns: its 4 x
1024 ReLU MLP dies in the first ~300 updates while the CNN has nothing to offer yet
(RESULTS.md, "why the first runs collapsed"); started from the CNN + GRNN's CNN it trains end
to end as the paper's does. The paper trains each from scratch; this warm start is our
deviation, named in the cell's config (``init_cnn``)."""


@dataclass(frozen=True)
class Table:
    """One of the paper's tables: a swept parameter, its values, the link models it has and
    the paper's numbers (row -> one number per value, None where the paper has '---')."""

    name: str
    title: str
    param: str
    """Column label, as the paper writes it."""
    values: tuple[float | str, ...]
    comms: tuple[str, ...]
    rows: tuple[str, ...]
    paper: dict[str, dict[str, tuple[float | str | None, ...]]]
    """comm -> row -> the paper's normalized costs, one per value."""
    applies_to: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Row -> the values where the row exists (default: all); e.g. Table III's perfect-state
    rows only at F = 6."""
    note: str = ""
    eval_only: bool = False
    """The swept value is a test-time condition (Table VII's N'): learned cells are trained in
    the paper preset's config and only evaluated at the column's value."""
    render_param: str = ""
    """A RenderConfig field the columns set (Tables VIII 'degrade', IX 'env'): an
    image-condition table, run by ``vgai_train.image_tables``."""
    labels: dict[Any, str] = field(default_factory=dict)
    """Column value -> header (default: 'param = value')."""
    fixed: dict[str, str] = field(default_factory=dict)
    """Row -> the shipped checkpoint (``<name>-<comm>``) every column uses (Table VIII)."""

    def overrides(self, value: float, row: str) -> tuple[dict[str, Any], dict[str, Any]]:
        """(flock, train) overrides of a cell of column ``value``."""
        if self.name == "II":
            return {}, {"taps": int(value) + 1}
        if self.name == "III":
            return {}, ({"features": int(value)} if row.startswith("vis-") else {})
        if self.name == "IV":
            return {"v_init": float(value)}, {}
        if self.name == "V":
            return {"radius": float(value)}, {}
        if self.name == "VI":
            return {"k_nn": int(value)}, {}
        if self.name == "VII":
            return {"n": int(value)}, {}
        if self.render_param:  # image tables: the column is a rendering condition
            return {}, {}
        raise ConfigError(f"table {self.name}: no parameter mapping")

    def has(self, row: str, value: float | str) -> bool:
        return value in self.applies_to.get(row, self.values)

    def render(self, value: float | str) -> dict[str, Any]:
        """RenderConfig overrides of column ``value`` ({} for a clean, plain column)."""
        if not self.render_param or value in ("none", "plain"):
            return {}
        return {self.render_param: value}

    def only(self, text: str) -> Table:
        """This table restricted to the columns a comma list names (``--columns``: '2',
        '1,2', 'mountain'), the paper's numbers with them; a ConfigError names the columns
        there are when one is not."""
        picked = []
        for s in (s.strip() for s in text.split(",") if s.strip()):
            match = [v for v in self.values if str(v) == s or (
                not isinstance(v, str) and _is_number(s) and float(v) == float(s))]
            if not match:
                raise ConfigError(f"--columns {text!r}: table {self.name} has no column {s!r}; "
                                  f"its columns are {', '.join(map(str, self.values))}")
            picked += [v for v in match if v not in picked]
        if not picked:
            raise ConfigError(f"--columns {text!r}: name at least one of "
                              f"{', '.join(map(str, self.values))}")
        keep = [j for j, v in enumerate(self.values) if v in picked]
        paper = {c: {r: tuple(nums[j] for j in keep) for r, nums in rows.items()}
                 for c, rows in self.paper.items()}
        return dataclasses.replace(self, values=tuple(self.values[j] for j in keep),
                                   paper=paper)

    def label(self, value: float | str) -> str:
        return self.labels.get(value) or (f"{self.param} = {value:g}"
                                          if isinstance(value, float | int) else str(value))


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _same(*xs: float) -> tuple[float, ...]:
    return tuple(xs)


_STATE_NOTE = ("The position-based and perfect-state rows see no images, so one score (the "
               "setting's default cell, evaluated without rendering) stands in every column.")

TABLES: dict[str, Table] = {t.name: t for t in (
    Table("II", "Number of communication exchanges K - 1 (F = 24, v_init = 3 m/s)", "K - 1",
          (1, 2, 3), ("disk", "knn"), ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {"disk": {"local": _same(4.13, 4.13, 4.13), "dagnn": (2.14, 1.82, 1.70),
                    "grnn": (1.99, 1.79, 1.66), "vis-dagnn": (2.67, 2.46, 2.26),
                    "vis-grnn": (2.55, 2.33, 2.24)},
           "knn": {"local": _same(4.13, 4.13, 4.13), "dagnn": (2.15, 1.88, 1.61),
                   "grnn": (2.13, 1.78, 1.55), "vis-dagnn": (2.66, 2.40, 2.24),
                   "vis-grnn": (2.46, 2.33, 2.21)}},
          note="The paper gives one position-based cost, 4.13, for every K (its caption)."),
    Table("III", "Feature size F (K = 4)", "F", (6, 12, 24), ("disk", "knn"),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {"disk": {"local": _same(3.97, 3.97, 3.97), "dagnn": (1.70, None, None),
                    "grnn": (1.66, None, None), "vis-dagnn": (2.37, 2.38, 2.26),
                    "vis-grnn": (2.31, 2.26, 2.24)},
           "knn": {"local": _same(3.97, 3.97, 3.97), "dagnn": (1.61, None, None),
                   "grnn": (1.55, None, None), "vis-dagnn": (2.29, 2.26, 2.24),
                   "vis-grnn": (2.23, 2.23, 2.21)}},
          applies_to={"dagnn": (6,), "grnn": (6,)},
          note="Perfect-state controllers always see the 6 exact features (the paper's F = 6 "
               "column); the position-based cost is the caption's 3.97."),
    Table("IV", "Maximum initial velocity v_init (m/s)", "v_init", (1.0, 2.0, 3.0),
          ("disk", "knn"), ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {"disk": {"local": (3.36, 3.57, 4.32), "dagnn": (1.58, 1.63, 1.70),
                    "grnn": (1.55, 1.61, 1.66), "vis-dagnn": (1.97, 2.10, 2.26),
                    "vis-grnn": (1.98, 2.08, 2.24)},
           "knn": {"local": (3.36, 3.57, 4.32), "dagnn": (1.54, 1.61, 1.61),
                   "grnn": (1.48, 1.52, 1.55), "vis-dagnn": (1.88, 2.11, 2.24),
                   "vis-grnn": (1.86, 2.04, 2.21)}},
          note="Learned controllers are trained at the column's v_init."),
    Table("V", "Disk radius R (m)", "R", (1.0, 1.5, 2.0), ("disk",),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {"disk": {"local": (4.58, 3.93, 2.57), "dagnn": (1.95, 1.70, 1.59),
                    "grnn": (1.90, 1.61, 1.54), "vis-dagnn": (2.65, 2.26, 1.77),
                    "vis-grnn": (2.51, 2.24, 1.67)}}),
    Table("VI", "Number of KNN neighbours K_NN", "K_NN", (7, 10, 15), ("knn",),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {"knn": {"local": (4.58, 3.93, 2.57), "dagnn": (1.82, 1.61, 1.49),
                   "grnn": (1.79, 1.55, 1.40), "vis-dagnn": (2.49, 2.24, 1.73),
                   "vis-grnn": (2.44, 2.21, 1.59)}},
          note="The paper's position-based row repeats Table V's numbers."),
    Table("VII", "Generalization to larger teams N' (trained at N = 50)", "N'", (50, 60, 75),
          ("disk",), ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {"disk": {"local": (None,) * 3, "dagnn": (None,) * 3, "grnn": (None,) * 3,
                    "vis-dagnn": (2.24, 2.28, 2.41), "vis-grnn": (2.26, 2.42, 2.66)}},
          eval_only=True,
          note="The paper gives only the VGAI rows; every learned cell is the N = 50 one."),
    Table("VIII", "Visual degradation at test time (trained on clean images)", "input",
          ("none", "noise", "blur", "blur_scaled"), ("disk",),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn"),
          {"disk": {"local": (None,) * 4, "dagnn": (None,) * 4, "grnn": (None,) * 4,
                    "vis-dagnn": (2.26, 2.36, 2.54, 2.54),
                    "vis-grnn": (2.24, 2.33, 2.61, 2.61)}},
          eval_only=True, render_param="degrade", fixed={"vis-dagnn": "vis-dagnn",
                                                          "vis-grnn": "vis-grnn"},
          labels={"none": "clean", "noise": "noise N(0, 100)", "blur": "blur 5 × 5 px",
                  "blur_scaled": "blur scaled to the view"},
          note="The shipped VGAI checkpoints (`vis-dagnn-disk`: privileged-feature recipe, "
               "`vis-grnn-disk`: the paper's), trained on clean images. The paper's blur is a "
               "5 × 5 box on 144 × 256 cameras; at our 36 × 64 the same box spans 4× more of "
               "the view, so `blur_scaled` (the box's standard deviation × 36 / 144) is the "
               "column comparable with the paper's, whose number is shown under both. "
               + _STATE_NOTE),
    Table("IX", "Front-end (DroNet, VGG, detector) × environment", "environment",
          ("plain", "mountain"), ("disk",),
          ("local", "dagnn", "grnn", "vis-dagnn", "vis-grnn", "vgg-dagnn", "vgg-grnn",
           "det-dagnn", "det-grnn"),
          {"disk": {"local": _same(3.97, 3.97), "dagnn": (None, None), "grnn": (None, None),
                    "vis-dagnn": (2.26, "> 4"), "vis-grnn": (2.24, "> 4"),
                    "vgg-dagnn": (2.29, "> 4"), "vgg-grnn": (2.23, "> 4"),
                    "det-dagnn": (2.13, 2.89), "det-grnn": (2.07, 2.77)}},
          render_param="env", labels={"plain": "plain sky", "mountain": "mountain landscape"},
          note="The CNN rows are DroNet, the default CNN. The paper gives '> 4' (no number) "
               "for DroNet and VGG in the mountains, and 3.97 for the position-based "
               "controller. A VGAI cell is trained in its column's environment "
               "(`--train-vision`); where only the shipped plain-trained DroNet checkpoint "
               "exists its mountain cell is that checkpoint tested in the mountains (a "
               "transfer, marked). The detector rows' front-end is the frozen "
               "detector of `checkpoints/detector/` (docs/RENDERING.md). " + _STATE_NOTE),
)}


@dataclass
class Cell:
    """One (row, column) of a table under one link model."""

    row: str
    comm: str
    value: float | str
    ours: dict[str, Any] | None = None
    """Aggregate of the evaluation (normalized_mean, normalized_std, ...), or None."""
    paper: float | str | None = None
    source: str = ""
    """Where the controller came from: 'no training', 'shipped NAME', 'trained DIR', or why
    the cell is empty."""
    budget: int | None = None
    """Updates per training phase of the weights used (None: no training)."""
    checkpoint: str | None = None
    command: str | None = None
    """The command that trains this cell's weights, where it is not trained (image tables)."""
    cnn_from: str | None = None
    """The weights file its CNN started from (``CNN_FROM``), or None."""
    per_seed: list[dict[str, Any]] = field(default_factory=list)
    """One entry per training seed of a learned cell: {seed, checkpoint, source, ours}. The
    cell's ``ours`` combines those that have scores (``combine_seeds``); its ``source``,
    ``checkpoint`` and ``budget`` are the first seed's."""


def combine_seeds(aggs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One cell's aggregate over its training seeds: the mean of their means, their sample std
    (``seed_std``), the mean per-episode spread (``normalized_std``) and ``train_seeds`` = how
    many; a single seed's aggregate is returned as it is (``train_seeds`` = 1)."""
    import numpy as np

    if len(aggs) == 1:
        return {**aggs[0], "train_seeds": 1}
    means = [a["normalized_mean"] for a in aggs]
    out = {k: float(np.mean([a[k] for a in aggs])) for k in aggs[0]
           if all(isinstance(a.get(k), int | float) for a in aggs)}
    out.update(normalized_mean=float(np.mean(means)), seed_std=float(np.std(means, ddof=1)),
               seed_means=means, train_seeds=len(aggs))
    return out


def cell_configs(table: Table, dynamics: str, comm: str, value: float, row: str,
                 budget: int) -> tuple[FlockConfig, TrainConfig | None]:
    """The flock config a learned cell trains in (the column's, except for a test-time
    sweep: ``column_flock`` is then the one it is evaluated in) and, for learned rows, its
    training config: the paper preset with the column's overrides, ``ARCH_TRAIN``, ``budget``
    updates per phase, one thread and no built-in evaluation (the runner scores on its own
    seeds)."""
    fo, to = table.overrides(value, row)
    base, train, _ = preset("paper", row if row in LEARNED_ROWS else "dagnn", comm)
    flock = base.replace(dynamics=dynamics, **({} if table.eval_only else fo))
    if row not in LEARNED_ROWS:
        return column_flock(table, dynamics, comm, value), None
    train = dataclasses.replace(train, **ARCH_TRAIN.get(row, {}), **to, updates=budget,
                                threads=1, eval_seeds=0)
    return flock, train


def vision_render(train: TrainConfig, comm: str) -> dict[str, Any]:
    """Render overrides of a cell trained here: a vision cell renders as the shipped VGAI
    checkpoint of its row does (36 x 64 gray, not RenderConfig's 72 x 128 default), so a
    swept cell differs from the default column only in the swept value; {} otherwise."""
    from vgai_agent import zoo

    if not train.vision:
        return {}
    ckpt = zoo.shipped().get(f"{train.arch}-{comm}")
    if ckpt is None:
        return {}
    render = zoo.read_config(ckpt).get("render") or {}
    return {k: v for k, v in render.items() if k in ("width", "height", "gray")}


def column_flock(table: Table, dynamics: str, comm: str, value: float) -> FlockConfig:
    """The config a column is evaluated in."""
    fo, _ = table.overrides(value, "local")
    return preset("paper", "dagnn", comm)[0].replace(dynamics=dynamics, **fo)


def relative_path(path: Path) -> str:
    """``path`` relative to the working directory when it lies under it (a command line and a
    run's config that read the same from any checkout), else absolute."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def cell_key(flock: FlockConfig, train: TrainConfig, recipe: str = "paper") -> str:
    """Run folder name of a learned cell: arch, link model, the values that differ from the
    paper preset's, the update budget, then the training recipe unless it is the paper's and
    the training seed unless it is 0 (so the tables' seed-0 cells keep their names)."""
    base_flock, base_train, _ = preset("paper", train.arch, flock.comm)
    parts = [flock.comm, train.arch]
    for k in ("v_init", "radius", "k_nn", "n"):
        if getattr(flock, k) != getattr(base_flock, k):
            parts.append(f"{k}{getattr(flock, k):g}")
    for k in ("taps", "features"):
        if getattr(train, k) != getattr(base_train, k) and (k != "features" or train.vision):
            parts.append(f"{k}{getattr(train, k)}")
    parts.append(f"u{train.updates}")
    if recipe != "paper":
        parts.append(recipe)
    if train.seed:
        parts.append(f"seed{train.seed}")
    return "-".join(parts)


def _identity(train: dict[str, Any]) -> dict[str, Any]:
    from vgai_train.trainer import RUNTIME_ONLY

    keep = {k: v for k, v in train.items() if k not in RUNTIME_ONLY}
    keep["mlp"], keep["readout"] = list(keep.get("mlp", [])), list(keep.get("readout", []))
    return keep


def shipped_match(flock: FlockConfig, train: TrainConfig) -> Path | None:
    """The shipped checkpoint trained with exactly this cell's configs (training budget
    aside: a shipped one is the full-budget run of its cell), or None. Candidates:
    ``<arch>-<comm>``, then the variants ``<arch>-<comm>-*`` (e.g. ``vis-dagnn-disk-f12``,
    Table III's F = 12 cell)."""
    from vgai_agent import zoo

    zoo_ = zoo.shipped()
    name = f"{train.arch}-{flock.comm}"
    for cand in [name] + [k for k in zoo_ if k.startswith(name + "-")]:
        if cand in zoo_ and _same_training(zoo_[cand], flock, train):
            return zoo_[cand]
    return None


def _same_training(ckpt: Path, flock: FlockConfig, train: TrainConfig) -> bool:
    from vgai_agent import zoo

    meta = zoo.read_config(ckpt)
    mine = flock.to_dict()
    theirs = FlockConfig.from_dict(meta["flock"]).to_dict()
    mine.pop("seed", None)
    theirs.pop("seed", None)
    if mine != theirs:
        return False
    ignore = {"updates", "dagger_updates"}  # the budget: shipped runs are full-budget
    t_mine = {k: v for k, v in _identity(train.to_dict()).items() if k not in ignore}
    t_theirs = TrainConfig.from_dict(meta["train"]).to_dict()
    t_theirs = {k: v for k, v in _identity(t_theirs).items() if k not in ignore}
    # the vision recipes differ in ways the paper preset does not give (render size, frames,
    # aux losses): for vision rows the architecture, K, F, the training seed, the learning
    # rate schedule and the run the CNN started from (recipes.RECIPES) are what the cell asks
    # for; that run by its folder's name, however its path was written
    for t in (t_mine, t_theirs):
        t["cnn_from"] = Path(t["init_cnn"]).parent.name if t.get("init_cnn") else ""
    keys = (("arch", "taps", "features", "seed", "lr_schedule", "warmup", "cnn_from")
            if train.vision else tuple(t_mine))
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
    for name in ("config.json", "model.pt", "summary.json", "curve.csv"):
        if (run / name).is_file():
            shutil.copy2(run / name, tmp / name)
    tmp.rename(dest)  # all or nothing: a half-copied cell is never found
    log.info("shipped %s -> %s", run, dest)
    return dest


def weights_hash(checkpoint: str | None) -> str | None:
    """sha256 (16 hex digits) of a checkpoint's model.pt, None for no checkpoint."""
    if checkpoint is None:
        return None
    return hashlib.sha256((Path(checkpoint) / "model.pt").read_bytes()).hexdigest()[:16]


def _eval_key(flock: FlockConfig, name: str, checkpoint: str | None, seeds: Sequence[int],
              render: dict[str, Any] | None = None) -> str:
    # a training seed's row name (``row@seedS``) is a label: its weights' hash tells it apart
    doc = {"flock": flock.to_dict(), "controller": name.split("@")[0],
           "weights": weights_hash(checkpoint),
           "seeds": list(seeds)}
    if render:  # only image tables set it, so the other tables' cached keys stay valid
        doc["render"] = dict(sorted(render.items()))
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def cached_score(cache: Path, flock: FlockConfig, name: str, checkpoint: Path,
                 seeds: Sequence[int]) -> dict[str, Any] | None:
    """The aggregate a table's evaluation cached for these weights in this config on these
    seeds (``Runner.evaluate_column``), or None: lets ``ship`` reuse a table's scores."""
    path = Path(cache) / f"{_eval_key(flock, name, str(checkpoint), seeds)}.json"
    return json.loads(path.read_text())["aggregate"] if path.is_file() else None


class Runner:
    """Fills in tables for one setting (``dynamics``): trains what is missing, evaluates,
    caches. ``root``: runs/experiments (per-setting subfolders)."""

    def __init__(self, dynamics: str, root: Path, budget: int, seeds: Sequence[int],
                 train_rows: Sequence[str] = ("dagnn", "grnn"), rows: Sequence[str] | None = None,
                 comms: Sequence[str] | None = None, dry_run: bool = False,
                 ship: bool = False, cnn_budget: int | None = None,
                 train_seeds: Sequence[int] = (0,), recipe: str = "paper") -> None:
        from vgai_train.recipes import get_recipe

        if dynamics not in DYNAMICS:
            raise ConfigError(f"dynamics={dynamics!r}: use one of {DYNAMICS}")
        for name, b in (("budget", budget), ("cnn_budget", cnn_budget)):
            if b is not None and b < 1:
                raise ConfigError(f"{name}={b}: updates per training phase, at least 1")
        self.dynamics, self.budget, self.seeds = dynamics, budget, list(seeds)
        self.cnn_budget = cnn_budget or budget
        """Budget of the ``CNN_FROM`` cell a CNN + DAGNN cell starts its CNN from: a short
        DAGNN run can then start from a CNN that has learned (a CNN + GRNN's CNN learns only
        after a few hundred updates, RESULTS.md "VGG + GRNN, plain sky, at half the
        budget")."""
        self.root = Path(root) / dynamics
        self.train_rows, self.rows, self.comms = tuple(train_rows), rows, comms
        self.dry_run, self.ship = dry_run, ship
        if not train_seeds or any(not isinstance(t, int) or t < 0 for t in train_seeds):
            raise ConfigError(f"train_seeds={list(train_seeds)}: give training seeds >= 0, "
                              f"e.g. 0:3")
        self.train_seeds = list(dict.fromkeys(train_seeds))
        """Training seeds of every learned cell (TrainConfig.seed); each is a run of its own."""
        self.recipe = get_recipe(recipe)
        """The training recipe of the vision cells (``vgai_train.recipes``)."""
        self.shipped: list[str] = []
        """Cells this runner copied into the zoo (``ship``)."""
        self.trained: list[tuple[str, float]] = []
        """(run folder, wall seconds) of every run trained by this runner."""
        self.queue: list[TrainJob] | None = None
        """While ``run_on`` collects: the cells to train (each trained as a task), which a
        pass then only lists instead of training them one after the other."""

    # -- learned cells ----------------------------------------------------------------------
    def weights(self, flock: FlockConfig, train: TrainConfig, recipe: str | None = None
                ) -> tuple[Path | None, str, int | None]:
        """(checkpoint DIR or None, source, budget) of a learned cell trained under ``recipe``
        (default: this runner's; it names the run folder of a vision cell); trains it if
        allowed."""
        ckpt = shipped_match(flock, train)
        if ckpt is not None:
            return ckpt, f"shipped {ckpt.name}", _budget_of(ckpt)
        key = cell_key(flock, train, (recipe or self.recipe.name) if train.vision else "paper")
        cell = shipped_cell(self.dynamics, key)
        if cell is not None:
            return cell, f"shipped cell {key}", train.updates
        run = self.root / key
        if not (run / "model.pt").is_file():
            if train.arch not in self.train_rows:
                return None, "not trained (budget)", None
            if self.dry_run:
                return None, f"would train {run}", None
            if self.queue is not None:
                job = TrainJob(str(run), flock.to_dict(), train.to_dict(),
                               vision_render(train, flock.comm))
                if job not in self.queue:
                    self.queue.append(job)
                return None, f"to train {run}", None
            self.train_cell(run, flock, train)
        if self.ship and not self.dry_run:
            cell = ship_cell(run, self.dynamics, key)
            if cell is not None:
                self.shipped.append(str(cell))
                return cell, f"shipped cell {key}", train.updates
        return run, f"trained {run}", train.updates

    def train_cell(self, run: Path, flock: FlockConfig, train: TrainConfig,
                   render: dict[str, Any] | None = None) -> Path:
        """Train (or resume) one cell's run under its lock, recorded in ``trained``;
        ``render``: RenderConfig overrides, by default ``vision_render``'s."""
        from vgai_train.run_lock import RunLock
        from vgai_train.trainer import train_run

        if render is None:
            render = vision_render(train, flock.comm)
        log.info("training %s (%d updates per phase) ...", run, train.updates)
        t0 = time.monotonic()
        with RunLock(run):
            train_run(run, flock, train, render)
        wall = time.monotonic() - t0
        self.trained.append((str(run), wall))
        log.info("trained %s in %.0f s", run, wall)
        return run

    def cnn_warm_start(self, table: Table, comm: str, value: float, train: TrainConfig
                       ) -> tuple[TrainConfig, str]:
        """``train`` with its CNN started from the same column's ``CNN_FROM`` cell (that
        cell's weights as the table uses them, trained first where this call may), and ''; or
        ``train`` unchanged and why the cell stays empty."""
        if train.init_cnn or train.init_gnn:
            return train, ""
        src = CNN_FROM[train.arch]
        f, t = cell_configs(table, self.dynamics, comm, value, src, self.cnn_budget)
        assert t is not None
        # one front-end per column, shared by every training seed and recipe of the cell: the
        # paper-recipe CNN + GRNN cell of training seed 0
        ckpt, _, _ = self.weights(f, t, recipe="paper")
        if ckpt is None:
            return train, f"not trained (needs the column's {ROW_NAMES[src]} cell first)"
        return dataclasses.replace(train, init_cnn=relative_path(ckpt / "model.pt")), ""

    def seed_variants(self, flock: FlockConfig, train: TrainConfig
                      ) -> list[tuple[int, TrainConfig]]:
        """(training seed, config) of each run of a learned cell: ``train`` under this
        runner's recipe at each of its training seeds. A cell that is a shipped checkpoint
        under the paper's recipe retrains the checkpoint's own config (its budget and options)
        at the other seeds, so its seeds differ in the seed only."""
        from vgai_agent import zoo

        base = train
        shipped = shipped_match(flock, train)
        if shipped is not None and self.recipe.name == "paper":
            own = TrainConfig.from_dict(zoo.read_config(shipped)["train"])
            base = dataclasses.replace(own, threads=train.threads, eval_seeds=train.eval_seeds)
        base = self.recipe.apply(base)
        return [(s, dataclasses.replace(base, seed=s)) for s in self.train_seeds]

    # -- evaluation ------------------------------------------------------------------------
    def evaluate_column(self, flock: FlockConfig, ctrls: dict[str, Path | None],
                        render: dict[str, Any] | None = None,
                        arch_of: dict[str, str] | None = None) -> dict[str, dict[str, Any]]:
        """Aggregates per row for one column: cached ones read back, the rest evaluated
        together on the same initial states (the expert always runs as the normaliser).
        ``render``: RenderConfig overrides of the vision rows (env, degrade); ``arch_of``:
        the registered controller of a row whose name is not one (Table IX's)."""
        from vgai_agent.registry import make_controller
        from vgai_train.evaluate import evaluate

        cache = self.root / "eval"
        out: dict[str, dict[str, Any]] = {}
        todo: dict[str, Path | None] = {}
        for row, ckpt in ctrls.items():
            key = _eval_key(flock, row, str(ckpt) if ckpt else None, self.seeds, render)
            path = cache / f"{key}.json"
            if path.is_file():
                out[row] = json.loads(path.read_text())["aggregate"]
            else:
                todo[row] = ckpt
        if not todo or self.dry_run or self.queue is not None:
            return out
        built = [make_controller((arch_of or {}).get(row, row), flock, checkpoint=ckpt)
                 for row, ckpt in todo.items()]
        for c, row in zip(built, todo, strict=True):
            c.name = row
        sources = None
        if any(c.needs_images for c in built):
            from vgai_train.checkpoint import image_sources

            sources = image_sources(flock, built, env=(render or {}).get("env"),
                                    degrade=(render or {}).get("degrade"), keep_images=False)
        t0 = time.monotonic()
        sums = evaluate(flock, built, self.seeds, sources=sources)
        log.info("evaluated %s on %d seeds in %.0f s", ", ".join(todo), len(self.seeds),
                 time.monotonic() - t0)
        cache.mkdir(parents=True, exist_ok=True)
        for s in sums:
            agg = s.aggregate()
            ckpt = todo[s.name]
            key = _eval_key(flock, s.name, str(ckpt) if ckpt else None, self.seeds, render)
            (cache / f"{key}.json").write_text(json.dumps({
                "flock": flock.to_dict(), "controller": s.name, "render": render or {},
                "checkpoint": str(ckpt) if ckpt else None, "seeds": self.seeds,
                "aggregate": agg, "per_seed": [r.normalized for r in s.per_seed]}, indent=1))
            out[s.name] = agg
        return out

    # -- a table ---------------------------------------------------------------------------
    def run_on(self, table: Table, cluster: Cluster) -> list[Cell]:
        """``run``, with the cells to train trained as parallel tasks on ``cluster``: passes
        that only list what is missing, each followed by one wave of trainings (a CNN + DAGNN
        cell waits for the wave that trains the CNN + GRNN cell it starts from), then the
        table as ``run`` makes it. A cell trains as it would serially (its own config and
        threads; a resumed or finished run is picked up), so the table is the same; a task
        whose worker dies is retried and resumes from its run's last checkpoint."""
        if not cluster.enabled or self.dry_run:
            return self.run(table)
        while True:
            self.queue = []
            try:
                self.run(table)
                jobs = self.queue
            finally:
                self.queue = None
            if not jobs:
                return self.run(table)
            walls = run_tasks(train_task, jobs, cluster, f"train {len(jobs)} cells",
                              cpus=max(TrainConfig.from_dict(j.train).threads for j in jobs))
            self.trained += [(j.run, w) for j, w in zip(jobs, walls, strict=True)]

    def run(self, table: Table) -> list[Cell]:
        """Every cell of ``table`` (this runner's rows and link models), trained as allowed
        and evaluated."""
        if table.render_param:
            from vgai_train.image_tables import run_image_table

            return run_image_table(self, table)
        cells: list[Cell] = []
        comms = [c for c in table.comms if self.comms is None or c in self.comms]
        rows = [r for r in table.rows if self.rows is None or r in self.rows]
        for comm in comms:
            for j, value in enumerate(table.values):
                flock, _ = cell_configs(table, self.dynamics, comm, value, "local", self.budget)
                col: dict[str, Cell] = {}
                ctrls: dict[str, Path | None] = {}
                arch_of: dict[str, str] = {}
                cards: dict[str, dict[str, Any]] = {}
                for row in rows:
                    cell = Cell(row, comm, value, paper=table.paper[comm][row][j])
                    col[row] = cell
                    if not table.has(row, value):
                        cell.source = "n/a"
                        continue
                    if row == "local":
                        cell.source = "no training"
                        ctrls[row] = None
                        continue
                    f2, train = cell_configs(table, self.dynamics, comm, value, row,
                                             self.budget)
                    assert train is not None and (table.eval_only or f2 == flock)
                    shared = self.recipe.frontend_for(train, vision_render(train, comm))
                    if shared is not None:
                        train = dataclasses.replace(train, init_cnn=relative_path(shared))
                        cell.cnn_from = train.init_cnn
                    elif (row in CNN_FROM
                          and shipped_match(f2, self.recipe.apply(train)) is None):
                        train, why = self.cnn_warm_start(table, comm, value, train)
                        if why:
                            cell.source = why
                            continue
                        cell.cnn_from = train.init_cnn
                    for i, (seed, tr) in enumerate(self.seed_variants(f2, train)):
                        name = row if i == 0 else f"{row}@seed{seed}"
                        ckpt, source, budget = self.weights(f2, tr)
                        if i == 0:
                            cell.source, cell.budget = source, budget
                            cell.checkpoint = str(ckpt) if ckpt else None
                        card = (card_result(ckpt, flock, self.seeds)
                                if ckpt is not None and tr.vision else None)
                        if card is not None:
                            cards[name] = card
                            source += " (its card's evaluation)"
                            if i == 0:
                                cell.source = source
                        elif ckpt is not None:
                            ctrls[name] = ckpt
                            arch_of[name] = row
                        cell.per_seed.append({"seed": seed, "source": source,
                                              "checkpoint": relative_path(ckpt) if ckpt
                                              else None, "name": name})
                got = self.evaluate_column(flock, ctrls, arch_of=arch_of)
                got.update(cards)
                for row, cell in col.items():
                    for entry in cell.per_seed:
                        entry["ours"] = got.get(entry.pop("name"))
                    scored = [e["ours"] for e in cell.per_seed if e["ours"] is not None]
                    cell.ours = combine_seeds(scored) if scored else got.get(row)
                    cells.append(cell)
        return cells


@dataclass(frozen=True)
class TrainJob:
    """One cell to train, as a task: its run folder and configs (picklable, small)."""

    run: str
    flock: dict[str, Any]
    train: dict[str, Any]
    render: dict[str, Any] | None


def train_task(job: TrainJob) -> float:
    """Train (or resume) one cell under its run's lock (a task of ``Runner.run_on``); its wall
    seconds."""
    from vgai_train.run_lock import RunLock
    from vgai_train.trainer import train_run

    t0 = time.monotonic()
    with RunLock(Path(job.run)):
        train_run(Path(job.run), FlockConfig.from_dict(job.flock),
                  TrainConfig.from_dict(job.train), job.render)
    return time.monotonic() - t0


def _budget_of(ckpt: Path) -> int | None:
    try:
        return int(json.loads((ckpt / "config.json").read_text())["train"]["updates"])
    except (OSError, KeyError, ValueError, json.JSONDecodeError):
        return None


def _fmt(agg: dict[str, Any] | None) -> str:
    """'mean ± std over the episodes' of one training run; of several, 'mean ± std across the
    training seeds [n seeds; episodes ± the mean per-episode std]'."""
    if agg is None:
        return "—"
    n = agg.get("train_seeds", 1)
    if n > 1:
        return (f"{agg['normalized_mean']:.2f} ± {agg['seed_std']:.2f} [{n} seeds; episodes "
                f"± {agg['normalized_std']:.2f}]")
    return f"{agg['normalized_mean']:.2f} ± {agg['normalized_std']:.2f}"


def _training_note(table: Table, row_cells: dict[float | str, Cell]) -> str:
    """A row's training column: one budget label, or (when its columns differ) each label
    after the columns it holds for, in column order."""
    by_label: dict[str, list[str]] = {}
    for v in table.values:
        if row_cells[v].source != "n/a":
            by_label.setdefault(_budget_label(row_cells[v]), []).append(table.label(v))
    if len(by_label) <= 1:
        return next(iter(by_label), "")
    return "; ".join(f"{', '.join(cols)}: {label}" for label, cols in by_label.items())


def to_markdown(table: Table, dynamics: str, cells: Sequence[Cell], command: str,
                seeds: Sequence[int]) -> str:
    """The table as Markdown: per link model, one row per controller, ours (paper) per column,
    then where each learned cell's weights came from and their budget."""
    lines = [f"### Table {table.name}: {table.title} — setting `{dynamics}`", "",
             f"```bash\n{command}\n```", "",
             f"Normalized cost (mean ± std over seeds {seeds[0]}:{seeds[-1] + 1}), the paper's "
             f"number in parentheses. A cell trained from n > 1 training seeds shows the mean "
             f"and std across its seeds, then [n seeds; the per-episode std].", ""]
    for comm in dict.fromkeys(c.comm for c in cells):
        mine = [c for c in cells if c.comm == comm]
        lines += [f"**{comm}**", "",
                  "| controller | " + " | ".join(table.label(v) for v in table.values)
                  + " | training |",
                  "|---|" + "---|" * len(table.values) + "---|"]
        for row in dict.fromkeys(c.row for c in mine):
            rc = {c.value: c for c in mine if c.row == row}
            vals = []
            for v in table.values:
                c = rc[v]
                if c.source == "n/a":
                    vals.append("n/a" + (f" ({_paper(c.paper)})" if c.paper is not None
                                         else ""))
                    continue
                vals.append(_fmt(c.ours) + f" ({_paper(c.paper)})")
            lines.append(f"| {ROW_NAMES[row]} | " + " | ".join(vals) + " | "
                         + _training_note(table, rc) + " |")
        lines.append("")
    if table.note:
        lines += [table.note, ""]
    # a run that starts from another run's CNN comes after it
    todo = sorted((c for c in cells if c.command), key=lambda c: "--init-cnn" in c.command)
    if todo:
        lines += ["The command that trains each cell not trained here (what `--train-vision` "
                  "runs, on one core at `--budget 500`: ~15 min for a detector cell, ~20 min "
                  "for DroNet with bf16 on an AVX-512 BF16 CPU and ~50 min in fp32, VGG "
                  "~2.5x DroNet, ~3 h in fp32):", "", "```bash"]
        lines += [f"# {ROW_NAMES[c.row]}, {table.label(c.value)}\n{c.command}" for c in todo]
        lines += ["```", ""]
    return "\n".join(lines)


def _paper(v: float | str | None) -> str:
    """A paper's entry: a number, a bound the paper wrote as text ('> 4'), or '—'."""
    return "—" if v is None else v if isinstance(v, str) else f"{v:.2f}"


def _budget_label(c: Cell) -> str:
    if c.row == "local":
        return "none"
    if c.checkpoint is None:
        return "to train" if c.source.startswith("would train") else c.source
    kind = ("shipped cell" if c.source.startswith("shipped cell") else
            "shipped" if c.source.startswith("shipped") else "trained here")
    if len(c.per_seed) > 1:
        have = sum(e.get("ours") is not None for e in c.per_seed)
        kind += (f", {len(c.per_seed)} training seeds" if have == len(c.per_seed) else
                 f", {have} of {len(c.per_seed)} training seeds scored")
    if "transfer" in c.source:
        kind += ", trained on plain (transfer)"
    if c.cnn_from and Path(c.cnn_from).parent.parent.name == "frontends":
        kind += f", CNN from the shared front-end {Path(c.cnn_from).parent.name}"
    elif c.cnn_from and c.source.startswith(("trained", "shipped cell")):
        kind += f", CNN from {ROW_NAMES[CNN_FROM[c.row]]}"
        src_budget = _budget_of(Path(c.cnn_from).parent)
        if src_budget is not None and src_budget != c.budget:
            kind += f" at {src_budget} updates/phase"
    return f"{kind}, {c.budget} updates/phase" if c.budget else kind


def to_json(table: Table, dynamics: str, cells: Sequence[Cell], command: str,
            seeds: Sequence[int], budget: int, recipe: str = "paper") -> dict[str, Any]:
    return {"table": table.name, "title": table.title, "dynamics": dynamics,
            "command": command, "seeds": list(seeds), "budget_updates_per_phase": budget,
            "recipe": recipe,
            "param": table.param, "values": list(table.values),
            "cells": [{**dataclasses.asdict(c), "checkpoint": relative_path(Path(c.checkpoint))
                       if c.checkpoint else None} for c in cells]}


__all__ = ["TABLES", "Cell", "Runner", "Table", "cached_score", "cell_configs", "cell_key",
           "combine_seeds",
           "ship_cell",
           "shipped_cell", "to_json", "to_markdown"]
