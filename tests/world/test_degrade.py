"""Test-time degradations (paper VI-E): noise statistics and the 5 x 5 box blur."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import uniform_filter

from vgai_world.render.degrade import NOISE_VARIANCE, add_noise, box_blur, degrade


def test_noise_has_the_requested_variance_and_zero_mean():
    img = np.full((20, 72, 512), 128, np.uint8)  # mid-grey: no clipping at 0 or 255
    d = add_noise(img, seed=0).astype(float) - 128
    assert d.mean() == pytest.approx(0.0, abs=0.05)
    # rounding to integers adds 1/12 to the variance
    assert d.var() == pytest.approx(NOISE_VARIANCE + 1 / 12, rel=0.01)
    assert NOISE_VARIANCE == 100.0


def test_noise_is_seeded_and_fresh_per_frame():
    img = np.full((2, 16, 64, 3), 100, np.uint8)
    a, b = add_noise(img, seed=1, call=0), add_noise(img, seed=1, call=0)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, add_noise(img, seed=1, call=1))
    assert not np.array_equal(a, add_noise(img, seed=2, call=0))
    assert a.dtype == np.uint8 and a.shape == img.shape


def test_noise_clips_to_the_pixel_range():
    out = add_noise(np.array([[0, 255] * 500], np.uint8), seed=0)
    assert out.min() == 0 and out.max() == 255


@pytest.mark.parametrize("shape", [(3, 36, 256), (36, 256, 3)])
def test_blur_is_a_5x5_mean_filter_per_view(shape):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    out = box_blur(img)
    color = shape[-1] == 3
    w = 64
    for v in range(4):
        view = img[..., v * w:(v + 1) * w, :] if color else img[..., v * w:(v + 1) * w]
        got = out[..., v * w:(v + 1) * w, :] if color else out[..., v * w:(v + 1) * w]
        size = (5, 5, 1) if color else (1, 5, 5)
        ref = uniform_filter(view.astype(float), size=size, mode="mirror")
        err = np.abs(got.astype(float) - ref)
        assert err.max() <= 0.5 + 1e-6  # OpenCV rounds to the nearest integer


def test_blur_does_not_bleed_across_views():
    strip = np.zeros((10, 4 * 16), np.uint8)
    strip[:, 16:32] = 255
    out = box_blur(strip[None])[0]
    assert (out[:, :16] == 0).all() and (out[:, 16:32] == 255).all()


def test_degrade_dispatch():
    img = np.full((1, 8, 32), 50, np.uint8)
    assert degrade(img, "none") is img
    assert np.array_equal(degrade(img, "blur"), img)  # a constant image is blur-invariant
    with pytest.raises(ValueError, match="noise"):
        degrade(img, "fog")


@pytest.mark.parametrize("h", [36, 72, 144])
def test_scaled_blur_is_the_papers_box_spread_as_a_fraction_of_the_view(h):
    """A one-pixel impulse in each view spreads with the standard deviation of the paper's 5 x 5
    box (sqrt(2) px) times H / 144, and stays inside its view."""
    from vgai_world.render.degrade import scaled_blur

    w = 2 * h
    img = np.zeros((1, h, 4 * w), np.uint8)
    img[0, h // 2, [v * w + w // 2 for v in range(4)]] = 255
    out = scaled_blur(img).astype(np.float64)[0]
    want = np.sqrt(2.0) * h / 144
    for v in range(4):
        view = out[:, v * w:(v + 1) * w]
        col = view.sum(axis=0)
        x = np.arange(w) - w // 2
        sd = np.sqrt((col * x ** 2).sum() / col.sum())
        assert sd == pytest.approx(want, rel=0.03), (h, sd, want)  # uint8 rounding
    assert degrade(img, "blur_scaled").tolist() == scaled_blur(img).tolist()
