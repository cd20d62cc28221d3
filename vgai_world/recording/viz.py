"""Visualise a recorded run: a Rerun .rrd with a blueprint, and a static PNG trajectory figure.

Entities of the .rrd (timeline ``step``; positions in metres, world x/y as recorded):

    swarm/agents            Points2D, one per agent, labelled with its index
    swarm/trails            LineStrips2D, each agent's path from step 0 to t
    swarm/velocity          Arrows2D, v(t) x 0.25 s from each agent
    swarm/links/delivered   LineStrips2D, links whose message got through at t (green)
    swarm/links/dropped     LineStrips2D, links up at t whose message was lost or over budget (red)
    camera/agent_<i>        Image, agent i's camera strip at t (only if the run recorded images)
    metrics/cost            Scalars, the cost so far: eq. (2) over the states 1..t+1
    metrics/spread          Scalars, the velocity spread at t
    counters/<type>         Scalars, messages of that type recorded at step t
    counters/delivered, counters/dropped   Scalars, links per outcome at t
    summary                 TextDocument (static): run, N, steps, the world's end counters
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from vgai_world.core.cost import velocity_spread
from vgai_world.recording.reader import RunData
from vgai_world.runtime import protocol as P

log = logging.getLogger(__name__)

ARROW_S = 0.25
"""Velocity arrows show the distance covered in this many seconds."""
_DELIVERED = (40, 190, 60)
_DROPPED = (220, 40, 40)


def palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours (HSV wheel)."""
    import colorsys

    return np.array([[int(255 * c) for c in colorsys.hsv_to_rgb(i / max(n, 1), 0.75, 0.95)]
                     for i in range(n)], np.uint8)


def cost_so_far(run: RunData) -> np.ndarray:
    """(T,) eq. (2) after each step's action: row k sums the velocity spread of the states
    1..t_k+1 (the world's ``end`` supplies v(T)); NaN where the next state was not recorded
    (the last row of a truncated file). The last row of a complete run is the run's cost."""
    v = run.velocities
    if run.end is not None:
        from vgai_world.recording import codec

        v = np.concatenate([v, codec.array(run.end, "velocities")[None]])
    out = np.full(len(run.steps), np.nan)
    c = np.cumsum(velocity_spread(v)[1:])
    out[:len(c)] = c[:len(out)]
    return out


def _last(a: np.ndarray) -> float:
    finite = a[np.isfinite(a)]
    return float(finite[-1]) if len(finite) else float("nan")


