"""Flocking cost under radio impairments (issue 15): one sweep per link model, every controller.

    python -m bench radio_experiments --seeds 1000:1020 \
        --controllers local,dagnn-disk,grnn-disk --out runs/radio_exp
    python -m bench radio_experiments --seeds 1000:1003 --controllers vis-grnn-disk,vis-dagnn-disk \
        --levels loss=0,0.3,0.5 --levels delay=1,3,5 --out runs/radio_exp_vis
    python -m bench radio_experiments --merge runs/radio_exp,runs/radio_exp_vis --out docs/figures
    python -m bench radio_experiments ... --workers 2            # rows as Ray tasks, same numbers

Controllers are ``vgai eval`` names: ``local``, a shipped checkpoint's name (``dagnn-disk``,
``vis-grnn-disk``, ...: ``vgai_agent.zoo``), an architecture (its shipped ``-<comm>``
checkpoint) or ``NAME=CHECKPOINT_DIR`` (a label ``NAME@TAG=DIR`` repeats a name, e.g. to put a
fine-tuned checkpoint beside the shipped one). Vision controllers render the camera strips
their checkpoint was trained on.

For each impairment level and controller it rolls out the seeds' initial states (the eval
machinery's ``sample_initial_state`` per seed, N = 50, T = 100) and reports the normalized
cost: the controller's cost (eq. 2) over the centralized expert's on the same initial state with
a perfect radio, mean and std over seeds. Sweeps:

- ``loss``: i.i.d. packet loss p (``FlockConfig.loss``);
- ``delay``: every frame takes d steps (``link_model.delay.base_steps``; d = 1 is the paper);
- ``txpower``: path loss + shadowing with transmit power P_t dBm inside the disk graph R = 1.5 m
  (``link_model.pathloss``; at the flock's ~1 m spacing the PER knee is near -40 dBm);
- ``medium``: the shared medium (slotted ALOHA, ``link_model.medium``) at bit rate R_b Mbit/s
  (0: medium off); the slots per step follow the frame size, so smaller messages collide less;
- ``budget``: per-receiver byte budget B per step (0: none);
- ``dropout``: a seeded fraction f of the flock stops (radio off, zero action) at t = 20; the
  cost is taken over the surviving agents (the expert's over the same agents).

``medium`` and ``budget`` also run every controller with its messages quantized
(``--quant none,fp16,int8``, ``vgai_agent.quantize``): the remedy for a short capacity, with the
bytes each agent puts on the air per step. The radio sweeps report the delivered fraction of
the graph's links.

Drivers: the batched rollout where it sees everything the per-agent form would (loss, path
loss, medium and budget unquantized, dropouts), the per-agent form over the in-process bus
where message contents matter (delays: old states; quantization: rounded values). Both run
the same step loop as the distributed runtime (tests/runtime/test_link_models_runtime.py).
The clean level of each sweep (p = 0, d = 1, ...) is the same run, computed once per driver.

``--workers N`` (or ``--ray-address HOST:PORT``) computes the rows as Ray tasks, one per row (a
controller at one level on every seed; ``row_task``): a worker builds the controllers, renderers
and expert references once and keeps them for its later rows, a clean level another row's
clean run gives is copied from it as the serial cache does, so results.json holds the serial
numbers in the serial order (tests/app/test_radio_experiments.py).

Writes ``results.json`` after every row (a rerun with the same ``--out`` resumes, skipping the
rows it has, serially or on Ray), ``tables.md`` and ``radio_costs.png`` (one panel per
impairment, one line per controller and quantization, log-scale cost). ``--merge`` combines
the results of several ``--out`` folders (e.g. perfect-state controllers on 20 seeds, vision
ones on fewer; every column says its seed count when they differ).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vgai.cli_config import parse_seeds
from vgai_agent.quantize import SCHEMES, QuantizedAgent
from vgai_train.cluster import add_cluster_args, cluster_from_args, run_tasks
from vgai_world.core.config import FlockConfig
from vgai_world.core.cost import velocity_spread
from vgai_world.core.init import InitialState, sample_initial_state
from vgai_world.core.rollout import Trajectory

ROOT = Path(__file__).resolve().parents[2]

log = logging.getLogger("radio_experiments")

SWEEPS: dict[str, list] = {
    "loss": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5],
    "delay": [1, 2, 3, 5],
    "txpower": [0.0, -35.0, -38.0, -40.0, -42.0, -45.0],
    "medium": [0.0, 32.0, 8.0, 2.0, 0.5],
    "budget": [0, 8192, 2048, 512],
    "dropout": [0.0, 0.1, 0.2, 0.3],
}
CLEAN = {"loss": 0.0, "delay": 1, "txpower": None, "medium": 0.0, "budget": 0, "dropout": 0.0}
"""The level of each sweep that is the perfect radio, run once and shared between sweeps of the
same driver (txpower has none: even at 0 dBm the path-loss model is another radio, with its own
draws)."""
UNITS = {"loss": "packet loss p", "delay": "delay d (steps)", "txpower": "tx power (dBm)",
         "medium": "shared-medium bit rate (Mbit/s; 0: medium off)",
         "budget": "byte budget per receiver per step (0: none)",
         "dropout": "fraction of the flock dropped out at t = 20"}
QUANT_SWEEPS = ("medium", "budget")
RADIO_SWEEPS = ("loss", "txpower", "medium", "budget")
DROP_AT = 20


@dataclass
class Level:
    cfg: FlockConfig
    budget: int = 0
    bus: bool = False
    quant: str = "none"
    survivors: np.ndarray | None = None


def level(sweep: str, value: Any, base: FlockConfig, seed: int, quant: str = "none") -> Level:
    """The configuration of one impairment level for one seed."""
    bus = quant != "none"
    if sweep == "loss":
        return Level(base.replace(loss=float(value)))
    if sweep == "delay":
        lm = {"delay": {"enabled": value > 1, "base_steps": int(value),
                        "max_steps": max(10, int(value))}}
        return Level(base.replace(link_model=lm), bus=True)
    if sweep == "txpower":
        return Level(base.replace(link_model={"pathloss": {"enabled": True,
                                                           "tx_power_dbm": float(value)}}))
    if sweep == "medium":
        if not value:
            return Level(base, bus=bus, quant=quant)
        lm = {"medium": {"enabled": True}, "bitrate_bps": float(value) * 1e6}
        return Level(base.replace(link_model=lm), bus=bus, quant=quant)
    if sweep == "budget":
        return Level(base, budget=int(value), bus=bus, quant=quant)
    if sweep == "dropout":
        k = int(round(value * base.n))
        gone = np.random.default_rng(seed).permutation(base.n)[:k]
        keep = np.setdiff1d(np.arange(base.n), gone)
        if k == 0:
            return Level(base, survivors=keep)
        lm = {"failures": {"dropouts": [{"agents": gone.tolist(), "start": DROP_AT}]}}
        return Level(base.replace(link_model=lm), survivors=keep)
    raise ValueError(f"unknown sweep {sweep!r}; use one of {sorted(SWEEPS)}")


def run_level(lv: Level, ctrl, seed: int, init: InitialState, images=None
              ) -> tuple[Trajectory, dict]:
    """One episode; returns the trajectory and the radio's counters (bus only) and the mean
    bytes each agent put on the air per step."""
    from vgai_world.core.bus import run_agents
    from vgai_world.core.rollout import rollout

    if images is not None and hasattr(images, "reset_degradation"):
        images.reset_degradation(seed)
    if lv.bus:
        pols = [ctrl.agent_policy(i) for i in range(lv.cfg.n)]
        if lv.quant != "none":
            pols = [QuantizedAgent(p, lv.quant) for p in pols]
        ctrl.reset(lv.cfg.n)
        res = run_agents(lv.cfg, pols, seed=seed, init=init, budget_bytes=lv.budget,
                         images=images)
        sizes = [p.nbytes for step in res.outboxes for p in step]
        return res.trajectory, dict(res.counters, bytes_per_agent_step=float(np.mean(sizes)))
    traj = rollout(lv.cfg, ctrl, seed=seed, init=init, budget_bytes=lv.budget, images=images)
    nbytes = float(getattr(ctrl, "payload_nbytes", 0))
    return traj, {"bytes_per_agent_step": nbytes}


def subset_cost(traj: Trajectory, keep: np.ndarray | None) -> float:
    v = traj.velocities[1:]
    return float(velocity_spread(v if keep is None else v[:, keep]).sum())


def make_controllers(spec: str, cfg: FlockConfig) -> dict[str, Any]:
    """'local,dagnn-disk,vis-grnn-disk,dagnn@ft=DIR,my-label=DIR' -> {label: controller}: a
    name as ``vgai eval`` takes it (a shipped checkpoint's name loads from the zoo), or
    LABEL=DIR (the architecture from DIR's config when LABEL is not a controller's name)."""
    from vgai_agent import zoo
    from vgai_agent.registry import LEARNED, make_controller

    out = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        label, _, ckpt = item.partition("=")
        name = label.split("@")[0]
        if ckpt and name not in LEARNED:
            name = zoo.arch_of(Path(ckpt))
        out[label] = make_controller(name, cfg, checkpoint=Path(ckpt) if ckpt else None)
        out[label].name = label
    return out


def image_source_for(ctrl, cfg: FlockConfig):
    """The renderer a vision controller's checkpoint was trained with, else None."""
    if not getattr(ctrl, "needs_images", False):
        return None
    from vgai_train.checkpoint import render_config
    from vgai_world.render.renderer import make_image_source

    return make_image_source(cfg, render_config(ctrl))


def parse_levels(items: list[str]) -> dict[str, list]:
    """['loss=0,0.3', 'delay=1,3'] -> {'loss': [0.0, 0.3], 'delay': [1, 3]}."""
    out: dict[str, list] = {}
    for item in items:
        sweep, _, vals = item.partition("=")
        if sweep not in SWEEPS or not vals:
            raise SystemExit(f"--levels {item!r}: use SWEEP=V1,V2 with SWEEP in {list(SWEEPS)}")
        kind = type(SWEEPS[sweep][0])
        out[sweep] = [kind(float(v)) if kind is int else kind(v) for v in vals.split(",")]
    return out


def row_key(r: dict) -> tuple:
    return (r["sweep"], float(r["value"]), r["controller"], r.get("quant", "none"))


@dataclass(frozen=True)
class SweepSpec:
    """What a worker needs to compute rows like the serial loop: the controllers' spec, the
    flock size and length, torch's threads and the seeds. Small and picklable."""

    controllers: str
    n: int
    steps: int
    threads: int
    seeds: tuple[int, ...]


class Sweep:
    """Controllers, their renderers, the seeds' initial states and expert references, built
    once per process (the driver's serial loop, or a worker's tasks), and the clean runs
    computed so far (shared between sweeps of the same driver)."""

    def __init__(self, spec: SweepSpec) -> None:
        from vgai_world.core.expert import CentralizedController
        from vgai_world.core.rollout import rollout

        self.spec = spec
        self.base = base = FlockConfig(n=spec.n, steps=spec.steps)
        self.ctrls = make_controllers(spec.controllers, base)
        self.sources = {label: image_source_for(c, base) for label, c in self.ctrls.items()}
        expert = CentralizedController(base.rho, base.potential)
        self.inits = {s: sample_initial_state(base, s) for s in spec.seeds}
        self.ref = {s: rollout(base, expert, seed=s, init=self.inits[s]) for s in spec.seeds}
        self.clean: dict[tuple, tuple[float, dict]] = {}  # (label, bus, quant, seed) -> run

    def row(self, sweep: str, value: Any, quant: str, label: str) -> dict:
        """One row: the controller at one impairment level on every seed."""
        base, seeds = self.base, list(self.spec.seeds)
        ctrl, t_row = self.ctrls[label], time.perf_counter()
        norm, extra = [], []
        for s in seeds:
            lv = level(sweep, value, base, s, quant)
            ck = (label, lv.bus, quant, s)
            if CLEAN[sweep] is not None and value == CLEAN[sweep] and ck in self.clean:
                n_s, info = self.clean[ck]
            else:
                traj, info = run_level(lv, ctrl, s, self.inits[s], self.sources[label])
                n_s = subset_cost(traj, lv.survivors) / subset_cost(self.ref[s], lv.survivors)
                reach = traj.graph.counts()[1:].sum()
                info["delivered_fraction"] = float(traj.heard.counts()[1:].sum()
                                                   / max(reach, 1))
                if CLEAN[sweep] is not None and value == CLEAN[sweep] and sweep != "dropout":
                    self.clean[ck] = (n_s, info)
            norm.append(n_s)
            extra.append(info)
        return {"sweep": sweep, "value": value, "controller": label, "quant": quant,
                "seeds": seeds, "per_seed": norm,
                "normalized_mean": float(np.mean(norm)), "normalized_std": float(np.std(norm)),
                "delivered_fraction": float(np.mean([e["delivered_fraction"] for e in extra])),
                "bytes_per_agent_step": float(np.mean([e["bytes_per_agent_step"]
                                                       for e in extra])),
                "driver": "bus" if level(sweep, value, base, seeds[0], quant).bus
                else "rollout", "wall_s": round(time.perf_counter() - t_row, 1)}

    def close(self) -> None:
        for src in self.sources.values():
            if src is not None and hasattr(src, "close"):
                src.close()


def row_task(job: tuple[SweepSpec, str, Any, str, str]) -> dict:
    """One row as a Ray task (``--workers``): the worker builds its ``Sweep`` once for the
    spec and reuses it for its later rows."""
    import torch

    from vgai_train.cluster import worker_memo

    spec, *point = job
    torch.set_num_threads(spec.threads)
    return worker_memo("radio_sweep", spec, lambda: Sweep(spec)).row(*point)


def clean_twin(todo: list[tuple], k: int, base: FlockConfig, seed: int) -> int | None:
    """The earlier job of ``todo`` whose clean run job ``k`` reuses (the same controller,
    driver and quantization at a perfect radio), as the serial loop's cache does; else None."""
    sweep, value, quant, label = todo[k]
    if CLEAN[sweep] is None or value != CLEAN[sweep]:
        return None
    bus = level(sweep, value, base, seed, quant).bus
    for j, (sw, v, q, lab) in enumerate(todo[:k]):
        if (sw != "dropout" and CLEAN[sw] is not None and v == CLEAN[sw] and (lab, q) ==
                (label, quant) and level(sw, v, base, seed, q).bus == bus):
            return j
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--controllers", default="local,dagnn-disk,grnn-disk",
                   help="comma list of NAME (shipped checkpoint or controller) or "
                        "NAME[@TAG]=CHECKPOINT_DIR")
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1000:1020"))
    p.add_argument("--sweeps", default=",".join(SWEEPS), help=f"subset of {list(SWEEPS)}")
    p.add_argument("--levels", action="append", default=[],
                   help="SWEEP=V1,V2,... instead of the sweep's default levels (repeatable)")
    p.add_argument("--quant", default=",".join(SCHEMES),
                   help=f"quantization variants of the {'/'.join(QUANT_SWEEPS)} sweeps")
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "radio_exp")
    p.add_argument("--merge", default="", help="comma list of --out folders to combine into "
                   "--out's tables.md and radio_costs.png (runs nothing)")
    add_cluster_args(p, what="compute the rows (one controller at one level, all seeds) as "
                             "Ray tasks on a local runtime of N workers (the serial numbers)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.merge:
        return merge([Path(d) for d in args.merge.split(",") if d], args.out)
    cluster = cluster_from_args(args)
    import torch

    torch.set_num_threads(args.threads)
    spec = SweepSpec(args.controllers, args.n, args.steps, args.threads, tuple(args.seeds))
    base = FlockConfig(n=args.n, steps=args.steps)
    sweeps = [s for s in args.sweeps.split(",") if s]
    levels = {s: SWEEPS[s] for s in sweeps} | parse_levels(args.levels)
    quants = [q for q in args.quant.split(",") if q]
    labels = [item.partition("=")[0] for item in
              filter(None, (s.strip() for s in args.controllers.split(",")))]
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "results.json"
    results: dict = {"n": args.n, "steps": args.steps, "rows": []}
    if path.exists():
        old = json.loads(path.read_text())
        if (old.get("n"), old.get("steps")) == (args.n, args.steps):
            results["rows"] = old.get("rows", [])
    done = {row_key(r): r for r in results["rows"]}
    t0 = time.perf_counter()

    def point_key(t: tuple) -> tuple:
        sw, v, q, label = t
        return (sw, float(v), label, q)

    todo = [(sw, v, q, label) for sw in sweeps for v in levels[sw]
            for q in (quants if sw in QUANT_SWEEPS else ["none"]) for label in labels]
    # a resumed sweep skips the rows it has for these seeds, serially or on Ray
    todo = [t for t in todo if not (point_key(t) in done
                                    and done[point_key(t)]["seeds"] == list(args.seeds))]
    sweep = Sweep(spec) if todo and not cluster.enabled else None

    def save(k: int, row: dict) -> None:
        key = row_key(row)
        results["rows"] = [r for r in results["rows"] if row_key(r) != key] + [row]
        path.write_text(json.dumps(results, indent=1))
        sw, value, quant, label = todo[k]
        log.info("[%d/%d] %s=%s%s %s: %.3f +- %.3f, delivered %.2f, %.0f B/agent/step "
                 "(%.0f s, %.0f s in all)", k + 1, len(todo), sw, value,
                 "" if quant == "none" else f" {quant}", label, row["normalized_mean"],
                 row["normalized_std"], row["delivered_fraction"],
                 row["bytes_per_agent_step"], row["wall_s"], time.perf_counter() - t0)

    if sweep is not None:
        for k, point in enumerate(todo):
            save(k, sweep.row(*point))
        sweep.close()
    elif todo:
        twins = {k: clean_twin(todo, k, base, args.seeds[0]) for k in range(len(todo))}
        jobs = [k for k, j in twins.items() if j is None]
        copies = {j: [k for k, t in twins.items() if t == j] for j in jobs}
        computed: dict[int, dict] = {}

        def done_job(i: int, row: dict) -> None:
            k = jobs[i]
            computed[k] = row
            save(k, row)
            for c in copies[k]:  # the clean run, shared: as the serial loop's cache does
                sw, value, _, _ = todo[c]
                computed[c] = dict(row, sweep=sw, value=value, wall_s=0.0)
                save(c, computed[c])

        if __name__ != "__main__":  # loaded by file path (tests): no worker can import it
            import ray.cloudpickle

            ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
        run_tasks(row_task, [(spec, *todo[k]) for k in jobs], cluster, "radio sweep",
                  on_result=done_job)
        # the serial loop's row order: the rows kept from before, then todo's
        fresh = {row_key(computed[k]) for k in computed}
        results["rows"] = [r for r in results["rows"] if row_key(r) not in fresh] + \
            [computed[k] for k in range(len(todo))]
        path.write_text(json.dumps(results, indent=1))
    (args.out / "tables.md").write_text(tables(results["rows"]))
    plot(results["rows"], args.out / "radio_costs.png")
    print(tables(results["rows"]))
    return 0


def merge(dirs: list[Path], out: Path) -> int:
    """Combine several runs' rows into ``out``'s tables, plot and results.json: rows of the same
    sweep, level, controller and quantization on disjoint seeds are pooled (per-seed costs
    concatenated, fractions and sizes seed-weighted), otherwise a later folder's row replaces
    an earlier one's."""
    rows: dict[tuple, dict] = {}
    for d in dirs:
        for r in json.loads((d / "results.json").read_text())["rows"]:
            old = rows.get(row_key(r))
            if old is not None and not set(old["seeds"]) & set(r["seeds"]):
                w0, w1 = len(old["seeds"]), len(r["seeds"])
                r = dict(r, seeds=old["seeds"] + r["seeds"],
                         per_seed=old["per_seed"] + r["per_seed"],
                         wall_s=old["wall_s"] + r["wall_s"],
                         **{k: (old[k] * w0 + r[k] * w1) / (w0 + w1)
                            for k in ("delivered_fraction", "bytes_per_agent_step")})
                r["normalized_mean"] = float(np.mean(r["per_seed"]))
                r["normalized_std"] = float(np.std(r["per_seed"]))
            rows[row_key(r)] = r
    # a sweep run without its clean level shares the clean run of another (the same
    # configuration: loss 0 = delay 1 = medium off = no budget = no dropout)
    for key, r in list(rows.items()):
        if key[0] != "loss" or key[1] != 0.0:
            continue
        for sweep in ("delay", "medium", "budget", "dropout"):
            ck = (sweep, float(CLEAN[sweep]), key[2], key[3])
            if ck not in rows and any(k[0] == sweep and k[2:] == key[2:] for k in rows):
                rows[ck] = dict(r, sweep=sweep, value=CLEAN[sweep], shared_from="loss=0")
    out.mkdir(parents=True, exist_ok=True)
    merged = list(rows.values())
    (out / "results.json").write_text(json.dumps({"merged": [str(d) for d in dirs],
                                                  "rows": merged}, indent=1))
    (out / "tables.md").write_text(tables(merged))
    plot(merged, out / "radio_costs.png")
    print(tables(merged))
    return 0


def _series(rows: list[dict]) -> list[tuple[str, str]]:
    return list(dict.fromkeys((r["controller"], r.get("quant", "none")) for r in rows))


def _label(key: tuple[str, str]) -> str:
    return key[0] if key[1] == "none" else f"{key[0]} {key[1]}"


def tables(rows: list[dict]) -> str:
    """Markdown tables: one per sweep, one row per level, one column per controller (and
    quantization); seed counts in the heading, or per column where they differ."""
    out = []
    for sweep in [s for s in SWEEPS if any(r["sweep"] == s for r in rows)]:
        sub = [r for r in rows if r["sweep"] == sweep]
        cols = _series(sub)
        counts = {k: max(len(r["seeds"]) for r in sub if (r["controller"], r["quant"]) == k)
                  for k in cols}
        same = len(set(counts.values())) == 1
        note = f"{next(iter(counts.values()))} seeds" if same else "seeds per column"
        radio = sweep in RADIO_SWEEPS
        out.append(f"**{sweep}** ({UNITS[sweep]}; normalized cost, mean ± std over {note}"
                   f"{'; in brackets the delivered fraction of the links' if radio else ''})\n")
        head = []
        for k in cols:
            h = _label(k)
            if sweep in QUANT_SWEEPS:
                b = next(r["bytes_per_agent_step"] for r in sub
                         if (r["controller"], r["quant"]) == k)
                h += f" ({b:.0f} B)"
            if not same:
                h += f" [{counts[k]} seeds]"
            head.append(h)
        out.append("| " + " | ".join([UNITS[sweep].split(" (")[0], *head]) + " |")
        out.append("|" + "---|" * (len(head) + 1))
        for value in sorted(dict.fromkeys(r["value"] for r in sub),
                            key=lambda v: SWEEPS[sweep].index(v)
                            if v in SWEEPS[sweep] else float(v)):
            get = {(r["controller"], r["quant"]): r for r in sub if r["value"] == value}
            cells = []
            for k in cols:
                r = get.get(k)
                if r is None:
                    cells.append("–")
                    continue
                c = f"{r['normalized_mean']:.2f} ± {r['normalized_std']:.2f}"
                if radio:
                    c += f" ({r['delivered_fraction']:.2f})"
                cells.append(c)
            out.append(f"| {value} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def plot(rows: list[dict], path: Path) -> None:
    """One panel per sweep (x: level, y: normalized cost on a log scale), one line per
    controller and quantization (OpenCV: no plotting library in the environment)."""
    import cv2

    sweeps = [s for s in SWEEPS if any(r["sweep"] == s for r in rows)]
    cols_n = 3
    pw, ph, m, top = 330, 230, 56, 40
    nrow = math.ceil(len(sweeps) / cols_n)
    series = _series(rows)
    legend_h = 18 * math.ceil(len(series) / 3) + 10
    img = np.full((legend_h + nrow * (ph + m + top) + 16, cols_n * (pw + m) + m, 3), 255,
                  np.uint8)
    palette = [(200, 90, 30), (40, 40, 200), (30, 150, 30), (150, 40, 150), (0, 140, 220),
               (120, 120, 0), (90, 90, 90), (0, 0, 120), (0, 90, 160), (60, 180, 180),
               (20, 100, 160), (160, 160, 60)]
    color = {k: palette[i % len(palette)] for i, k in enumerate(series)}
    font = cv2.FONT_HERSHEY_SIMPLEX
    for i, k in enumerate(series):
        x, y = m + (i % 3) * 330, 16 + 18 * (i // 3)
        cv2.line(img, (x, y - 4), (x + 24, y - 4), color[k], 2 if k[1] == "none" else 1)
        cv2.putText(img, _label(k), (x + 30, y), font, 0.42, color[k], 1, cv2.LINE_AA)
    vals = [r["normalized_mean"] for r in rows if r["normalized_mean"] > 0]
    lo, hi = math.log10(min(vals) * 0.85), math.log10(max(vals) * 1.15)
    ticks = [t for t in (0.5, 1, 2, 5, 10, 20, 50, 100) if lo <= math.log10(t) <= hi]
    for k_s, sweep in enumerate(sweeps):
        sub = [r for r in rows if r["sweep"] == sweep]
        x0 = m + (k_s % cols_n) * (pw + m)
        y0 = legend_h + top + (k_s // cols_n) * (ph + m + top)
        xs = [v for v in SWEEPS[sweep] if any(r["value"] == v for r in sub)]
        xs += sorted({r["value"] for r in sub} - set(xs))
        cv2.rectangle(img, (x0, y0), (x0 + pw, y0 + ph), (0, 0, 0), 1)
        cv2.putText(img, UNITS[sweep][:52], (x0, y0 + ph + 34), font, 0.4, (0, 0, 0), 1,
                    cv2.LINE_AA)
        cv2.putText(img, sweep, (x0, y0 - 8), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)

        def px(i: int, y: float, x0: int = x0, y0: int = y0, n: int = len(xs)
               ) -> tuple[int, int]:
            f = (math.log10(max(y, 1e-9)) - lo) / (hi - lo)
            return (int(x0 + 20 + i * (pw - 40) / max(n - 1, 1)), int(y0 + ph - f * ph))

        for t in ticks:
            yy = px(0, t)[1]
            cv2.line(img, (x0, yy), (x0 + pw, yy), (225, 225, 225), 1)
            cv2.putText(img, f"{t:g}", (x0 - 30, yy + 4), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
        for i, v in enumerate(xs):
            cv2.putText(img, f"{v:g}", (px(i, 1)[0] - 10, y0 + ph + 15), font, 0.38,
                        (0, 0, 0), 1, cv2.LINE_AA)
        for key in _series(sub):
            pts = [px(i, r["normalized_mean"]) for i, v in enumerate(xs) for r in sub
                   if r["value"] == v and (r["controller"], r["quant"]) == key]
            if len(pts) > 1:
                cv2.polylines(img, [np.array(pts, np.int32)], False, color[key],
                              2 if key[1] == "none" else 1, cv2.LINE_AA)
            for q in pts:
                cv2.circle(img, q, 3 if key[1] == "none" else 2, color[key], -1)
    cv2.putText(img, "normalized cost (log scale) vs each impairment", (m, img.shape[0] - 12),
                font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 9])


if __name__ == "__main__":
    raise SystemExit(main())
