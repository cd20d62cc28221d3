"""Training-time image augmentation of the vision cells (``TrainConfig.augment``): noise, blur
and brightness drawn per drone and window, so a controller trained on clean renders still flies
under Table VIII's test-time degradations (``vgai_world.render.degrade``).

Contract: ``augment_strips(obs, kinds, p, gen)`` takes the uint8 camera stacks of a training
batch, (B, steps, N, frames, H, W) gray or (..., H, W, 3) colour, and returns a new uint8
tensor of the same shape. Each kind is applied to each (window, drone) with probability ``p``,
with one strength for the whole window (a degraded camera stays degraded; the noise itself is
fresh per pixel and frame, as ``degrade.add_noise``'s is per step). The result is rounded and
clipped to 0..255 like the renderer's degraded strips, so training sees the same kind of input
the evaluation does. Every draw comes from ``gen``, the trainer's generator, so a resumed run
augments as the uninterrupted one would.

The ranges cover the test conditions with margin rather than copying them:
- noise: additive N(0, sigma^2) with sigma ~ U(0, noise_max), noise_max = 14 by default (the
  test's sigma is 10; ``TrainConfig.augment_noise`` sets it);
- blur: a Gaussian of sigma ~ U(0.3, 1.6) px per camera view (the 5 x 5 box's sigma is
  sqrt(2) = 1.41 px; 'blur_scaled' at 36 x 64 is 0.35 px), views blurred apart as the test's;
- brightness: gain ~ U(0.75, 1.25) and offset ~ U(-20, 20) grey levels (a sunnier or duller
  scene; the paper's degradations have none, but a real camera's exposure varies).
"""

from __future__ import annotations

import torch

AUGMENTATIONS = ("noise", "blur", "brightness")
"""The kinds ``TrainConfig.augment`` may list."""
VIEWS = 4
"""Camera views side by side in a strip (the renderer's four 90 deg cameras)."""
NOISE_SIGMA = (0.0, 14.0)
BLUR_SIGMA = (0.3, 1.6)
GAIN = (0.75, 1.25)
OFFSET = (-20.0, 20.0)
_RADIUS = 3
"""Half-width of the blur kernel: 3 px holds > 99 % of a Gaussian of sigma 1.6 px."""


def parse_kinds(text: str) -> tuple[str, ...]:
    """'noise,blur' -> ('noise', 'blur'); ValueError naming the known kinds otherwise."""
    kinds = tuple(k for k in text.replace(" ", "").split(",") if k)
    bad = [k for k in kinds if k not in AUGMENTATIONS]
    if bad or len(set(kinds)) != len(kinds):
        raise ValueError(f"augment={text!r}: a comma list of distinct kinds from "
                         f"{', '.join(AUGMENTATIONS)}, e.g. noise,blur,brightness")
    return kinds


def augment_strips(obs: torch.Tensor, kinds: tuple[str, ...], p: float,
                   gen: torch.Generator, noise_max: float = NOISE_SIGMA[1]) -> torch.Tensor:
    """The batch ``obs`` (uint8, (B, steps, N, frames, H, W[, 3])) with ``kinds`` applied per
    (window, drone) with probability ``p`` each, noise sigma ~ U(0, ``noise_max``); a new
    uint8 tensor."""
    if not kinds or p <= 0:
        return obs
    color = obs.shape[-1] == 3
    b, steps, n = obs.shape[:3]
    # one row per (window, drone): only the rows a kind picks are computed
    x = obs.transpose(1, 2).reshape(b * n, *obs.shape[1:2], *obs.shape[3:]).float()
    if color:  # blur and noise act per channel: channels before the image axes
        x = x.movedim(-1, -3)
    rows = b * n

    def pick(lo: float, hi: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(rows that get this kind, their strengths shaped to broadcast over a row)."""
        on = torch.rand(rows, generator=gen) < p
        value = lo + (hi - lo) * torch.rand(rows, generator=gen)
        idx = on.nonzero().flatten()
        return idx, value[idx].reshape(-1, *(1,) * (x.dim() - 1))

    for kind in kinds:  # in the configured order, each with its own draws
        if kind == "brightness":
            idx, gain = pick(*GAIN)
            offset = (OFFSET[0] + (OFFSET[1] - OFFSET[0]) * torch.rand(rows, generator=gen)
                      )[idx].reshape(gain.shape)
            x[idx] = x[idx] * gain + offset
        elif kind == "noise":
            idx, sigma = pick(NOISE_SIGMA[0], noise_max)
            x[idx] += torch.randn((len(idx), *x.shape[1:]), generator=gen) * sigma
        elif kind == "blur":
            idx, sigma = pick(*BLUR_SIGMA)
            sub = x[idx]
            x[idx] = _gaussian_blur(sub, sigma.expand(*sub.shape[:-2], 1, 1))
        else:
            raise ValueError(f"augmentation {kind!r}: use one of {AUGMENTATIONS}")
    if color:
        x = x.movedim(-3, -1)
    out = x.round_().clamp_(0, 255).to(torch.uint8)
    return out.reshape(b, n, steps, *obs.shape[3:]).transpose(1, 2).contiguous()


def _gaussian_blur(x: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """Separable Gaussian blur of every image of ``x`` (..., H, W) with its own ``sigma``
    (..., 1, 1), each of the ``VIEWS`` views on its own with reflected borders (as
    ``degrade._per_view`` does: neighbouring cameras do not bleed into each other)."""
    *lead, h, width = x.shape
    w = width // VIEWS
    taps = torch.arange(-_RADIUS, _RADIUS + 1, dtype=x.dtype)
    kernel = torch.exp(-0.5 * (taps / sigma.reshape(-1, 1)) ** 2)
    kernel = kernel / kernel.sum(dim=1, keepdim=True)  # (M, 2R + 1)
    m = kernel.shape[0]
    # (M, H, VIEWS, w) -> one image per (image, view); a grouped conv per image's kernel
    v = x.reshape(m, h, VIEWS, w).permute(0, 2, 1, 3).reshape(1, m * VIEWS, h, w)
    k = kernel.repeat_interleave(VIEWS, dim=0)[:, None]  # (M * VIEWS, 1, 2R + 1)
    pad = min(_RADIUS, h - 1, w - 1)
    if pad < _RADIUS:  # tiny test images: reflect needs the pad below the side
        k = k[..., _RADIUS - pad: _RADIUS + pad + 1]
        k = k / k.sum(dim=-1, keepdim=True)
    v = torch.nn.functional.pad(v, (pad, pad, 0, 0), mode="reflect")
    v = torch.nn.functional.conv2d(v, k[:, :, None, :], groups=m * VIEWS)
    v = torch.nn.functional.pad(v, (0, 0, pad, pad), mode="reflect")
    v = torch.nn.functional.conv2d(v, k[:, :, :, None], groups=m * VIEWS)
    return v.reshape(m, VIEWS, h, w).permute(0, 2, 1, 3).reshape(*lead, h, width)


__all__ = ["AUGMENTATIONS", "augment_strips", "parse_kinds"]
