"""Flocking cost under radio impairments (issue 15): one sweep per link model, every controller.

    python bench/radio_experiments.py --seeds 1000:1005 \
        --controllers local,dagnn=/work/runs/dagnn-disk --out runs/radio_exp

For each impairment level and controller it rolls out the seeds' initial states (the eval
machinery's: ``sample_initial_state`` per seed, N = 50, T = 100) and reports the normalized
cost, the controller's cost (eq. 2) over the centralized expert's on the same initial state with
a perfect radio, mean and std over seeds. Sweeps:

- ``loss``: i.i.d. packet loss p (``FlockConfig.loss``);
- ``delay``: every frame takes d steps (``link_model.delay.base_steps``; d = 1 is the paper);
- ``txpower``: path loss + shadowing with transmit power P_t dBm inside the disk graph R = 1.5 m
  (``link_model.pathloss``); the delivered fraction of the graph's links is reported too;
- ``budget``: per-receiver byte budget B per step, messages as sent (float64 state + registers)
  and quantized to float16 (half the bytes) as the remedy; bytes per agent per step reported;
- ``dropout``: a seeded fraction f of the flock stops (radio off, zero action) at t = 20; the
  cost is taken over the surviving agents (the expert's over the same agents).

Drivers: the batched rollout where it sees everything the per-agent form would (loss, path
loss, dropouts), the per-agent form over the in-process bus where message contents matter
(delays: old states; quantization: rounded values). Both run the same step loop as the
distributed runtime (tests/runtime/test_link_models_runtime.py). Writes ``results.json``,
``tables.md`` and ``radio_costs.png`` (one panel per impairment, one line per controller).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vgai.cli_config import parse_seeds  # noqa: E402
from vgai_world.core.config import FlockConfig  # noqa: E402
from vgai_world.core.controller import AgentObs, AgentPolicy, Message  # noqa: E402
from vgai_world.core.cost import velocity_spread  # noqa: E402
from vgai_world.core.init import InitialState, sample_initial_state  # noqa: E402
from vgai_world.core.rollout import Trajectory  # noqa: E402

log = logging.getLogger("radio_experiments")

SWEEPS: dict[str, list] = {
    "loss": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5],
    "delay": [1, 2, 3, 4, 5],
    "txpower": [0.0, -40.0, -45.0, -50.0, -55.0, -60.0],
    "budget": [0, 384, 192, 96, 48],
    "dropout": [0.0, 0.1, 0.2, 0.3],
}
UNITS = {"loss": "packet loss p", "delay": "delay d (steps)", "txpower": "tx power (dBm)",
         "budget": "byte budget per receiver per step (0: none)",
         "dropout": "fraction of the flock dropped out at t = 20"}
DROP_AT = 20


class Float16Agent:
    """An agent whose outbox is quantized to float16 (half the bytes on the air); what it
    receives is widened back to float64 before its policy sees it."""

    def __init__(self, inner: AgentPolicy) -> None:
        self.inner = inner

    def reset(self) -> None:
        self.inner.reset()

    def step(self, obs: AgentObs, inbox: list[Message]) -> tuple[np.ndarray, np.ndarray]:
        wide = [Message(m.sender, m.t, m.payload.astype(np.float64)) for m in inbox]
        u, payload = self.inner.step(obs, wide)
        return u, np.asarray(payload).astype(np.float16)


@dataclass
class Level:
    cfg: FlockConfig
    budget: int = 0
    bus: bool = False
    fp16: bool = False
    survivors: np.ndarray | None = None


def level(sweep: str, value, base: FlockConfig, seed: int, fp16: bool = False) -> Level:
    """The configuration of one impairment level for one seed."""
    if sweep == "loss":
        return Level(base.replace(loss=float(value)))
    if sweep == "delay":
        lm = {"delay": {"enabled": value > 1, "base_steps": int(value),
                        "max_steps": max(10, int(value))}}
        return Level(base.replace(link_model=lm), bus=True)
    if sweep == "txpower":
        return Level(base.replace(link_model={"pathloss": {"enabled": True,
                                                           "tx_power_dbm": float(value)}}))
    if sweep == "budget":
        return Level(base, budget=int(value), bus=True, fp16=fp16)
    if sweep == "dropout":
        k = int(round(value * base.n))
        gone = np.random.default_rng(seed).permutation(base.n)[:k]
        keep = np.setdiff1d(np.arange(base.n), gone)
        if k == 0:
            return Level(base, survivors=keep)
        lm = {"failures": {"dropouts": [{"agents": gone.tolist(), "start": DROP_AT}]}}
        return Level(base.replace(link_model=lm), survivors=keep)
    raise ValueError(f"unknown sweep {sweep!r}; use one of {sorted(SWEEPS)}")


def run_level(lv: Level, ctrl, seed: int, init: InitialState) -> tuple[Trajectory, dict]:
    """One episode; returns the trajectory and the radio's counters and bytes per agent-step."""
    from vgai_world.core.bus import run_agents
    from vgai_world.core.rollout import rollout

    if lv.bus:
        pols = [ctrl.agent_policy(i) for i in range(lv.cfg.n)]
        if lv.fp16:
            pols = [Float16Agent(p) for p in pols]
        ctrl.reset(lv.cfg.n)
        res = run_agents(lv.cfg, pols, seed=seed, init=init, budget_bytes=lv.budget)
        sizes = [p.nbytes for step in res.outboxes for p in step]
        return res.trajectory, dict(res.counters, bytes_per_agent_step=float(np.mean(sizes)))
    traj = rollout(lv.cfg, ctrl, seed=seed, init=init, budget_bytes=lv.budget)
    nbytes = float(getattr(ctrl, "payload_nbytes", 0))
    return traj, {"bytes_per_agent_step": nbytes}


