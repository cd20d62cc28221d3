"""SwarmRenderer: geometry of the views, determinism, environments, agreement with MuJoCo's own
per-camera Renderer, and the ImageSource used by rollouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

import vgai_world.render  # noqa: F401  (MUJOCO_GL default before mujoco loads)
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.render.renderer import RenderConfig, SwarmRenderer, make_image_source, project
from vgai_world.render.scene import CAMERA_ORDER, quadrotor_mesh

H, W = 72, 128


@pytest.fixture(scope="module")
def pair():
    with SwarmRenderer(2, RenderConfig(width=W, height=H, gray=True)) as r:
        yield r


def at(bearing_deg: float, dist: float) -> np.ndarray:
    """Drone 0 at the origin, drone 1 at this bearing (ccw from +x) and distance."""
    b = math.radians(bearing_deg)
    return np.array([[0.0, 0.0], [dist * math.cos(b), dist * math.sin(b)]])


def footprint(r: SwarmRenderer, pos: np.ndarray) -> np.ndarray:
    """Mask of pixels of drone 0's strip that change when drone 1 is placed at pos[1]
    (reference: drone 1 on top of drone 0, hence inside its near clip, invisible)."""
    img = r.render(pos)[0].astype(int)
    ref = r.render(np.zeros((2, 2)))[0].astype(int)
    return np.abs(img - ref) > 12


def view_columns(mask: np.ndarray) -> dict[int, np.ndarray]:
    cols = np.flatnonzero(mask.any(axis=0))
    return {k: cols[(cols >= k * W) & (cols < (k + 1) * W)] - k * W for k in range(4)
            if ((cols >= k * W) & (cols < (k + 1) * W)).any()}


@pytest.mark.parametrize("bearing, dist, cam", [
    (0.0, 1.5, "front"), (20.0, 1.2, "front"), (-30.0, 2.0, "front"),
    (100.0, 2.0, "front_left"), (-60.0, 1.0, "front_right"), (170.0, 1.5, "rear"),
    (-150.0, 3.0, "rear"),
])
def test_neighbour_appears_in_the_expected_camera_and_column(pair, bearing, dist, cam):
    mask = footprint(pair, at(bearing, dist))
    seen = view_columns(mask)
    k = CAMERA_ORDER.index(cam)
    assert list(seen) == [k], f"drone seen in views {list(seen)}, expected only {cam}"
    kp, col, depth = project(at(bearing, dist)[1:], W)
    assert kp[0] == k and depth[0] > 0
    # the blob spans the projection of the mesh's vertices, to a pixel
    verts = quadrotor_mesh()["vertex"][:, :2] + at(bearing, dist)[1]
    _, vcols, _ = project(verts, W)
    assert abs(seen[k].min() - vcols.min()) <= 1.0, (seen[k].min(), vcols.min())
    assert abs(seen[k].max() + 1 - vcols.max()) <= 1.0, (seen[k].max() + 1, vcols.max())
    # and its centre is near the projection of the drone's centre (off-axis and near, a 3D
    # drone's silhouette is not centred on it: 3 px at 1 m and 30 degrees off-axis)
    centre = (seen[k].min() + seen[k].max() + 1) / 2
    assert abs(centre - col[0]) <= 4.0, (centre, col[0])
    # at the cameras' height a level drone sits on the image's middle row
    rows = np.flatnonzero(mask.any(axis=1))
    assert rows.min() <= H / 2 <= rows.max() + 1


def test_nearer_drone_is_larger(pair):
    widths = []
    for dist in (1.0, 2.0, 4.0):
        cols = view_columns(footprint(pair, at(0.0, dist)))[1]
        widths.append(cols.max() - cols.min() + 1)
    assert widths[0] > 1.6 * widths[1] > 1.6 * 1.6 * widths[2] * 0.8
    # pinhole: apparent width ~ 1/distance (the 0.33 m body spans ~W/2 * 0.33 / d pixels)
    assert widths[0] == pytest.approx(W / 2 * 0.33 / 1.0, rel=0.35)


def test_drone_behind_is_only_in_the_rear_camera(pair):
    seen = view_columns(footprint(pair, at(180.0, 1.5)))
    assert list(seen) == [CAMERA_ORDER.index("rear")]
    # dead behind: the middle of the rear view
    assert abs((seen[3].min() + seen[3].max() + 1) / 2 - W / 2) <= 2


def test_own_drone_is_never_visible(pair):
    # with drone 1 far out of sight, the strip is the bare environment: sky above, ground
    # below, and no dark drone pixels near the view edges where the own rotors would be
    img = pair.render(np.array([[0.0, 0.0], [500.0, 0.0]]))[0]
    ref = pair.render(np.zeros((2, 2)))[0]
    assert np.array_equal(img[:, :3 * W], ref[:, :3 * W])  # rear, front_left, front_right
    assert img[: H // 3].std() < 2  # the sky is uniform


def test_same_state_same_pixels():
    pos = np.array([[0.0, 0.0], [1.0, 0.5], [-0.7, 1.1], [0.3, -1.4]])
    rc = RenderConfig(width=64, height=36, gray=False)
    with SwarmRenderer(4, rc) as a:
        first, second = a.render(pos), a.render(pos)
    with SwarmRenderer(4, rc) as b:
        third = b.render(pos)
    assert first.shape == (4, 36, 4 * 64, 3) and first.dtype == np.uint8
    assert np.array_equal(first, second) and np.array_equal(first, third)


def test_environments_differ():
    pos = np.array([[0.0, 0.0], [1.0, 0.5], [-0.7, 1.1]])
    imgs = {}
    for env in ("plain", "mountain"):
        with SwarmRenderer(3, RenderConfig(width=64, height=36, env=env, gray=False)) as r:
            imgs[env] = r.render(pos).astype(float)
    p, m = imgs["plain"], imgs["mountain"]
    # mountain: terrain rises above the horizon, so the upper half is no longer just sky
    upper = slice(0, 18)
    assert m[:, upper].std() > p[:, upper].std() + 10
    assert np.abs(p.mean(axis=(0, 1, 2)) - m.mean(axis=(0, 1, 2))).max() > 5


def test_gray_is_the_luma_of_rgb():
    import cv2

    pos = np.array([[0.0, 0.0], [1.0, 0.3]])
    with SwarmRenderer(2, RenderConfig(width=64, height=36, gray=False)) as r:
        rgb = r.render(pos)
    with SwarmRenderer(2, RenderConfig(width=64, height=36, gray=True)) as r:
        gray = r.render(pos)
    assert gray.shape == (2, 36, 256)
    assert np.array_equal(gray[0], cv2.cvtColor(rgb[0], cv2.COLOR_RGB2GRAY))


def test_agrees_with_one_mujoco_renderer_per_camera():
    """Culling and viewports change nothing visible. The last agent's first view sits at the
    framebuffer's origin and matches exactly; elsewhere the viewport offset can move a
    rasterised edge by a sub-pixel (llvmpipe snaps to a fixed-point grid in window
    coordinates), so a few pixels differ."""
    import mujoco

    rng = np.random.default_rng(3)
    n = 6
    pos = rng.uniform(-2, 2, (n, 2))
    with SwarmRenderer(n, RenderConfig(width=W, height=H, gray=False)) as r:
        fast = r.render(pos)
        model = r.model
        one = r.render_agent(pos, n - 1)
    model.vis.global_.offwidth, model.vis.global_.offheight = W, H
    data = mujoco.MjData(model)
    data.qpos[:] = pos.reshape(-1)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, H, W) as ref:
        naive = np.empty_like(fast)
        for i in range(n):
            for k, c in enumerate(CAMERA_ORDER):
                ref.update_scene(data, camera=f"drone{i}_cam{c}")
                naive[i, :, k * W:(k + 1) * W] = ref.render()
    assert np.array_equal(fast[n - 1, :, :W], naive[n - 1, :, :W])
    assert np.array_equal(one, fast[n - 1])  # render_agent draws at the same place
    diff = np.abs(fast.astype(int) - naive.astype(int))
    assert (diff > 0).mean() < 0.01 and diff.mean() < 0.5


@pytest.mark.parametrize("env, spread", [("plain", 1.5), ("mountain", 1.5), ("mountain", 40.0)])
def test_culling_is_conservative(env, spread, monkeypatch):
    """Drawing every drone and terrain wedge in every view gives the same pixels as drawing
    only those the culling keeps (a swarm spread over 80 m widens the wedges' margin)."""
    rng = np.random.default_rng(5)
    pos = rng.uniform(-spread, spread, (8, 2))
    with SwarmRenderer(8, RenderConfig(width=64, height=36, env=env)) as r:
        culled = r.render(pos)
        kept = [len(s) for s in r.wedges_seen(pos)]
        everything = ~np.eye(8, dtype=bool)[:, None, :].repeat(4, axis=1)
        monkeypatch.setattr(r, "visible", lambda p: everything)
        monkeypatch.setattr(r, "wedges_seen", lambda p: [frozenset(g for g, _, _ in r._wedges)] * 4)
        drawn_all = r.render(pos)
    assert np.array_equal(culled, drawn_all)
    if env == "mountain":
        assert max(kept) < 12  # the culling does something


def test_image_source_in_a_rollout():
    from vgai_world.core.expert import CentralizedController
    from vgai_world.core.rollout import rollout

    cfg = FlockConfig(n=4, steps=3, min_degree=1)
    with make_image_source(cfg, RenderConfig(width=32, height=18)) as src:
        traj = rollout(cfg, CentralizedController(cfg.rho), images=src, keep_images=True)
    assert traj.images is not None and traj.images.shape == (3, 4, 18, 128)
    assert traj.images.dtype == np.uint8 and traj.images.std() > 0


def test_degradation_inside_the_renderer():
    from vgai_world.render.degrade import box_blur

    pos = np.array([[0.0, 0.0], [1.0, 0.3]])
    rc = RenderConfig(width=64, height=36)
    with SwarmRenderer(2, rc) as r:
        clean = r.render(pos)
    with SwarmRenderer(2, rc.replace(degrade="blur")) as r:
        assert np.array_equal(r.render(pos), box_blur(clean))
    runs = []
    for _ in range(2):
        with SwarmRenderer(2, rc.replace(degrade="noise", degrade_seed=7)) as r:
            runs.append((r.render(pos), r.render(pos)))
            r.reset_degradation()
            again = r.render(pos)
    (a1, a2), (b1, b2) = runs
    assert np.array_equal(a1, b1) and np.array_equal(a2, b2)  # reproducible per episode
    assert np.array_equal(again, a1)  # after reset_degradation, frame 0 again
    assert not np.array_equal(a1, a2)  # fresh noise every step
    assert np.var(a1.astype(float) - clean) == pytest.approx(100, rel=0.15)  # some pixels clip


def test_render_config_validation():
    with pytest.raises(ConfigError, match="env"):
        RenderConfig(env="moon")
    with pytest.raises(ConfigError, match="width"):
        RenderConfig(width=3)
    with pytest.raises(ConfigError, match="degrade"):
        RenderConfig(degrade="fog")
    assert (RenderConfig.preset("paper").height, RenderConfig.preset("paper").width) == (144, 256)


def test_positions_shape_is_checked(pair):
    with pytest.raises(ValueError, match="n=2"):
        pair.render(np.zeros((3, 2)))


def test_render_command_writes_a_contact_sheet(tmp_path):
    import cv2

    from vgai.cli import main

    out = tmp_path / "sheet.png"
    assert main(["render", "--n", "6", "--seed", "1", "--agent", "2", "--preset", "tiny",
                 "--env", "mountain", "--degrade", "blur", "--min-degree", "1",
                 "--out", str(out)]) == 0
    sheet = cv2.imread(str(out))
    assert sheet is not None and sheet.shape[1] == 4 * 64 * 4  # tiny views enlarged 4x
    assert main(["render", "--n", "6", "--agent", "9", "--out", str(out)]) == 2


def test_several_passes_when_the_framebuffer_is_too_small(monkeypatch):
    import vgai_world.render.renderer as render_mod

    rng = np.random.default_rng(11)
    pos = rng.uniform(-1.5, 1.5, (5, 2))
    rc = RenderConfig(width=64, height=36)
    with SwarmRenderer(5, rc) as r:
        one_pass = r.render(pos)
    monkeypatch.setattr(render_mod, "MAX_FRAMEBUFFER", 2 * 36)
    with SwarmRenderer(5, rc) as r:
        assert r.rows == 2
        passes = r.render(pos)
    # agent 4 sits on the framebuffer's bottom row both times: identical; the others moved
    # rows, so only sub-pixel edge shifts may differ, and never the agent order
    assert np.array_equal(passes[4], one_pass[4])
    diff = np.abs(passes.astype(int) - one_pass.astype(int))
    assert (diff > 0).mean() < 0.01


@pytest.mark.parametrize("env, gray, degrade", [("plain", True, "none"),
                                                ("mountain", False, "noise")])
def test_drawing_threads_give_the_same_pixels(env, gray, degrade, monkeypatch):
    """Each drawing process draws its chunk of agents at the framebuffer rows one thread would
    use, so every thread count gives the same bits, also across several passes and with the
    noise stream going on from frame to frame."""
    import vgai_world.render.renderer as render_mod

    rng = np.random.default_rng(5)
    pos = rng.uniform(-3.0, 3.0, (24, 2))
    rc = RenderConfig(width=64, height=36, env=env, gray=gray, degrade=degrade)
    frames = {}
    for threads, max_fb in ((1, 16384), (2, 16384), (3, 16384), (2, 16 * 36), (1, 16 * 36)):
        monkeypatch.setattr(render_mod, "MAX_FRAMEBUFFER", max_fb)
        with SwarmRenderer(24, rc, threads=threads) as r:
            frames[threads, max_fb] = [r.render(pos + 0.2 * k) for k in range(3)]
            assert len(r._workers) == threads - 1 and not r._broken
    for key in ((2, 16384), (3, 16384)):
        assert all(np.array_equal(a, b) for a, b in zip(frames[key], frames[1, 16384],
                                                        strict=True)), key
    assert all(np.array_equal(a, b) for a, b in zip(frames[2, 576], frames[1, 576],
                                                    strict=True))
    assert not np.array_equal(frames[1, 16384][0], frames[1, 16384][1])  # the swarm moved


def test_a_dead_drawing_process_costs_no_image(caplog):
    """A drawing process that dies (here: killed) is dropped with one error line; its chunk
    and every later one is drawn on the calling thread, with the same pixels."""
    import logging

    pos = np.random.default_rng(6).uniform(-3.0, 3.0, (16, 2))
    rc = RenderConfig(width=64, height=36)
    with SwarmRenderer(16, rc, threads=1) as one:
        want = [one.render(pos + 0.1 * k) for k in range(3)]
    with SwarmRenderer(16, rc, threads=2) as r:
        got = [r.render(pos)]
        r._workers[0]._proc.kill()
        r._workers[0]._proc.wait()
        with caplog.at_level(logging.ERROR, logger="vgai_world.render.renderer"):
            got += [r.render(pos + 0.1 * k) for k in (1, 2)]
        assert r._broken and not r._workers
    assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
    assert len([m for m in caplog.messages if "drawing in parallel failed" in m]) == 1


def test_render_threads_come_from_the_environment(monkeypatch):
    from vgai_world.render.glenv import render_threads

    monkeypatch.setenv("VGAI_RENDER_THREADS", "3")
    assert render_threads() == 3
    monkeypatch.delenv("VGAI_RENDER_THREADS")
    assert render_threads() == 1
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("VGAI_RENDER_THREADS", bad)
        with pytest.raises(ValueError, match="VGAI_RENDER_THREADS"):
            render_threads()
