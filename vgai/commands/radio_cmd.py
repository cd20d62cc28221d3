"""Check the built-in radio against ns-3: the same sweeps through both, the built-in's parameters
fitted to ns-3, the RMSE of the delivery ratio (docs/RUNTIME.md, "Calibrated against ns-3").

    vgai radio compare --profile wifi                 # sweeps, fit, RMSE table, plot
    vgai radio compare --profile lrwpan --ship        # also write the shipped calibration file
    vgai eval --controller local --link-model calibrated:wifi   # fly the calibrated model

Sweeps (``vgai_world/core/links/compare.py``): delivery ratio against distance for a pair;
delivery ratio and delay against the number of senders in range (2 ... 100); per-link delivery
over a 50-drone flight. Output in --out: results.json, calibration-<profile>.json, compare.png.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

from vgai_world.core.config import ConfigError

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", required=True)
    c = sub.add_parser("compare", help="sweeps through ns-3 and the built-in models, fit, RMSE")
    c.add_argument("--profile", choices=["wifi", "lrwpan"], default="wifi")
    c.add_argument("--mac", choices=["aloha", "csma"], default="aloha",
                   help="the built-in medium to fit: slotted ALOHA (its slots fitted) or carrier "
                        "sense with backoff and queues (the profile's MAC timing, nothing fitted)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--steps", type=int, default=200,
                   help="steps per distance point (frames per direction, less the tail)")
    c.add_argument("--load-steps", type=int, default=60, help="steps per load point")
    c.add_argument("--flight-steps", type=int, default=100, help="steps of the flight")
    c.add_argument("--out", type=Path, default=Path("runs/radio"),
                   help="folder for results.json, the calibration and compare.png")
    c.add_argument("--ship", action="store_true",
                   help="also write the calibration the package ships "
                        "(vgai_world/core/links/calibrations/<profile>[-csma].json)")


def run(args: argparse.Namespace) -> int:
    from vgai_world.core.links import compare as C
    from vgai_world.core.links.ns3.backend import INSTALL_HINT, available
    from vgai_world.runtime.paths import check_out_dir

    if not available():
        raise ConfigError(INSTALL_HINT)
    if args.steps <= 12 or args.load_steps <= 12 or args.flight_steps <= 12:
        raise ConfigError("--steps, --load-steps and --flight-steps: use more than 12 (the last "
                          "11 steps' frames are not counted)")
    out = check_out_dir(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    say = log.info
    ns3 = C.ns3_link_model(args.profile)
    say("ns-3 %s: distance sweep", args.profile)
    d_ns3 = C.distance_sweep(ns3, args.seed, args.steps, progress=say)
    say("ns-3 %s: load sweep", args.profile)
    l_ns3 = C.load_sweep(ns3, args.seed, args.load_steps, progress=say)
    pos, radius = C.flight_positions(steps=args.flight_steps, seed=args.seed)
    say("ns-3 %s: a %d-drone flight", args.profile, pos.shape[1])
    f_ns3 = C.flight_links(ns3, pos, radius, args.seed)
    fit = C.fit(args.profile, d_ns3, l_ns3, mac=args.mac)
    built = fit.link_model()
    say("built-in, fitted: the same sweeps")
    d_b = C.distance_sweep(built, args.seed, args.steps)
    l_b = C.load_sweep(built, args.seed, args.load_steps)
    f_b = C.flight_links(built, pos, radius, args.seed)
    rm = {"distance": C.rmse(d_b.delivery, d_ns3.delivery),
          "load": C.rmse(l_b.delivery, l_ns3.delivery), "flight": C.rmse(f_b, f_ns3)}
    cal = {"profile": args.profile, "fitted_to": f"ns-3 3.44, profile {args.profile}, defaults",
           "command": f"vgai radio compare --profile {args.profile} --mac {args.mac} --seed "
                      f"{args.seed} --steps {args.steps} --load-steps {args.load_steps}",
           "parameters": {"implementation_loss_db": fit.implementation_loss_db,
                          "shadowing_db": fit.shadowing_db, "slots": fit.slots,
                          "mac": args.mac},
           "rmse": rm, "link_model": _calibrated_dict(built)}
    doc = {"profile": args.profile, "seed": args.seed, "rmse": rm,
           "calibration": cal["parameters"],
           "distance": {"m": d_ns3.x, "ns3": d_ns3.delivery, "builtin": d_b.delivery},
           "load": {"senders": l_ns3.x, "ns3": l_ns3.delivery, "builtin": l_b.delivery,
                    "ns3_delay_steps": l_ns3.delay, "builtin_delay_steps": l_b.delay},
           "flight": {"links": len(f_ns3), "ns3_mean": float(np.mean(f_ns3)),
                      "builtin_mean": float(np.mean(f_b))},
           "wall_s": time.perf_counter() - t0}
    (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
    (out / f"calibration-{args.profile}.json").write_text(json.dumps(cal, indent=1) + "\n")
    (out / f"calibration-{args.profile}-{args.mac}.json").write_text(
        json.dumps(cal, indent=1) + "\n")
    if args.ship:
        from vgai_world.core.links.calibrated import calibration_path

        name = args.profile if args.mac == "aloha" else f"{args.profile}-csma"
        calibration_path(name).write_text(json.dumps(cal, indent=1) + "\n")
    _plot(out / "compare.png", d_ns3, d_b, l_ns3, l_b, args.profile)
    _report(doc, d_ns3, d_b, l_ns3, l_b, out)
    return 0


def _calibrated_dict(lm) -> dict:  # noqa: ANN001
    d = lm.to_dict()
    d["delay"] = {"inbox": "newest"}  # the sweeps count every arrival; a swarm wants the newest
    return {k: d[k] for k in ("bitrate_bps", "overhead_bytes", "pathloss", "medium")}


def _plot(path: Path, d_ns3, d_b, l_ns3, l_b, profile: str) -> None:  # noqa: ANN001
    from vgai_train.plotting import line_plot

    line_plot(path.with_name("compare-distance.png"),
              {f"ns-3 {profile}": (np.log10(d_ns3.x), d_ns3.delivery),
               "built-in, fitted": (np.log10(d_b.x), d_b.delivery)},
              "log10 distance (m)", "delivery ratio", log_y=False)
    line_plot(path.with_name("compare-load.png"),
              {f"ns-3 {profile}": (l_ns3.x, l_ns3.delivery),
               "built-in, fitted": (l_b.x, l_b.delivery)},
              "senders in range", "delivery ratio", log_y=False)
    import cv2

    a = cv2.imread(str(path.with_name("compare-distance.png")))
    b = cv2.imread(str(path.with_name("compare-load.png")))
    cv2.imwrite(str(path), np.concatenate([a, b], axis=1))


def _report(doc: dict, d_ns3, d_b, l_ns3, l_b, out: Path) -> None:  # noqa: ANN001
    cal = doc["calibration"]
    medium = f"{cal['slots']} ALOHA slots" if cal["mac"] == "aloha" else "csma"
    print(f"radio compare, profile {doc['profile']} (seed {doc['seed']}): built-in fitted to "
          f"ns-3: implementation loss {cal['implementation_loss_db']:g} dB, shadowing "
          f"{cal['shadowing_db']:g} dB, {medium}")
    print("\ndistance (m) | ns-3 | built-in")
    for x, a, b in zip(d_ns3.x, d_ns3.delivery, d_b.delivery, strict=True):
        print(f"{x:12g} | {a:.3f} | {b:.3f}")
    print("\nsenders | ns-3 | built-in | ns-3 delay | built-in delay (steps)")
    for x, a, b, da, db in zip(l_ns3.x, l_ns3.delivery, l_b.delivery, l_ns3.delay, l_b.delay,
                               strict=True):
        print(f"{x:7g} | {a:.3f} | {b:.3f} | {da:.2f} | {db:.2f}")
    f = doc["flight"]
    print(f"\nflight: {f['links']} links, mean delivery ns-3 {f['ns3_mean']:.3f}, built-in "
          f"{f['builtin_mean']:.3f}")
    r = doc["rmse"]
    print(f"\nRMSE of the delivery ratio: distance {r['distance']:.3f} (goal 0.05), load "
          f"{r['load']:.3f} (goal 0.10), flight per link {r['flight']:.3f}")
    print(f"wrote {out}/results.json, calibration-{doc['profile']}.json, compare.png "
          f"({doc['wall_s']:.0f} s)")