def subset_cost(traj: Trajectory, keep: np.ndarray | None) -> float:
    v = traj.velocities[1:]
    return float(velocity_spread(v if keep is None else v[:, keep]).sum())


def make_controllers(spec: str, cfg: FlockConfig) -> dict[str, object]:
    """'local,dagnn=DIR,vis-grnn=DIR' -> {label: controller}; a label may repeat a name with
    '@tag' (e.g. 'dagnn@v2=DIR') to compare checkpoints."""
    from vgai_agent.registry import make_controller

    out = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        label, _, ckpt = item.partition("=")
        name = label.split("@")[0]
        out[label] = make_controller(name, cfg, checkpoint=Path(ckpt) if ckpt else None)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--controllers", default="local,dagnn=/work/runs/dagnn-disk",
                   help="comma list of NAME or NAME=CHECKPOINT_DIR (label NAME@TAG to repeat)")
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1000:1020"))
    p.add_argument("--sweeps", default=",".join(SWEEPS), help=f"subset of {list(SWEEPS)}")
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "radio_exp")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    from vgai_world.core.expert import CentralizedController
    from vgai_world.core.rollout import rollout

    base = FlockConfig(n=args.n, steps=args.steps)
    ctrls = make_controllers(args.controllers, base)
    expert = CentralizedController(base.rho, base.potential)
    sweeps = [s for s in args.sweeps.split(",") if s]
    inits = {s: sample_initial_state(base, s) for s in args.seeds}
    ref = {s: rollout(base, expert, seed=s, init=inits[s]) for s in args.seeds}
    results: dict = {"seeds": args.seeds, "n": args.n, "steps": args.steps, "sweeps": {}}
    t0 = time.perf_counter()
    for sweep in sweeps:
        variants = [False, True] if sweep == "budget" else [False]
        rows = []
        for value in SWEEPS[sweep]:
            for fp16 in variants:
                for label, ctrl in ctrls.items():
                    norm, extra = [], []
                    for s in args.seeds:
                        lv = level(sweep, value, base, s, fp16)
                        traj, info = run_level(lv, ctrl, s, inits[s])
                        norm.append(subset_cost(traj, lv.survivors)
                                    / subset_cost(ref[s], lv.survivors))
                        reach = traj.graph.counts()[1:].sum()
                        info["delivered_fraction"] = float(traj.heard.counts()[1:].sum()
                                                           / max(reach, 1))
                        extra.append(info)
                    row = {"value": value, "controller": label, "fp16": fp16,
                           "normalized_mean": float(np.mean(norm)),
                           "normalized_std": float(np.std(norm)),
                           "delivered_fraction": float(np.mean([e["delivered_fraction"]
                                                                for e in extra])),
                           "bytes_per_agent_step": float(np.mean(
                               [e["bytes_per_agent_step"] for e in extra]))}
                    rows.append(row)
                    log.info("%s=%s%s %s: %.3f +- %.3f (%.0f s)", sweep, value,
                             " fp16" if fp16 else "", label, row["normalized_mean"],
                             row["normalized_std"], time.perf_counter() - t0)
        results["sweeps"][sweep] = rows
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=1))
    (args.out / "tables.md").write_text(tables(results))
    plot(results, args.out / "radio_costs.png")
    print(tables(results))
    return 0


