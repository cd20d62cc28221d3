"""Visualise a run in Rerun (from a recording, or live) and as a static PNG trajectory figure.

Entities (timeline ``step``; positions in metres, world x/y as recorded; ``RunLogger`` logs
them, for ``write_rrd`` and for the live view of ``recording.live``):

    swarm/agents            Points2D, one per agent, labelled with its index
    swarm/trails            LineStrips2D, each agent's path from step 0 to t
    swarm/velocity          Arrows2D, v(t) x 0.25 s from each agent
    swarm/links/delivered   LineStrips2D, links whose message got through at t (green)
    swarm/links/dropped     LineStrips2D, links up at t whose message was lost or over budget (red)
    world3d/agents          Points3D, the agents at (x, y, altitude 40 m), labelled
    world3d/velocity        Arrows3D, v(t) x 0.25 s
    swarm/links/<class>     LineStrips2D, the link models' other fates (``LINK_CLASSES``), logged
                            once a run has shown one: in_flight (blue: delayed, arrives later),
                            collided (orange: shared medium), down (grey: sender's or
                            receiver's radio off by the failure schedule)
    world3d/links/<class>   LineStrips3D, as in 2-D, at altitude
    world3d/agent_<i>       Transform3D, agent i's position (only if images were recorded)
    world3d/agent_<i>/<cam> Transform3D + Pinhole (static): the 4 cameras' optical frames and
                            frusta (90 deg HFOV, f = W/2 px, RDF)
    camera/agent_<i>        Image, agent i's camera strip at t (only if the run recorded images)
    metrics/cost            Scalars, the cost so far: eq. (2) over the states 1..t+1
    metrics/spread          Scalars, the velocity spread at t
    counters/<type>         Scalars, messages of that type recorded at step t
    counters/delivered, counters/dropped, counters/<class>   Scalars, links per outcome at t
    summary                 TextDocument (static): run, N, steps, the world's end counters

Several runs in one recording (``recording.compare``, ``vgai viz A B ...``) each have these
entities under ``runs/<name>/`` (``RunLogger``'s ``prefix``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from vgai_world.core.constants import ALTITUDE
from vgai_world.core.cost import velocity_spread
from vgai_world.recording import codec
from vgai_world.recording.foxglove import (
    ARROW_S,
    CAMERAS,
    LINK_CLASSES,
    optical_rotation,
    palette,
)
from vgai_world.recording.reader import RunData

log = logging.getLogger(__name__)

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


def last_finite(a: np.ndarray) -> float:
    """The last finite value of ``a``, NaN if none (a truncated run's cost ends in NaN)."""
    finite = a[np.isfinite(a)]
    return float(finite[-1]) if len(finite) else float("nan")


def _segments(pos: np.ndarray, recv: np.ndarray, send: np.ndarray) -> np.ndarray:
    """(M, 2, 2) segments sender -> receiver of the links ``send[m] -> recv[m]``."""
    return np.stack([pos[send], pos[recv]], axis=1)


def blueprint(n_cameras: int):
    """The default layout: 2-D swarm | 3-D swarm | cost, counters, cameras, summary."""
    import rerun.blueprint as rrb

    right = [rrb.TimeSeriesView(origin="/metrics", name="cost"),
             rrb.TimeSeriesView(origin="/counters", name="messages and links")]
    if n_cameras:
        right.append(rrb.Grid(*[rrb.Spatial2DView(origin=f"/camera/agent_{i}",
                                                  name=f"camera {i}")
                                for i in range(min(n_cameras, 8))], name="cameras"))
    right.append(rrb.TextDocumentView(origin="/summary", name="summary"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Spatial2DView(origin="/swarm", name="swarm"),
                                        rrb.Spatial3DView(origin="/world3d", name="swarm 3-D"),
                                        rrb.Vertical(*right), column_shares=[3, 3, 2]),
                         collapse_panels=False)


class RunLogger:
    """Logs a run to a Rerun recording stream one step at a time (the entities listed above).

    ``log_step`` may be called with any subset of a step's data; steps should come in order
    (trails grow with every call). Needs nothing but the stream: the offline ``write_rrd`` and
    the live viewer (``recording.live``) both use it, so the two show the same entities.
    """

    def __init__(self, rec: Any, n: int, altitude: float = ALTITUDE, prefix: str = "") -> None:
        self.rec, self.n, self.altitude = rec, n, altitude
        self.prefix = prefix
        """Put before every entity path (``runs/<name>/`` when runs share one recording)."""
        self.colors = palette(n)
        self.labels = [str(i) for i in range(n)]
        self._trail: list[np.ndarray] = []
        self._cameras: set[int] = set()
        self._link_classes = {"delivered", "dropped"}
        """Link entities logged so far (``LINK_CLASSES``): once shown, logged every step."""

    def _z(self, pos: np.ndarray) -> np.ndarray:
        return np.column_stack([pos, np.full(len(pos), self.altitude)])

    def _log(self, path: str, *args: Any, **kwargs: Any) -> None:
        self.rec.log(self.prefix + path, *args, **kwargs)

    def log_summary(self, summary: dict[str, Any]) -> None:
        """The static summary text (JSON of ``summary``)."""
        import rerun as rr

        self._log("summary", rr.TextDocument(json.dumps(summary, indent=1)), static=True)

    def log_state(self, t: int, pos: np.ndarray, vel: np.ndarray, cost: float | None = None
                  ) -> None:
        """Agents, trails and velocities (2-D and 3-D), spread and cost of step ``t``."""
        import rerun as rr

        self.rec.set_time("step", sequence=int(t))
        self._trail.append(np.asarray(pos))
        trail = np.stack(self._trail)
        self._log("swarm/agents", rr.Points2D(pos, radii=0.06, colors=self.colors,
                                              labels=self.labels))
        self._log("swarm/trails", rr.LineStrips2D([trail[:, i] for i in range(self.n)],
                                                  colors=self.colors, radii=0.015))
        self._log("swarm/velocity", rr.Arrows2D(origins=pos, vectors=vel * ARROW_S,
                                                colors=self.colors))
        p3 = self._z(pos)
        self._log("world3d/agents", rr.Points3D(p3, radii=0.15, colors=self.colors,
                                                labels=self.labels))
        v3 = np.column_stack([vel * ARROW_S, np.zeros(len(vel))])
        self._log("world3d/velocity", rr.Arrows3D(origins=p3, vectors=v3, colors=self.colors))
        for i in sorted(self._cameras):
            self._log(f"world3d/agent_{i}", rr.Transform3D(translation=p3[i]))
        if cost is not None and np.isfinite(cost):
            self._log("metrics/cost", rr.Scalars(float(cost)))
        self._log("metrics/spread", rr.Scalars(float(velocity_spread(vel))))

    def log_links(self, t: int, pos: np.ndarray, recv: np.ndarray, send: np.ndarray,
                  status: np.ndarray,
                  detail: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        """Links of step ``t`` by fate (``LINK_CLASSES``), drawn between the positions at t:
        link e is ``send[e] -> recv[e]`` with ``LinkStatus`` code ``status[e]`` (the
        ``link_edges`` layout, ``codec.link_edges``); with the ns-3 backend's ``detail``, its
        mean rx power and SNR and its drops per reason as ``radio/*`` scalars."""
        import rerun as rr

        if detail is not None:
            self.rec.set_time("step", sequence=int(t))
            for name, val in codec.link_detail_metrics(status, detail).items():
                self._log(f"radio/{name.removeprefix('radio_')}", rr.Scalars(float(val)))

        self.rec.set_time("step", sequence=int(t))
        shown = self._link_classes
        for name, (codes, colour, radius) in LINK_CLASSES.items():
            sel = np.isin(status, codes)
            if name not in shown and not sel.any():
                continue
            shown.add(name)
            seg = list(_segments(pos, recv[sel], send[sel]))
            self._log(f"swarm/links/{name}", rr.LineStrips2D(seg, colors=colour, radii=radius))
            self._log(f"world3d/links/{name}", rr.LineStrips3D([self._z(x) for x in seg],
                                                               colors=colour, radii=radius * 1.25))
            self._log(f"counters/{name}", rr.Scalars(float(sel.sum())))

    def log_image(self, t: int, i: int, img: np.ndarray, pos: np.ndarray | None = None) -> None:
        """Agent i's camera strip at t; the first one also logs its 4 camera frusta."""
        import rerun as rr

        self.rec.set_time("step", sequence=int(t))
        if i not in self._cameras:
            self._cameras.add(i)
            h, w = img.shape[0], img.shape[1] // len(CAMERAS)
            for name, az in CAMERAS:
                ent = f"world3d/agent_{i}/{name}"
                self._log(ent, rr.Transform3D(mat3x3=optical_rotation(az)), static=True)
                self._log(ent, rr.Pinhole(focal_length=w / 2, width=w, height=h,
                                          camera_xyz=rr.ViewCoordinates.RDF,
                                          image_plane_distance=0.4), static=True)
            if pos is not None:
                self._log(f"world3d/agent_{i}", rr.Transform3D(translation=self._z(pos)[i]))
        self._log(f"camera/agent_{i}", rr.Image(img))

    def log_counts(self, t: int, counts: dict[str, int]) -> None:
        """Messages of each type recorded at step ``t``."""
        import rerun as rr

        self.rec.set_time("step", sequence=int(t))
        for typ, c in sorted(counts.items()):
            self._log(f"counters/{typ}", rr.Scalars(float(c)))


def n_cameras(run: RunData) -> int:
    """How many agents have a recorded camera strip (the blueprint's camera grid)."""
    return len({i for imgs in run.images.values() for i in imgs})


def log_run(lg: RunLogger, run: RunData, extra: dict[str, Any] | None = None) -> None:
    """Log every recorded step of ``run`` with ``lg``, after its summary (``extra`` appended)."""
    cost = cost_so_far(run)
    end = run.end or {}
    lg.log_summary({"run": run.run, "n": run.n, "steps recorded": int(len(run.steps)),
                    "ts": run.ts, "final cost": last_finite(cost),
                    "truncated": run.recording.truncated,
                    "world counters": dict(zip(end.get("counter_names", []),
                                               end.get("counters", []), strict=False)),
                    "messages per topic": len(run.counts), **(extra or {})})
    for k, t in enumerate(run.steps):
        pos = run.positions[k]
        for i, img in sorted(run.images.get(int(t), {}).items()):
            lg.log_image(int(t), i, img, pos)
        lg.log_state(int(t), pos, run.velocities[k], float(cost[k]))
        if run.links is not None:
            e = run.links.edges(k)
            lg.log_links(int(t), pos, e.recv, e.send, run.links.values(k),
                         run.link_detail.get(int(t)))
        lg.log_counts(int(t), {typ: int(per[k]) for typ, per in run.per_step.items()
                               if typ != "end"})


def write_rrd(run: RunData, out: Path) -> None:
    """Log the run to a Rerun recording saved at ``out`` (blueprint included)."""
    import rerun as rr

    rec = rr.RecordingStream("vgai", recording_id=f"vgai-{run.run}")
    out.parent.mkdir(parents=True, exist_ok=True)
    rec.save(out, default_blueprint=blueprint(n_cameras(run)))
    log_run(RunLogger(rec, run.n), run)
    rec.flush()
    rec.disconnect()


def extent(runs: list[RunData]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners of the box holding every path and final velocity arrow of ``runs``."""
    pts = np.concatenate([np.concatenate([r.positions.reshape(-1, 2),
                                          r.positions[-1] + r.velocities[-1] * ARROW_S])
                          for r in runs])
    return pts.min(0), pts.max(0)


def draw_panel(run: RunData, name: str, size: int = 900,
               box: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(size, size, 3) BGR figure of the run's trajectories (start: ring, end: dot + velocity
    arrow), titled ``run <name>``, framing ``box`` (``extent``; default the run's own)."""
    import cv2

    tips = run.positions[-1] + run.velocities[-1] * ARROW_S
    lo, hi = box if box is not None else extent([run])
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
    cv2.putText(img, "x right, y up, in metres; ring: start, dot: end", (margin, size - 8),
                cv2.FONT_HERSHEY_SIMPLEX, 0.4, (90, 90, 90), 1, cv2.LINE_AA)
    # legend arrow: a speed whose ARROW_S seconds of travel is at least 30 px
    ref = float(max(1, np.ceil(30 / (ARROW_S * scale))))
    x0 = size - margin - 230
    cv2.arrowedLine(img, (x0, y), (x0 + int(ref * ARROW_S * scale), y), (0, 0, 0), 1,
                    cv2.LINE_AA, tipLength=0.25)
    cv2.putText(img, f"final velocity, {ref:g} m/s (arrow: {ARROW_S:g} s of travel)",
                (x0, y - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    title = (f"run {name}: N={run.n}, {len(run.steps)} steps, cost (velocity spread) "
             f"{last_finite(cost_so_far(run)):.4g}"
             + (" (truncated)" if run.recording.truncated else ""))
    cv2.putText(img, title, (margin, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1,
                cv2.LINE_AA)
    return img


def save_png(img: np.ndarray, out: Path) -> None:
    """Write the BGR figure ``img`` to ``out`` (its directory created); OSError if it cannot."""
    import cv2

    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), img):
        raise OSError(f"could not write {out}")


def write_png(run: RunData, out: Path, size: int = 900) -> None:
    """Trajectories (start: ring, end: dot + velocity arrow) drawn with OpenCV."""
    save_png(draw_panel(run, run.run, size), out)


__all__ = ["RunLogger", "blueprint", "cost_so_far", "draw_panel", "extent", "last_finite",
           "log_run", "n_cameras", "palette", "save_png", "write_png", "write_rrd"]
