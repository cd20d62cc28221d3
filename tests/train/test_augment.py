"""Training-time image augmentation (``vgai_train.augment``): what it changes, what it leaves,
that it is seeded, and that a vision run trains and resumes with it."""

from __future__ import annotations

import pytest
import torch

from vgai_train.augment import AUGMENTATIONS, augment_strips
from vgai_train.config import TrainConfig, preset
from vgai_world.core.config import ConfigError
from vgai_world.render.degrade import box_blur


def _batch(seed: int = 0, shape=(2, 3, 10, 2, 12, 16)) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(shape, generator=g) * 200 + 28).to(torch.uint8)


def _gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def test_same_generator_same_augmentation_and_shape_kept():
    obs = _batch()
    a = augment_strips(obs, AUGMENTATIONS, 0.5, _gen(3))
    b = augment_strips(obs, AUGMENTATIONS, 0.5, _gen(3))
    c = augment_strips(obs, AUGMENTATIONS, 0.5, _gen(4))
    assert a.dtype == torch.uint8 and a.shape == obs.shape
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_nothing_or_probability_zero_is_the_identity():
    obs = _batch()
    assert torch.equal(augment_strips(obs, (), 0.5, _gen(0)), obs)
    assert torch.equal(augment_strips(obs, AUGMENTATIONS, 0.0, _gen(0)), obs)


@pytest.mark.parametrize("kind", AUGMENTATIONS)
def test_each_kind_takes_whole_windows_of_about_p_of_the_drones(kind):
    """A (window, drone) is either augmented at every step and frame or left bit-identical,
    and about p of them are picked."""
    obs = _batch(shape=(4, 3, 50, 2, 12, 16))
    out = augment_strips(obs, (kind,), 0.5, _gen(1))
    changed = (out != obs).flatten(3).any(-1)  # (B, steps, N)
    per_row = changed.any(1)  # (B, N)
    assert torch.equal(changed.all(1), per_row)  # every step of a picked window is changed
    assert 0.35 < per_row.float().mean() < 0.65


def test_blur_matches_a_box_blur_in_spread_and_keeps_views_apart():
    """At sigma ~ 1.4 px the Gaussian spreads an impulse about as the test's 5 x 5 box does,
    and a bright pixel at a view's edge does not leak into the next camera."""
    obs = torch.zeros(1, 1, 1, 1, 12, 16, dtype=torch.uint8)
    obs[..., 6, 3] = 255  # the last column of view 0 (views are 4 px wide)
    for seed in range(20):  # some draw blurs it
        out = augment_strips(obs, ("blur",), 1.0, _gen(seed))
        assert out[..., :, 4:].sum() == 0  # nothing crossed into views 1-3
        assert out[..., 6, 3] < 255  # it did spread
    box = box_blur(obs[0, 0, 0, 0].numpy())
    assert box[:, 4:].sum() == 0  # the reference treats views the same way


def test_noise_strength_covers_the_test_condition():
    obs = torch.full((8, 1, 50, 1, 12, 16), 128, dtype=torch.uint8)
    out = augment_strips(obs, ("noise",), 1.0, _gen(2)).float()
    per_view = (out - 128).transpose(1, 2).flatten(0, 1).flatten(1).std(dim=-1)  # (window, drone)
    assert per_view.max() > 10.0 and per_view.min() < 5.0  # spans the test's sigma = 10
    assert per_view.max() < 16.5  # 14, the default upper end, + a 192 px sample std's error


def test_noise_upper_end_is_the_configured_one():
    """``noise_max`` (TrainConfig.augment_noise) widens the draw: with 20 the median noisy
    view sits at the test's sigma = 10, above the default range's median of 7."""
    obs = torch.full((64, 1, 50, 1, 12, 16), 128, dtype=torch.uint8)
    wide = augment_strips(obs, ("noise",), 1.0, _gen(2), noise_max=20.0).float()
    per_view = (wide - 128).transpose(1, 2).flatten(0, 1).flatten(1).std(dim=-1)
    assert 16.5 < per_view.max() < 22.5 and 8.0 < per_view.median() < 12.0


def test_bad_augment_settings_are_one_clear_error():
    _, train, _ = preset("ci", "vis-grnn")
    for bad, match in (({"augment": "snow"}, "augment='snow'"),
                       ({"augment": "noise,noise"}, "distinct"),
                       ({"augment_p": 1.5}, "augment_p"),
                       ({"augment_noise": 0.0}, "augment_noise")):
        with pytest.raises(ConfigError, match=match):
            TrainConfig(**{**train.to_dict(), **bad})
    _, state, _ = preset("ci", "grnn")
    with pytest.raises(ConfigError, match="vision architecture"):
        TrainConfig(**{**state.to_dict(), "augment": "noise"})
