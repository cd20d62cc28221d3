"""Several recorded runs side by side: one Rerun recording and one PNG (``vgai viz A B ...``).

Every run is logged by its own ``viz.RunLogger`` under ``runs/<name>/`` (the entities of
``viz``, e.g. ``runs/<name>/swarm/agents``, ``runs/<name>/metrics/cost``), all on the one
``step`` timeline, so scrubbing moves every run at once. ``<name>`` is the run id the
recording names (its file stem if none), made unique in the order given: the second ``r1``
becomes ``r1-2`` (``unique_names``). The blueprint puts one 2-D swarm view per run in a row
and every run's cost on one time-series plot (each run's curve in its own colour, named after
it); the other entities (3-D view, cameras, counters) are in the entity tree. The PNG does
the same: one trajectory panel per run, all at one scale, above one cost plot.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vgai_world.recording.foxglove import palette
from vgai_world.recording.reader import RunData
from vgai_world.recording.viz import (
    RunLogger,
    cost_so_far,
    draw_panel,
    extent,
    last_finite,
    log_run,
    save_png,
)

log = logging.getLogger(__name__)

PREFIX = "runs"
"""Root of every run's entities: ``runs/<name>/...``."""


def unique_names(names: Sequence[str]) -> list[str]:
    """``names`` in order, each repeat suffixed ``-2``, ``-3``, ... past every name taken, so
    ``[a, a, a-2]`` gives ``[a, a-3, a-2]``: a name given as is keeps it."""
    given = set(names)
    taken: set[str] = set()
    out = []
    for name in names:
        new, k = name, 1
        # a repeat must not take a later run's own name, or that run would be the renamed one
        while new in taken or (new != name and new in given):
            k += 1
            new = f"{name}-{k}"
        taken.add(new)
        out.append(new)
    return out


def run_names(runs: Sequence[RunData]) -> list[str]:
    """Each run's entity-path name: its run id, else its file's stem, made unique."""
    # run ids are [A-Za-z0-9_-] (protocol.check_run); a file stem may hold anything, and a
    # '/' or space would split or escape the entity path
    wanted = [run.run or re.sub(r"[^A-Za-z0-9_-]", "_", run.recording.path.stem)
              for run in runs]
    names = unique_names(wanted)
    for run, want, name in zip(runs, wanted, names, strict=True):
        if name != want:
            log.info("%s: run %s is shown as %s (an earlier recording has that name)",
                     run.recording.path, want, name)
    return names


def compare_blueprint(names: Sequence[str]):
    """One 2-D swarm view per run side by side above one plot of every run's cost."""
    import rerun.blueprint as rrb

    swarms = [rrb.Spatial2DView(origin=f"/{PREFIX}/{n}/swarm", name=n) for n in names]
    cost = rrb.TimeSeriesView(origin=f"/{PREFIX}", name="cost",
                              contents=[f"/{PREFIX}/{n}/metrics/cost" for n in names])
    summaries = rrb.Tabs(*[rrb.TextDocumentView(origin=f"/{PREFIX}/{n}/summary",
                                                name=f"{n} summary") for n in names])
    return rrb.Blueprint(rrb.Vertical(rrb.Horizontal(*swarms),
                                      rrb.Horizontal(cost, summaries, column_shares=[3, 1]),
                                      row_shares=[3, 2]),
                         collapse_panels=False)


def write_compare_rrd(runs: Sequence[RunData], names: Sequence[str], out: Path) -> None:
    """Log ``runs`` into one Rerun recording at ``out``, run k under ``runs/<names[k]>/``."""
    import rerun as rr

    rec = rr.RecordingStream("vgai", recording_id="vgai-compare-" + "+".join(names))
    out.parent.mkdir(parents=True, exist_ok=True)
    rec.save(out, default_blueprint=compare_blueprint(names))
    for run, name, colour in zip(runs, names, palette(len(runs)), strict=True):
        prefix = f"{PREFIX}/{name}/"
        # the overlaid plot's legend names the run, not the entity's last part ("cost")
        rec.log(prefix + "metrics/cost", rr.SeriesLines(colors=colour, names=name),
                static=True)
        log_run(RunLogger(rec, run.n, prefix=prefix), run,
                {"shown as": name, "file": str(run.recording.path)})
    rec.flush()
    rec.disconnect()


