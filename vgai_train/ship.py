"""Ship a finished training run into the model zoo (``checkpoints/<name>/``, vgai_agent.zoo).

    .venv/bin/python -m vgai_train.ship runs/vis-grnn-disk vis-grnn-disk \\
        --command "vgai train --arch vis-grnn ..." --recipe paper --seeds 1000:1020

With ``--seed-runs``, RUN and the given runs are the same recipe at other training seeds: each
is scored on the validation seeds (``trainer.VALIDATION_SEEDS``) and on the held-out seeds, the
one best on validation ships, and the card reports all of them: the held-out mean and std
across the training seeds beside the shipped run's per-episode spread.

Copies the run's config.json and register_bounds.json, stores the weights in half precision
when the held-out rollouts of the fp16 and the fp32 weights agree within ``--tolerance`` (else
in fp32), evaluates the
shipped weights on the held-out seeds beside the centralized expert and the position-based
controller, and writes ``card.json`` + ``README.md`` with the training command, seed, wall
time, machine and that result table. The same table comes back from
``vgai eval --controller centralized,local,<name> --seeds ...`` (tests/train/test_zoo.py
checks the shipped cards on a few of their seeds).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import os
import platform
import shutil
import sys
from pathlib import Path
from typing import Any

import torch

from vgai_agent.register_bounds import BOUNDS_FILE
from vgai_agent.registry import make_controller
from vgai_agent.zoo import read_config
from vgai_train.config import TrainConfig
from vgai_train.evaluate import ControllerSummary, evaluate
from vgai_world.core.config import ConfigError, FlockConfig, parse_index_list


def _seeds(spec: str) -> list[int]:
    try:
        return parse_index_list(spec, "seeds", "START:STOP, e.g. 1000:1020")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None

log = logging.getLogger(__name__)

MAX_BYTES = 10 * 1024 * 1024
"""Largest model.pt the zoo takes (git-friendly)."""


def half_state(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Floating tensors in fp16 (the loader's load_state_dict copies them back to fp32)."""
    return {k: v.half() if v.is_floating_point() else v for k, v in state.items()}


def machine() -> dict[str, Any]:
    """What trained / evaluated this: CPU model, cores, Python and torch versions."""
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "torch": torch.__version__, "platform": platform.platform()}


def _evaluate(cfg: FlockConfig, entries: list[tuple[str, str, Path | None]], seeds: list[int]
              ) -> list[ControllerSummary]:
    """Roll out (label, controller name, checkpoint) entries on the same seeds."""
    from vgai_train.checkpoint import make_images

    ctrls = [make_controller(n, cfg, checkpoint=c) for _, n, c in entries]
    for c, (label, _, _) in zip(ctrls, entries, strict=True):
        c.name = label
    sources = {c.name: (lambda c=c: make_images(c, cfg)) for c in ctrls if c.needs_images}
    return evaluate(cfg, ctrls, seeds, sources=sources)


def precision_check(src: Path, dest: Path, cfg: FlockConfig, seeds: list[int]
                    ) -> dict[str, Any]:
    """Normalized costs of the fp32 (run) and fp16 (shipped) weights on the same seeds."""
    arch = read_config(src)["train"]["arch"]
    res = _evaluate(cfg, [("fp32", arch, src), ("fp16", arch, dest)], seeds)
    fp32 = {r.seed: r.normalized for r in res[0].per_seed}
    fp16 = {r.seed: r.normalized for r in res[1].per_seed}
    diff = max(abs(fp32[s] - fp16[s]) / fp32[s] for s in seeds)
    log.info("%s: fp16 vs fp32 normalized cost, max relative difference %.2e", arch, diff)
    return {"seeds": seeds, "fp32": [fp32[s] for s in seeds], "fp16": [fp16[s] for s in seeds],
            "max_rel_diff": diff}


def result_table(summaries: list[ControllerSummary]) -> dict[str, Any]:
    return {s.name: {**s.aggregate(),
                     "per_seed": [round(r.normalized, 6) for r in s.per_seed]}
            for s in summaries}


def recipe_of(meta: dict[str, Any]) -> dict[str, Any]:
    """What two runs of one recipe at different training seeds share: a run's config.json
    (flock and train) less the seed and the thread count, with defaults filled in (a run
    written before a field existed is the same recipe) and the runs it started from by their
    folders' names (``experiments.shipped.by_start_names``)."""
    from vgai_train.experiments.shipped import by_start_names

    train = by_start_names(TrainConfig.from_dict(meta["train"]).to_dict())
    return {"flock": meta["flock"],
            "train": {k: v for k, v in train.items() if k not in ("seed", "threads")}}