def tables(results: dict) -> str:
    """Markdown tables: one per sweep, one row per level, one column per controller."""
    out = []
    for sweep, rows in results["sweeps"].items():
        labels = list(dict.fromkeys(r["controller"] for r in rows))
        fp = sorted({r["fp16"] for r in rows})
        cols = [(c, f) for f in fp for c in labels]
        head = [f"{c}{' fp16' if f else ''}" for c, f in cols]
        extra = ("delivered" if sweep in ("loss", "txpower", "budget") else None)
        out.append(f"**{sweep}** ({UNITS[sweep]}; normalized cost, mean ± std over "
                   f"{len(results['seeds'])} seeds)\n")
        hdr = [UNITS[sweep].split(" (")[0], *head]
        if extra:
            hdr += [f"delivered {c}{' fp16' if f else ''}" for c, f in cols]
        if sweep == "budget":
            hdr += [f"B/agent/step {c}{' fp16' if f else ''}" for c, f in cols]
        out.append("| " + " | ".join(hdr) + " |")
        out.append("|" + "---|" * len(hdr))
        for value in dict.fromkeys(r["value"] for r in rows):
            get = {(r["controller"], r["fp16"]): r for r in rows if r["value"] == value}
            cells = [f"{get[k]['normalized_mean']:.2f} ± {get[k]['normalized_std']:.2f}"
                     for k in cols]
            if extra:
                cells += [f"{get[k]['delivered_fraction']:.2f}" for k in cols]
            if sweep == "budget":
                cells += [f"{get[k]['bytes_per_agent_step']:.0f}" for k in cols]
            out.append(f"| {value} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def plot(results: dict, path: Path) -> None:
    """One panel per sweep (x: level, y: normalized cost), one line per controller (OpenCV:
    no plotting library in the environment)."""
    import cv2

    sweeps = list(results["sweeps"])
    pw, ph, m = 420, 300, 50
    img = np.full((ph + 2 * m, len(sweeps) * (pw + m) + m, 3), 255, np.uint8)
    palette = [(200, 90, 30), (40, 40, 200), (30, 150, 30), (150, 40, 150), (0, 140, 220)]
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k, sweep in enumerate(sweeps):
        rows = results["sweeps"][sweep]
        x0, y0 = m + k * (pw + m), m
        xs = list(dict.fromkeys(r["value"] for r in rows))
        ymax = max(r["normalized_mean"] + r["normalized_std"] for r in rows) * 1.1
        cv2.rectangle(img, (x0, y0), (x0 + pw, y0 + ph), (0, 0, 0), 1)
        cv2.putText(img, UNITS[sweep][:48], (x0, y0 + ph + 35), font, 0.42, (0, 0, 0), 1)
        cv2.putText(img, f"{sweep}: normalized cost (0..{ymax:.1f})", (x0, y0 - 10), font,
                    0.45, (0, 0, 0), 1)

        def px(i: int, y: float, x0: int = x0, y0: int = y0, n: int = len(xs),  # noqa: B008
               ymax: float = ymax) -> tuple[int, int]:
            return (int(x0 + 20 + i * (pw - 40) / max(n - 1, 1)), int(y0 + ph - y / ymax * ph))

        for i, v in enumerate(xs):
            cv2.putText(img, str(v), (px(i, 0)[0] - 10, y0 + ph + 15), font, 0.38, (0, 0, 0), 1)
        series = list(dict.fromkeys((r["controller"], r["fp16"]) for r in rows))
        for c, key in enumerate(series):
            pts = [px(i, r["normalized_mean"]) for i, v in enumerate(xs) for r in rows
                   if r["value"] == v and (r["controller"], r["fp16"]) == key]
            col = palette[c % len(palette)]
            cv2.polylines(img, [np.array(pts, np.int32)], False, col, 2, cv2.LINE_AA)
            for q in pts:
                cv2.circle(img, q, 3, col, -1)
            label = f"{key[0]}{' fp16' if key[1] else ''}"
            cv2.putText(img, label, (x0 + 8, y0 + 18 + 16 * c), font, 0.45, col, 1)
    cv2.imwrite(str(path), img)


if __name__ == "__main__":
    raise SystemExit(main())

