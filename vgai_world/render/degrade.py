"""Test-time visual degradations of the paper's Section VI-E, with OpenCV.

- 'noise': additive white Gaussian noise N(0, 100) (variance 100, sigma 10) on 0-255 pixel
  values, rounded and clipped back to uint8; seeded, so the same (seed, call) gives the same
  noise on every machine (PCG64).
- 'blur': 5 x 5 unit (box) kernel, normalised, i.e. a 5 x 5 mean filter (cv2.blur), applied to
  each camera view on its own so that neighbouring views do not bleed into each other.

Only for evaluation: the controller is trained on clean images.
"""

from __future__ import annotations

import cv2
import numpy as np

DEGRADATIONS = ("none", "noise", "blur")
NOISE_VARIANCE = 100.0
"""Variance of the additive noise in (0-255 pixel units)^2 (paper: N(0, 100))."""
BLUR_KERNEL = 5
"""Side of the box-blur kernel in pixels (paper: 5 x 5)."""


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
            flat_out[a, :, sl] = cv2.blur(np.ascontiguousarray(flat_in[a, :, sl]), (k, k),
                                          borderType=cv2.BORDER_REFLECT_101)
    return out


def degrade(images: np.ndarray, kind: str, seed: int = 0, call: int = 0) -> np.ndarray:
    """Apply degradation ``kind`` ('none', 'noise', 'blur') to uint8 camera strips."""
    if kind == "none":
        return images
    if kind == "noise":
        return add_noise(images, seed, call)
    if kind == "blur":
        return box_blur(images)
    raise ValueError(f"degrade={kind!r}: use one of {DEGRADATIONS}")
