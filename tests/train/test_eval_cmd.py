"""`vgai eval --save --images` stores the rendered camera strips with the trajectory."""

import subprocess
import sys

import numpy as np

from vgai_world.core.rollout import Trajectory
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