def _segments(pos: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
    recv, send = np.nonzero(mask)
    return [np.stack([pos[j], pos[i]]) for i, j in zip(recv, send, strict=True)]


def blueprint(n_cameras: int):
    import rerun.blueprint as rrb

    right = [rrb.TimeSeriesView(origin="/metrics", name="cost"),
             rrb.TimeSeriesView(origin="/counters", name="messages and links")]
    if n_cameras:
        right.append(rrb.Grid(*[rrb.Spatial2DView(origin=f"/camera/agent_{i}",
                                                  name=f"camera {i}")
                                for i in range(min(n_cameras, 8))], name="cameras"))
    right.append(rrb.TextDocumentView(origin="/summary", name="summary"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Spatial2DView(origin="/swarm", name="swarm"),
                                        rrb.Vertical(*right), column_shares=[3, 2]),
                         collapse_panels=False)


def write_rrd(run: RunData, out: Path) -> None:
    """Log the run to a Rerun recording saved at ``out`` (blueprint included)."""
    import rerun as rr

    n_cams = len({i for imgs in run.images.values() for i in imgs})
    rec = rr.RecordingStream("vgai", recording_id=f"vgai-{run.run}")
    bp = blueprint(n_cams)
    out.parent.mkdir(parents=True, exist_ok=True)
    rec.save(out, default_blueprint=bp)
    colors = palette(run.n)
    labels = [str(i) for i in range(run.n)]
    cost = cost_so_far(run)
    spread = velocity_spread(run.velocities)
    end = run.end or {}
    summary = {"run": run.run, "n": run.n, "steps recorded": int(len(run.steps)),
               "ts": run.ts, "final cost": _last(cost),
               "truncated": run.recording.truncated,
               "world counters": dict(zip(end.get("counter_names", []), end.get("counters", []),
                                          strict=False)),
               "messages per topic": len(run.counts)}
    rec.log("summary", rr.TextDocument(json.dumps(summary, indent=1)), static=True)
    for k, t in enumerate(run.steps):
        rec.set_time("step", sequence=int(t))
        pos, vel = run.positions[k], run.velocities[k]
        rec.log("swarm/agents", rr.Points2D(pos, radii=0.06, colors=colors, labels=labels))
        rec.log("swarm/trails", rr.LineStrips2D([run.positions[:k + 1, i] for i in range(run.n)],
                                                colors=colors, radii=0.015))
        rec.log("swarm/velocity", rr.Arrows2D(origins=pos, vectors=vel * ARROW_S, colors=colors))
        if run.links is not None:
            st = run.links[k]
            ok = st == P.LinkStatus.DELIVERED
            bad = (st == P.LinkStatus.LOST) | (st == P.LinkStatus.OVER_BUDGET)
            rec.log("swarm/links/delivered", rr.LineStrips2D(_segments(pos, ok), colors=_DELIVERED,
                                                             radii=0.008))
            rec.log("swarm/links/dropped", rr.LineStrips2D(_segments(pos, bad), colors=_DROPPED,
                                                           radii=0.012))
            rec.log("counters/delivered", rr.Scalars(float(ok.sum())))
            rec.log("counters/dropped", rr.Scalars(float(bad.sum())))
        for i, img in sorted(run.images.get(int(t), {}).items()):
            rec.log(f"camera/agent_{i}", rr.Image(img))
        if np.isfinite(cost[k]):
            rec.log("metrics/cost", rr.Scalars(float(cost[k])))
        rec.log("metrics/spread", rr.Scalars(float(spread[k])))
        for typ, per in sorted((k, v) for k, v in run.per_step.items() if k != "end"):
            rec.log(f"counters/{typ}", rr.Scalars(float(per[k])))
    rec.flush()
    rec.disconnect()


def write_png(run: RunData, out: Path, size: int = 900) -> None:
    """Trajectories (start: ring, end: dot + velocity arrow) drawn with OpenCV."""
    import cv2

    tips = run.positions[-1] + run.velocities[-1] * ARROW_S
    pts = np.concatenate([run.positions.reshape(-1, 2), tips])
    lo, hi = pts.min(0), pts.max(0)
    span = float(max(hi - lo)) or 1.0
    margin = 60
    scale = (size - 2 * margin) / span
    center = (lo + hi) / 2

    def px(p: np.ndarray) -> np.ndarray:  # y up on the figure
        q = (p - center) * scale
        return np.stack([size / 2 + q[..., 0], size / 2 - q[..., 1]], -1).round().astype(np.int32)

    img = np.full((size, size, 3), 255, np.uint8)
    colors = palette(run.n)[:, ::-1]  # BGR
    for i in range(run.n):
        c = tuple(int(x) for x in colors[i])
        path = px(run.positions[:, i])
        cv2.polylines(img, [path.reshape(-1, 1, 2)], False, c, 1, cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in path[0]), 5, c, 1, cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in path[-1]), 4, c, -1, cv2.LINE_AA)
        tip = px(tips[i])
        cv2.arrowedLine(img, tuple(int(v) for v in path[-1]), tuple(int(v) for v in tip), c, 1,
                        cv2.LINE_AA, tipLength=0.25)
    bar_m = 10 ** np.floor(np.log10(span / 4)) if span > 0 else 1.0
    y = size - 25
    cv2.line(img, (margin, y), (margin + int(bar_m * scale), y), (0, 0, 0), 2)
    cv2.putText(img, f"{bar_m:g} m", (margin, y - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA)
    title = (f"run {run.run}: N={run.n}, {len(run.steps)} steps, cost {_last(cost_so_far(run)):.4g}"
             + (" (truncated)" if run.recording.truncated else ""))
    cv2.putText(img, title, (margin, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1,
                cv2.LINE_AA)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), img):
        raise OSError(f"could not write {out}")


__all__ = ["blueprint", "cost_so_far", "palette", "write_png", "write_rrd"]
