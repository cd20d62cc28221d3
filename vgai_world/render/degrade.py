"""Test-time visual degradations of the paper's Section VI-E, with OpenCV.

- 'noise': additive white Gaussian noise N(0, 100) (variance 100, sigma 10) on 0-255 pixel
  values, rounded and clipped back to uint8; seeded, so the same (seed, call) gives the same
  noise on every machine (PCG64).
- 'blur': 5 x 5 unit (box) kernel, normalised, i.e. a 5 x 5 mean filter (cv2.blur), applied to
  each camera view on its own so that neighbouring views do not bleed into each other. This is
  the paper's kernel in *pixels*; at our 36 x 64 cameras it spans 4x more of the view than at
  the paper's 144 x 256.
- 'blur_scaled': the paper's blur as a *fraction of the view*: a kernel whose standard
  deviation is the 5 x 5 box's (sqrt((5^2 - 1) / 12) = sqrt(2) px) times H / 144, per view
  (0.35 px at H = 36, 0.71 px at 72, sqrt(2) px at 144). This is the row comparable with the
  paper's blur at any resolution.

Only for evaluation: the controller is trained on clean images.
"""

from __future__ import annotations

import cv2
import numpy as np

DEGRADATIONS = ("none", "noise", "blur", "blur_scaled")
NOISE_VARIANCE = 100.0
"""Variance of the additive noise in (0-255 pixel units)^2 (paper: N(0, 100))."""
BLUR_KERNEL = 5
"""Side of the box-blur kernel in pixels (paper: 5 x 5)."""
PAPER_HEIGHT = 144
"""The paper's camera height in pixels (144 x 256), the reference of 'blur_scaled'."""


def add_noise(images: np.ndarray, seed: int, call: int = 0,
              variance: float = NOISE_VARIANCE) -> np.ndarray:
    """uint8 images plus rounded N(0, variance) noise, clipped to [0, 255]; new array.

    ``call`` numbers the frames of one stream (e.g. the step), so each frame gets fresh noise.
    """
    rng = np.random.Generator(np.random.PCG64([seed, call, 0x6E6F697365]))
    noise = rng.standard_normal(images.shape, dtype=np.float32) * np.float32(np.sqrt(variance))
    return np.clip(np.rint(images.astype(np.float32) + noise), 0, 255).astype(np.uint8)


def box_blur(images: np.ndarray, views: int = 4, k: int = BLUR_KERNEL) -> np.ndarray:
    """5 x 5 mean filter of each camera view of strips (..., H, views*W[, C]); new array.

    Borders reflect (OpenCV's BORDER_REFLECT_101) inside each view.
    """
    return _per_view(images, views, lambda v: cv2.blur(v, (k, k),
                                                       borderType=cv2.BORDER_REFLECT_101))


def scaled_blur(images: np.ndarray, views: int = 4) -> np.ndarray:
    """The paper's 5 x 5 box blur scaled to this resolution, on each view of strips
    (..., H, views*W[, C]); new array. Its separable kernel has the box's variance (2 px^2 per
    axis) times (H / 144)^2 exactly: m copies of [a, 1 - 2a, a] (variance 2a each, a <= 1/4)
    convolved, since a sampled Gaussian under one pixel wide loses most of its spread."""
    h = images.shape[-3] if images.ndim >= 3 and images.shape[-1] == 3 else images.shape[-2]
    var = (BLUR_KERNEL ** 2 - 1) / 12.0 * (h / PAPER_HEIGHT) ** 2
    m = max(1, int(np.ceil(var / 0.5)))
    a = var / (2 * m)
    kernel = np.ones(1)
    for _ in range(m):
        kernel = np.convolve(kernel, [a, 1 - 2 * a, a])
    return _per_view(images, views, lambda v: cv2.sepFilter2D(
        v, -1, kernel, kernel, borderType=cv2.BORDER_REFLECT_101))


def _per_view(images: np.ndarray, views: int, f) -> np.ndarray:
    if images.ndim < 2:
        raise ValueError(f"images of shape {images.shape}: need (..., H, W[, C])")
    # a trailing axis of 3 is colour: a gray strip is 4 views wide, never 3 pixels
    color = images.ndim >= 3 and images.shape[-1] == 3
    h, width = (images.shape[-3], images.shape[-2]) if color else images.shape[-2:]
    if width % views:
        raise ValueError(f"strip width {width} is not {views} views of equal width")
    w = width // views
    out = np.empty_like(images)
    flat_in = images.reshape(-1, h, width, *(images.shape[-1:] if color else ()))
    flat_out = out.reshape(flat_in.shape)
    for a in range(flat_in.shape[0]):
        for v in range(views):
            sl = slice(v * w, (v + 1) * w)
            flat_out[a, :, sl] = f(np.ascontiguousarray(flat_in[a, :, sl]))
    return out


def degrade(images: np.ndarray, kind: str, seed: int = 0, call: int = 0) -> np.ndarray:
    """Apply degradation ``kind`` (one of ``DEGRADATIONS``) to uint8 camera strips."""
    if kind == "none":
        return images
    if kind == "noise":
        return add_noise(images, seed, call)
    if kind == "blur":
        return box_blur(images)
    if kind == "blur_scaled":
        return scaled_blur(images)
    raise ValueError(f"degrade={kind!r}: use one of {DEGRADATIONS}")
