"""Real-time mode vs lockstep (issue 15): what a late vision controller costs the flock.

    python -m bench realtime_experiment --n 8 --scales 1,3,10,30 \
        --controllers vis-grnn-disk --out runs/realtime_exp [--record-scale 3]

Runs ``vgai swarm --json`` (world, router and agent hosts as real processes over Zenoh) once
in lockstep and once per time scale S with ``--realtime --time-scale S`` (a step closes after
T_s * S wall seconds whatever the agents did; a missing action gets the fallback and counts as
late), all from the same seed, and tabulates the normalized cost (cost / the centralized
expert's on the same initial state), the fraction of late actions, the longest lateness and
the step rate. ``--record-scale S`` records that run (``--record``) and checks it with ``vgai
replay REC --replace world --check`` (every recorded action reproduced by fresh agents).
Writes ``results.json`` and ``table.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
import time
from pathlib import Path

log = logging.getLogger("realtime_experiment")
ROOT = Path(__file__).resolve().parents[2]


def swarm(args: argparse.Namespace, controller: str, scale: float | None, run: str,
          record: bool) -> dict:
    cmd = [sys.executable, "-m", "vgai", "swarm", "--n", str(args.n), "--steps",
           str(args.steps), "--seed", str(args.seed), "--controller", controller, "--json",
           "--run", run, "--fallback", args.fallback]
    if scale is not None:
        cmd += ["--realtime", "--time-scale", str(scale)]
    if record:
        cmd += ["--record", str(args.out / run / "run.mcap")]
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=args.timeout)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}: {p.stderr[-2000:]}")
    doc = json.loads(p.stdout)
    doc["command"] = " ".join(["vgai", *cmd[3:]])
    doc["wall_total_s"] = round(time.monotonic() - t0, 1)
    return doc


def replay_check(mcap: Path, timeout: float) -> tuple[bool, str]:
    cmd = [sys.executable, "-m", "vgai", "replay", str(mcap), "--replace", "world", "--check"]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    lines = [ln for ln in (p.stdout + p.stderr).splitlines() if "replay check" in ln]
    return p.returncode == 0, (lines[-1] if lines else (p.stdout + p.stderr)[-500:])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--controllers", default="vis-grnn-disk")
    p.add_argument("--scales", default="1,3,10,30")
    p.add_argument("--n", type=int, default=8)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fallback", default="hold", choices=["zero", "hold"])
    p.add_argument("--record-scale", type=float, default=None)
    p.add_argument("--timeout", type=float, default=600.0)
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "realtime_exp")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for ctrl in [c for c in args.controllers.split(",") if c]:
        for scale in [None, *(float(s) for s in args.scales.split(",") if s)]:
            run = f"rt_{ctrl}_{'lockstep' if scale is None else f'S{scale:g}'}"
            rec = scale is not None and scale == args.record_scale
            doc = swarm(args, ctrl, scale, run, rec)
            row = {"controller": ctrl, "mode": "lockstep" if scale is None else "realtime",
                   "time_scale": scale, "normalized_cost": doc["normalized_cost"],
                   "late_fraction": doc.get("late_fraction", 0.0),
                   "lateness_max": doc.get("lateness_max", 0),
                   "steps_per_s": doc["steps_per_s"], "step_ms_mean": doc["step_ms_mean"],
                   "late": doc["counters"]["late"], "stale": doc["counters"]["stale"],
                   "command": doc["command"]}
            if rec:
                ok, line = replay_check(args.out / run / "run.mcap", args.timeout)
                row["replay_check"] = {"passed": ok, "line": line}
            rows.append(row)
            log.info("%s %s: normalized %.3f, late %.1f %%, lateness max %s, %.1f steps/s%s",
                     ctrl, run, row["normalized_cost"], 100 * row["late_fraction"],
                     row["lateness_max"], row["steps_per_s"],
                     f", replay check {'passed' if row['replay_check']['passed'] else 'FAILED'}"
                     if rec else "")
            (args.out / "results.json").write_text(json.dumps(
                {"n": args.n, "steps": args.steps, "seed": args.seed, "rows": rows}, indent=1))
    (args.out / "table.md").write_text(table(rows, args))
    print(table(rows, args))
    return 0


def table(rows: list[dict], args: argparse.Namespace) -> str:
    out = [f"N = {args.n}, {args.steps} steps, seed {args.seed}, fallback {args.fallback}\n",
           "| controller | mode | S (wall s per sim s) | tick (ms) | normalized cost | late "
           "actions | longest lateness (steps) | steps/s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s = "–" if r["time_scale"] is None else f"{r['time_scale']:g}"
        tick = "–" if r["time_scale"] is None else f"{10 * r['time_scale']:g}"
        out.append(f"| {r['controller']} | {r['mode']} | {s} | {tick} | "
                   f"{r['normalized_cost']:.2f} | {100 * r['late_fraction']:.1f} % | "
                   f"{r['lateness_max']} | {r['steps_per_s']:.1f} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
