"""`vgai eval`: stored camera strips, torch thread pinning, argument errors."""

import subprocess
import sys

import numpy as np

from vgai_world.core.trajectory import Trajectory
from vgai_world.render.renderer import RenderConfig


def test_eval_save_images_stores_compact_uint8_strips(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vgai", "eval", "--controller", "local",
                        "--n", "4", "--steps", "3", "--seeds", "0:1", "--save", str(tmp_path),
                        "--images"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    traj, cfg = Trajectory.load(tmp_path / "local_seed0.npz")
    rc = RenderConfig()
    assert traj.images is not None and traj.images.dtype == np.uint8
    assert traj.images.shape[:3] == (3, 4, rc.height) and traj.images.shape[3] == 4 * rc.width
    assert traj.images.std() > 0  # a real rendered sky/ground, not an empty buffer
    raw = traj.images.nbytes
    assert (tmp_path / "local_seed0.npz").stat().st_size < raw  # stored compressed


def test_images_without_save_is_a_clear_error():
    r = subprocess.run([sys.executable, "-m", "vgai", "eval", "--images", "--seeds",
                        "0:1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--save" in r.stderr


def test_evaluate_pins_torch_threads_for_the_rollouts_and_restores_them():
    import torch

    from vgai_agent.registry import make_controller
    from vgai_train.evaluate import evaluate
    from vgai_world.core.config import FlockConfig

    seen = []

    class Probe:  # a controller that reports torch's thread count while it acts
        name, needs_images, decentralized = "probe", False, True

        def __init__(self, inner):
            self.inner = inner

        def reset(self, n):
            self.inner.reset(n)

        def act(self, step):
            seen.append(torch.get_num_threads())
            return self.inner.act(step)

    cfg = FlockConfig(n=6, steps=3)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        evaluate(cfg, [Probe(make_controller("local", cfg))], [0], progress=False)
        assert seen and set(seen) == {1}
        assert torch.get_num_threads() == 2
        seen.clear()
        evaluate(cfg, [Probe(make_controller("local", cfg))], [0], progress=False, threads=None)
        assert set(seen) == {2}
    finally:
        torch.set_num_threads(before)


def test_threads_below_one_is_a_clear_error():
    r = subprocess.run([sys.executable, "-m", "vgai", "eval", "--threads", "0", "--seeds",
                        "0:1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--threads" in r.stderr
