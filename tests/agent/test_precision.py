"""bf16 autocast of the CNN front-end (TrainConfig.precision): same features as fp32 to bf16's
precision, and a clean fp32 fallback."""

import pytest
import torch

from vgai_agent.models.policy import build_policy
from vgai_train.config import ConfigError, TrainConfig
from vgai_train.trainer import cpu_has_bf16, resolve_precision

MODEL = TrainConfig(arch="vis-grnn", features=24, frames=5, feature_norm=False).model_dict()


def _strips(seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (50, 5, 36, 256), generator=g, dtype=torch.uint8)


@pytest.mark.parametrize("cnn", ["dronet", "vgg"])
def test_bf16_features_match_fp32(cnn):
    torch.manual_seed(0)
    policy = build_policy("vis-grnn", {**MODEL, "cnn": cnn}, (36, 256))
    x = _strips(1)
    with torch.no_grad():
        ref = policy.features(x)
        policy.set_precision("bf16")
        got = policy.features(x)
    assert got.dtype == torch.float32
    # bf16 keeps 8 mantissa bits (relative rounding 2^-9 per op); after ~12 layers the
    # features agree to a few per cent of their spread, far inside what training notices
    err = (got - ref).abs().max() / ref.std()
    assert err < 0.05, err
    # and the two are not the same computation (bf16 really ran)
    assert not torch.equal(got, ref)


def test_fp32_fallback_is_exact():
    torch.manual_seed(0)
    policy = build_policy("vis-grnn", MODEL, (36, 256))
    x = _strips(2)
    with torch.no_grad():
        ref = policy.features(x)
        policy.set_precision("bf16")
        policy.set_precision("fp32")
        assert torch.equal(policy.features(x), ref)


def test_perfect_state_ignores_bf16():
    policy = build_policy("dagnn", TrainConfig(arch="dagnn").model_dict())
    policy.set_precision("bf16")
    assert not policy.bf16


def test_precision_values():
    assert resolve_precision("fp32") == "fp32"
    assert resolve_precision("auto") == ("bf16" if cpu_has_bf16() else "fp32")
    with pytest.raises(ConfigError, match="precision='half'"):
        TrainConfig(precision="half")
    with pytest.raises(ValueError, match="use fp32 or bf16"):
        build_policy("dagnn", TrainConfig(arch="dagnn").model_dict()).set_precision("auto")


@pytest.mark.parametrize("amx", [True, False])
def test_channels_last_only_on_amx_cpus(monkeypatch, amx):
    """channels_last bf16 corrupts the heap on AVX-512 BF16 CPUs without AMX (set_precision):
    there the weights stay contiguous, and a bf16 backward step gives finite gradients."""
    import vgai_agent.models.policy as policy_mod

    real_amx = policy_mod.cpu_has_amx()
    monkeypatch.setattr(policy_mod, "cpu_has_amx", lambda: amx)
    torch.manual_seed(0)
    policy = build_policy("vis-grnn", MODEL, (36, 256))
    policy.set_precision("bf16")
    convs = [m.weight for m in policy.frontend.modules() if isinstance(m, torch.nn.Conv2d)]
    assert convs
    last = [w.is_contiguous(memory_format=torch.channels_last) and not w.is_contiguous()
            for w in convs if w.shape[-1] > 1 or w.shape[-2] > 1]
    assert all(last) if amx else not any(last)
    if amx == real_amx:  # the layout this CPU really uses: one backward step
        policy.features(_strips(3)[:4]).square().mean().backward()
        assert all(torch.isfinite(w.grad).all() for w in convs)
