"""PNG figures drawn with OpenCV (already a dependency): training curves and trajectory
snapshots like the paper's Fig. 8."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

_COLORS = [(200, 80, 30), (30, 120, 220), (40, 160, 40), (160, 40, 160), (0, 0, 0)]


def _frame(w: int, h: int) -> np.ndarray:
    return np.full((h, w, 3), 255, np.uint8)


def line_plot(path: Path, series: dict[str, tuple[np.ndarray, np.ndarray]], xlabel: str,
              ylabel: str, log_y: bool = True, size: tuple[int, int] = (720, 440)) -> None:
    """Lines of (x, y) per label, with axes, tick labels and a legend."""
    w, h = size
    img = _frame(w, h)
    left, right, top, bottom = 70, 20, 20, 50
    xs = np.concatenate([np.asarray(x, float) for x, _ in series.values()])
    ys = np.concatenate([np.asarray(y, float) for _, y in series.values()])
    ok = np.isfinite(ys) & ((ys > 0) if log_y else True)
    if not ok.any():
        ys, ok = np.ones(1), np.ones(1, bool)
        xs = np.zeros(1)
    tf = (lambda v: np.log10(np.maximum(v, 1e-12))) if log_y else (lambda v: v)
    x0, x1 = float(xs.min()), float(xs.max()) or 1.0
    y0, y1 = float(tf(ys[ok]).min()), float(tf(ys[ok]).max())
    if y1 - y0 < 1e-9:
        y0, y1 = y0 - 0.5, y1 + 0.5
    if x1 - x0 < 1e-9:
        x1 = x0 + 1

    def px(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        u = left + (np.asarray(x) - x0) / (x1 - x0) * (w - left - right)
        v = top + (1 - (tf(np.asarray(y)) - y0) / (y1 - y0)) * (h - top - bottom)
        return np.stack([u, v], -1).astype(np.int32)

    cv2.rectangle(img, (left, top), (w - right, h - bottom), (0, 0, 0), 1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k in range(5):
        yv = y0 + (y1 - y0) * k / 4
        v = int(top + (1 - k / 4) * (h - top - bottom))
        cv2.putText(img, f"{10 ** yv if log_y else yv:.3g}", (5, v + 4), font, 0.4, (0, 0, 0), 1)
        xv = x0 + (x1 - x0) * k / 4
        u = int(left + k / 4 * (w - left - right))
        cv2.putText(img, f"{xv:.0f}", (u - 10, h - bottom + 16), font, 0.4, (0, 0, 0), 1)
    cv2.putText(img, xlabel, (w // 2 - 40, h - 10), font, 0.5, (0, 0, 0), 1)
    cv2.putText(img, ylabel, (5, 14), font, 0.45, (0, 0, 0), 1)
    for i, (label, (x, y)) in enumerate(series.items()):
        col = _COLORS[i % len(_COLORS)]
        y = np.asarray(y, float)
        m = np.isfinite(y) & ((y > 0) if log_y else True)
        if m.sum() > 1:
            cv2.polylines(img, [px(np.asarray(x)[m], y[m])], False, col, 2, cv2.LINE_AA)
        cv2.putText(img, label, (w - right - 200, top + 18 + 18 * i), font, 0.5, col, 1)
    cv2.imwrite(str(path), img)


ARROW_PX_PER_MPS = 12
"""Velocity arrows of trajectory_snapshots: pixels per m/s (the legend shows one)."""


def trajectory_snapshots(path: Path, panels: dict[str, tuple[np.ndarray, np.ndarray]],
                         instants: list[int], cell: int = 360) -> None:
    """One row per controller: positions (dots) and velocity arrows at ``instants``.

    panels[label] = (positions (T+1, N, 2), velocities (T+1, N, 2)); label names the
    controller and its cost. Each panel is centred on the flock's mean position, with x and y
    in metres (a scale bar) and a legend arrow for the velocities; all panels share one
    scale."""
    rows = []
    font = cv2.FONT_HERSHEY_SIMPLEX
    span = max(float(np.abs(pos[t] - pos[t].mean(0)).max())
               for pos, _ in panels.values() for t in instants)
    scale = (cell * 0.42) / max(span, 1e-6)  # one scale for every panel, so rows compare
    for label, (pos, vel) in panels.items():
        tiles = []
        for t in instants:
            img = _frame(cell, cell)
            c = pos[t].mean(0)
            p = (pos[t] - c) * scale * np.array([1, -1]) + cell / 2
            for (u, v), d in zip(p, vel[t] * np.array([1, -1]), strict=True):
                q = (int(u), int(v))
                tip = (int(u + d[0] * ARROW_PX_PER_MPS), int(v + d[1] * ARROW_PX_PER_MPS))
                cv2.arrowedLine(img, q, tip, (30, 120, 220), 1, cv2.LINE_AA, tipLength=0.3)
                cv2.circle(img, q, 3, (200, 80, 30), -1, cv2.LINE_AA)
            cv2.putText(img, f"{label}  t={t}", (6, 16), font, 0.45, (0, 0, 0), 1)
            _legend(img, scale, cell)
            cv2.rectangle(img, (0, 0), (cell - 1, cell - 1), (180, 180, 180), 1)
            tiles.append(img)
        rows.append(np.concatenate(tiles, axis=1))
    cv2.imwrite(str(path), np.concatenate(rows, axis=0))


def _legend(img: np.ndarray, scale: float, cell: int) -> None:
    """Axes (x right, y up, metres from the flock's centre), a scale bar and a velocity arrow."""
    font, grey = cv2.FONT_HERSHEY_SIMPLEX, (90, 90, 90)
    half = cell / 2 / scale
    bar = float(10 ** np.floor(np.log10(max(half, 1e-6))))
    y = cell - 12
    cv2.line(img, (8, y), (8 + int(bar * scale), y), (0, 0, 0), 2)
    cv2.putText(img, f"{bar:g} m", (10, y - 6), font, 0.38, (0, 0, 0), 1)
    cv2.putText(img, f"x, y in m (+-{half:.1f} m about the centre)", (6, 32), font, 0.35, grey, 1)
    x0 = cell - 100
    cv2.arrowedLine(img, (x0, y), (x0 + 2 * ARROW_PX_PER_MPS, y), (30, 120, 220), 1,
                    cv2.LINE_AA, tipLength=0.3)
    cv2.putText(img, "v: 2 m/s", (x0 + 2 * ARROW_PX_PER_MPS + 6, y + 4), font, 0.38, grey, 1)


def smooth(y: np.ndarray, k: int) -> np.ndarray:
    k = max(1, min(int(k), len(y)))
    return np.convolve(y, np.ones(k) / k, mode="valid") if len(y) else y


__all__ = ["line_plot", "smooth", "trajectory_snapshots"]