def select_seed(runs: list[Path], seeds: list[int], validation: list[int] | None = None,
                cache: Path | None = None) -> tuple[Path, dict[str, Any]]:
    """The run of ``runs`` (one recipe, several training seeds) with the lowest mean normalized
    cost on the validation seeds, and the record of all of them: per run its training seed,
    validation and held-out (``seeds``) means, and the held-out mean and std across runs.
    ``cache``: a table's evaluation cache (``runs/experiments/<setting>/eval``) whose scores of
    these weights are reused; the rest are evaluated here."""
    import numpy as np

    from vgai_train.trainer import VALIDATION_SEEDS

    validation = list(validation or VALIDATION_SEEDS)
    if set(validation) & set(seeds):
        raise ConfigError(f"validation seeds {validation[0]}..{validation[-1]} overlap the "
                          f"held-out seeds: choose on seeds the report does not use")
    metas = [read_config(r) for r in runs]
    for r, m in zip(runs, metas, strict=True):
        if not (r / "model.pt").is_file():
            raise ConfigError(f"{r}: no model.pt (the run has not finished)")
        if recipe_of(m) != recipe_of(metas[0]):
            raise ConfigError(f"{r}: not the same recipe as {runs[0]} (its configs differ in "
                              f"more than the training seed)")
    train_seeds = [m["train"]["seed"] for m in metas]
    if len(set(train_seeds)) != len(runs):
        raise ConfigError(f"training seeds {train_seeds}: give runs of distinct seeds")
    cfg = FlockConfig.from_dict(metas[0]["flock"])
    arch = metas[0]["train"]["arch"]
    entries = [(f"seed{s}", arch, r) for s, r in zip(train_seeds, runs, strict=True)]
    val, test = (_means(cfg, arch, entries, on, cache) for on in (validation, seeds))
    best = int(np.argmin(val))
    record = {"runs": [str(r) for r in runs], "seeds": train_seeds,
              "validation_seeds": validation, "validation": val, "test": test,
              "test_mean": float(np.mean(test)),
              "test_std": float(np.std(test, ddof=1)) if len(test) > 1 else 0.0,
              "chosen": train_seeds[best]}
    log.info("training seeds %s: validation %s, held-out %s; shipping seed %d", train_seeds,
             [round(v, 3) for v in val], [round(t, 3) for t in test], train_seeds[best])
    return runs[best], record


def _means(cfg: FlockConfig, arch: str, entries: list[tuple[str, str, Path | None]],
           seeds: list[int], cache: Path | None) -> list[float]:
    """Mean normalized cost of each entry on ``seeds``: from ``cache`` where it holds them."""
    from vgai_train.experiments import cached_score, card_result

    got = {label: (card_result(run, cfg, seeds) if run is not None else None)
           or (cached_score(cache, cfg, arch, run, seeds) if cache else None)
           for label, _, run in entries}
    todo = [e for e in entries if got[e[0]] is None]
    if todo:
        for s in _evaluate(cfg, todo, seeds):
            got[s.name] = s.aggregate()
    return [got[label]["normalized_mean"] for label, _, _ in entries]


def record_seeds(ckpt: Path, seed_runs: list[Path], cache: Path | None = None) -> Path:
    """Add the training-seed record to a shipped checkpoint's card (``card.json`` and
    README.md; the weights stay): the checkpoint and ``seed_runs`` scored on the validation
    and its card's held-out seeds. Refused unless the checkpoint is the one validation picks,
    since the zoo ships the seed that validation chooses."""
    card_path = ckpt / "card.json"
    if not card_path.is_file():
        raise ConfigError(f"{ckpt}: no card.json (not a shipped checkpoint)")
    card = json.loads(card_path.read_text())
    best, record = select_seed([ckpt, *seed_runs], card["eval"]["seeds"], cache=cache)
    if best != ckpt:
        raise ConfigError(f"{ckpt}: validation prefers {best} (training seed "
                          f"{record['chosen']}); ship that one instead")
    card["train_seeds"] = record
    card_path.write_text(json.dumps(card, indent=1) + "\n")
    (ckpt / "README.md").write_text(card_markdown(card))
    return ckpt


