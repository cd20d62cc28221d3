"""Figures a reader can interpret: `vgai plot` (the paper's Fig. 8) draws, in every panel, the
controller's name and its cost, the axes note (metres about the flock's centre), a metre scale
bar and a velocity legend arrow drawn at the same pixels-per-m/s as the agents' arrows.
(`vgai viz --png`: tests/recording/test_record_replay.py.)"""

from __future__ import annotations

import re

import cv2

from vgai.cli import main
from vgai_train import plotting


class _Spy:
    """Records what cv2.putText / cv2.arrowedLine draw, and draws it."""

    def __init__(self, monkeypatch) -> None:
        self.texts: list[str] = []
        self.arrows: list[tuple[tuple[int, int], tuple[int, int]]] = []
        put, arrow = cv2.putText, cv2.arrowedLine

        def put_text(img, text, *a, **k):
            self.texts.append(text)
            return put(img, text, *a, **k)

        def arrowed(img, p, q, *a, **k):
            self.arrows.append((tuple(p), tuple(q)))
            return arrow(img, p, q, *a, **k)

        monkeypatch.setattr(plotting.cv2, "putText", put_text)
        monkeypatch.setattr(plotting.cv2, "arrowedLine", arrowed)


def test_fig8_panels_have_costs_axes_scale_bar_and_velocity_legend(tmp_path, monkeypatch, capsys):
    spy = _Spy(monkeypatch)
    out = tmp_path / "fig8.png"
    n, instants = 6, [0, 10, 20]
    assert main(["plot", "--controller", "centralized,local", "--n", str(n), "--steps", "20",
                 "--instants", ",".join(map(str, instants)), "--out", str(out)]) == 0
    panels = len(instants) * 2
    titles = [t for t in spy.texts if " t=" in t]
    assert len(titles) == panels
    for name in ("centralized", "local"):
        costs = {float(m.group(1)) for t in titles
                 if (m := re.fullmatch(rf"{name}, cost ([0-9.e+-]+)  t=\d+", t))}
        assert len(costs) == 1 and costs.pop() > 0, titles  # one cost per controller, labelled
    assert sum(t.startswith("x, y in m (+-") for t in spy.texts) == panels  # axes note
    bars = [t for t in spy.texts if re.fullmatch(r"[0-9.e+-]+ m", t)]
    assert len(bars) == panels  # a metre scale bar in every panel
    assert spy.texts.count("v: 2 m/s") == panels  # the velocity legend ...
    cell, k = 360, plotting.ARROW_PX_PER_MPS  # the legend's place in each panel, 2 m/s long
    legend = [a for a in spy.arrows if a == ((cell - 100, cell - 12), (cell - 100 + 2 * k,
                                                                         cell - 12))]
    assert len(legend) == panels
    assert len(spy.arrows) == panels * (n + 1)  # and one arrow per agent
    img = cv2.imread(str(out))
    assert img.shape == (2 * cell, len(instants) * cell, 3) and (img < 250).any()