def draw_cost_plot(runs: Sequence[RunData], names: Sequence[str], width: int, height: int
                   ) -> np.ndarray:
    """(height, width, 3) BGR plot of each run's cost so far against the step, one colour per
    run (``palette``, as in the Rerun plot), with a legend of names and final costs."""
    import cv2

    left, right, top, bottom = 90, 30, 45, 50
    img = np.full((height, width, 3), 255, np.uint8)
    curves = [(r.steps, cost_so_far(r)) for r in runs]
    t0 = min(int(s[0]) for s, _ in curves)
    t1 = max(int(s[-1]) for s, _ in curves)
    top_cost = max((float(np.nanmax(c)) for _, c in curves if np.isfinite(c).any()), default=1.0)
    y_max = top_cost * 1.05 or 1.0  # headroom so the highest curve is not drawn on the frame
    w, h = width - left - right, height - top - bottom

    def px(t: np.ndarray, c: np.ndarray) -> np.ndarray:
        x = left + (t - t0) / max(t1 - t0, 1) * w
        y = top + h - c / y_max * h
        return np.stack([x, y], -1).round().astype(np.int32)

    font, black, grey = cv2.FONT_HERSHEY_SIMPLEX, (0, 0, 0), (150, 150, 150)
    for f in np.linspace(0, 1, 5):
        y = int(round(top + h - f * h))
        cv2.line(img, (left, y), (left + w, y), (235, 235, 235), 1)
        cv2.putText(img, f"{f * y_max:.3g}", (8, y + 4), font, 0.4, black, 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (left + w, top + h), grey, 1)
    for t in sorted({t0, (t0 + t1) // 2, t1}):
        x = int(px(np.array([t]), np.array([0.0]))[0, 0])
        cv2.putText(img, str(t), (x - 8, top + h + 18), font, 0.4, black, 1, cv2.LINE_AA)
    cv2.putText(img, "step", (left + w // 2 - 15, height - 10), font, 0.45, black, 1,
                cv2.LINE_AA)
    cv2.putText(img, "cost so far (eq. 2: velocity spread summed over the steps), per run",
                (left, 28), font, 0.6, black, 1, cv2.LINE_AA)
    colours = palette(len(runs))[:, ::-1]  # BGR, the Rerun plot's colours
    for k, ((steps, cost), name) in enumerate(zip(curves, names, strict=True)):
        c = tuple(int(x) for x in colours[k])
        ok = np.isfinite(cost)  # a truncated run's last row has no cost
        if ok.sum() > 1:
            cv2.polylines(img, [px(steps[ok], cost[ok]).reshape(-1, 1, 2)], False, c, 2,
                          cv2.LINE_AA)
        elif ok.any():
            cv2.circle(img, tuple(int(v) for v in px(steps[ok], cost[ok])[0]), 3, c, -1)
        y = top + 20 + 20 * k  # top left: cumulative costs rise to the right, so it stays clear
        cv2.line(img, (left + 12, y - 4), (left + 42, y - 4), c, 2, cv2.LINE_AA)
        cv2.putText(img, f"{name}: {last_finite(cost):.4g}", (left + 50, y), font, 0.45, black, 1,
                    cv2.LINE_AA)
    return img


def write_compare_png(runs: Sequence[RunData], names: Sequence[str], out: Path,
                      size: int = 900) -> None:
    """One ``size``-pixel trajectory panel per run in a row, all framing the same box so their
    paths compare by eye, above one cost plot (``size // 2`` high) of every run."""
    import cv2

    box = extent(list(runs))
    row = np.hstack([draw_panel(r, n, size, box) for r, n in zip(runs, names, strict=True)])
    for k in range(1, len(runs)):
        cv2.line(row, (k * size, 0), (k * size, size - 1), (150, 150, 150), 1)
    plot = draw_cost_plot(runs, names, row.shape[1], size // 2)
    save_png(np.vstack([row, plot]), out)


__all__ = ["PREFIX", "compare_blueprint", "draw_cost_plot", "run_names", "unique_names",
           "write_compare_png", "write_compare_rrd"]