def ship(src: Path, name: str, command: str, recipe: str, seeds: list[int],
         tolerance: float = 1e-3, check_seeds: int = 2, notes: str = "",
         root: Path | None = None, seed_runs: list[Path] | None = None,
         cache: Path | None = None) -> Path:
    """Write ``checkpoints/<name>/`` from the finished run ``src`` (or, with ``seed_runs``,
    from the one of ``src`` and ``seed_runs`` best on validation); returns the folder."""
    from vgai_agent.zoo import zoo_dir

    if not (src / "model.pt").is_file():
        raise ConfigError(f"{src}: no model.pt (the run has not finished)")
    dest = (root or zoo_dir()) / name
    if dest.exists():
        raise ConfigError(f"{dest} exists: remove it first to re-ship {name}")
    record = None
    if seed_runs:
        src, record = select_seed([src, *seed_runs], seeds, cache=cache)
    meta = read_config(src)
    dest.mkdir(parents=True)
    try:
        return _ship_into(src, dest, name, meta, command, recipe, seeds, tolerance,
                          check_seeds, notes, record)
    except BaseException:
        shutil.rmtree(dest, ignore_errors=True)  # no half-shipped checkpoint
        raise


def _ship_into(src: Path, dest: Path, name: str, meta: dict[str, Any], command: str,
               recipe: str, seeds: list[int], tolerance: float, check_seeds: int, notes: str,
               record: dict[str, Any] | None = None) -> Path:
    shutil.copy2(src / "config.json", dest / "config.json")
    if (src / BOUNDS_FILE).is_file():  # the range its messages took on its training seeds
        shutil.copy2(src / BOUNDS_FILE, dest / BOUNDS_FILE)
    state = torch.load(src / "model.pt", map_location="cpu", weights_only=True)
    torch.save(half_state(state), dest / "model.pt")
    cfg = FlockConfig.from_dict({**meta["flock"]})
    check = precision_check(src, dest, cfg, seeds[:check_seeds])
    stored = "fp16"
    if check["max_rel_diff"] > tolerance:
        log.warning("fp16 changes the held-out cost by %.2e > %.0e: shipping fp32",
                    check["max_rel_diff"], tolerance)
        torch.save(state, dest / "model.pt")
        stored = "fp32"
    size = (dest / "model.pt").stat().st_size
    if size > MAX_BYTES:
        raise ConfigError(f"{name}: model.pt is {size / 2**20:.1f} MiB > 10 MiB; the zoo keeps "
                          f"small models only")
    results = _evaluate(cfg, [("centralized", "centralized", None), ("local", "local", None),
                              (name, meta["train"]["arch"], dest)], seeds)
    card = {
        "name": name, "arch": meta["train"]["arch"], "comm": meta["flock"]["comm"],
        "recipe": recipe, "notes": notes,
        "train_command": command, "train_seed": meta["train"]["seed"],
        "data_seeds": [meta["train"]["data_seed"],
                       meta["train"]["data_seed"] + meta["train"]["n_expert"]
                       + meta["train"]["rounds"] * meta["train"]["n_dagger"]],
        "train_wall_s": train_wall_s(src), "machine": machine(),
        "weights": {"stored": stored, "bytes": size, "precision_check": check},
        # evaluate's torch thread count: a vision controller's cost depends on it
        "eval": {"n": cfg.n, "comm": cfg.comm, "steps": cfg.steps, "seeds": seeds, "threads": 1,
                 "command": f"vgai eval --controller centralized,local,{name} --seeds "
                            f"{seeds[0]}:{seeds[-1] + 1}",
                 "normalized_cost": result_table(results)},
    }
    if record is not None:
        card["train_seeds"] = record
    (dest / "card.json").write_text(json.dumps(card, indent=1) + "\n")
    (dest / "README.md").write_text(card_markdown(card))
    log.info("shipped %s (%s weights, %.1f MiB)", dest, stored, size / 2**20)
    return dest


def train_wall_s(run: Path) -> float | None:
    """The run's training wall time: ``vgai train``'s summary.json, else curve.csv's last row.

    Experiment runs (``vgai experiment``) write no summary.json; the trainer's curve carries the
    same cumulative clock (kept across resumes), so a card of theirs need not say n/a."""
    if (run / "summary.json").is_file():
        wall = json.loads((run / "summary.json").read_text()).get("train_wall_s")
        if wall is not None:
            return float(wall)
    if (run / "curve.csv").is_file():
        with (run / "curve.csv").open() as f:
            rows = list(csv.DictReader(f))
        if rows and rows[-1].get("wall_s"):
            return float(rows[-1]["wall_s"])
    return None


def card_markdown(card: dict[str, Any]) -> str:
    ev = card["eval"]
    rows = "\n".join(
        f"| {n} | {r['normalized_mean']:.2f} ± {r['normalized_std']:.2f} | "
        f"{r['final_spread_mean']:.2f} m/s | {r['converged_fraction']:.0%} |"
        for n, r in ev["normalized_cost"].items())
    wall = card["train_wall_s"]
    m = card["machine"]
    return f"""# {card['name']}

{card['arch']} controller, {card['comm']} links, recipe: {card['recipe']}. {card['notes']}

Train (seed {card['train_seed']}, episodes {card['data_seeds'][0]}..{card['data_seeds'][1] - 1}):

```bash
{card['train_command']}
```

Training wall time: {f"{wall / 60:.0f} min" if wall else "n/a"} on {m['cpu']} ({m['cores']} \
cores), torch {m['torch']}. Weights stored in {card['weights']['stored']} \
({card['weights']['bytes'] / 2**20:.1f} MiB; held-out cost relative difference fp16 vs fp32 \
{card['weights']['precision_check']['max_rel_diff']:.1e}).

Held-out result (N = {ev['n']}, {ev['steps']} steps, seeds {ev['seeds'][0]}..{ev['seeds'][-1]}; \
normalized cost = cost / centralized cost per seed):

| controller | normalized cost | final velocity spread | converged |
|---|---|---|---|
{rows}

Reproduce: `{ev['command']}`
{_seeds_markdown(card)}"""


def _seeds_markdown(card: dict[str, Any]) -> str:
    rec = card.get("train_seeds")
    if not rec:
        return ""
    v = rec["validation_seeds"]
    rows = "\n".join(f"| {s} | {a:.2f} | {b:.2f} | {'yes' if s == rec['chosen'] else ''} |"
                     for s, a, b in zip(rec["seeds"], rec["validation"], rec["test"],
                                        strict=True))
    ev = card["eval"]["seeds"]
    return f"""
Training seeds: this recipe was trained {len(rec['seeds'])} times, at training seeds \
{', '.join(map(str, rec['seeds']))}. The one with the lowest cost on the validation seeds \
{v[0]}..{v[-1]} ships (seed {rec['chosen']}). Over the training seeds, the held-out cost is \
**{rec['test_mean']:.2f} ± {rec['test_std']:.2f}** (mean ± std across seeds; the table above \
gives the shipped run's spread over episodes).

| training seed | validation ({v[0]}..{v[-1]}) | held-out ({ev[0]}..{ev[-1]}) | shipped |
|---|---|---|---|
{rows}
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vgai_train.ship", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="finished vgai train output directory (with "
                                               "--record-seeds: the shipped checkpoint)")
    ap.add_argument("name", nargs="?", help="zoo name, <arch>-<comm> (e.g. vis-grnn-disk)")
    ap.add_argument("--command", help="the exact training command")
    ap.add_argument("--record-seeds", action="store_true",
                    help="RUN is a shipped checkpoint: add --seed-runs' record to its card, "
                         "weights unchanged")
    ap.add_argument("--recipe", default="paper", help="paper | privileged | ...")
    ap.add_argument("--notes", default="")
    ap.add_argument("--seeds", type=_seeds, default=_seeds("1000:1020"))
    ap.add_argument("--tolerance", type=float, default=1e-3,
                    help="largest relative change of a held-out normalized cost fp16 may cause")
    ap.add_argument("--root", type=Path, default=None, help="zoo folder (default: checkpoints/)")
    ap.add_argument("--seed-runs", default="",
                    help="comma list of runs of the same recipe at other training seeds: the "
                         "one of RUN and these best on the validation seeds ships, and the card "
                         "reports all of them")
    ap.add_argument("--cache", type=Path, default=None,
                    help="with --seed-runs: a table's evaluation cache to reuse scores from, "
                         "e.g. runs/experiments/paper/eval")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: "
                                                   "%(message)s")
    runs = [Path(p) for p in a.seed_runs.split(",") if p]
    try:
        if a.record_seeds:
            if not runs:
                raise ConfigError("--record-seeds needs --seed-runs")
            record_seeds(a.run, runs, cache=a.cache)
            return 0
        if not a.name or not a.command:
            raise ConfigError("give NAME and --command (or --record-seeds)")
        ship(a.run, a.name, a.command, a.recipe, list(a.seeds), a.tolerance, notes=a.notes,
             root=a.root, seed_runs=runs, cache=a.cache)
    except ConfigError as e:
        print(f"ship: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
