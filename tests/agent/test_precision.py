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


def test_bf16_trains_channels_last_with_sliced_shortcuts():
    """bf16 puts the CNN channels_last and takes strided 1x1 shortcuts as stride-1 ones on the
    strided pixels (the kernel whose weight gradient corrupts the heap on AVX-512 CPUs without
    AMX is never called): the same map, and fp32 goes back to contiguous and strided."""
    from vgai_agent.models.cnn import _ResBlock

    torch.manual_seed(0)
    policy = build_policy("vis-grnn", MODEL, (36, 256))
    x = _strips(3)[:8]
    with torch.no_grad():
        ref = policy.features(x)
    policy.set_precision("bf16")
    convs = [m.weight for m in policy.frontend.modules() if isinstance(m, torch.nn.Conv2d)]
    assert all(w.is_contiguous(memory_format=torch.channels_last) for w in convs)
    blocks = [m for m in policy.frontend.modules() if isinstance(m, _ResBlock)]
    assert blocks and all(b.sliced_skip for b in blocks)
    policy.bf16 = False  # the sliced form in fp32: the strided one's map, to float rounding
    with torch.no_grad():
        got = policy.features(x)
    assert torch.allclose(got, ref, rtol=1e-5, atol=1e-5) and not torch.equal(got, 0 * got)
    policy.set_precision("fp32")
    assert not any(b.sliced_skip for b in blocks)
    with torch.no_grad():
        assert torch.equal(policy.features(x), ref)


@pytest.mark.parametrize("frames, colour", [(1, False), (5, False), (5, True)])
def test_bf16_input_is_the_fp32_input_rounded_bit_for_bit(frames, colour):
    from vgai_agent.models.cnn import _to_input_bf16, to_input

    g = torch.Generator().manual_seed(frames)
    shape = (6, frames, 9, 16, 3) if colour else (6, frames, 9, 16)
    x = torch.randint(0, 256, shape, generator=g, dtype=torch.uint8)
    if frames == 1:
        x = x[:, 0]
    ref = to_input(x, frames).to(torch.bfloat16)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        got = to_input(x, frames)
    assert got.dtype == torch.bfloat16 and torch.equal(got, ref)
    # every (current, older) pixel pair of a difference channel
    a = torch.arange(256).repeat_interleave(256).to(torch.uint8)
    b = torch.arange(256).repeat(256).to(torch.uint8)
    pairs = torch.stack([a, b], dim=1)[:, :, None, None]  # (65536, 2 frames, 1, 1)
    assert torch.equal(_to_input_bf16(pairs, 2), to_input(pairs, 2).to(torch.bfloat16))


def test_bf16_training_runs_on_this_cpu():
    """Thirty updates of the vision paper preset's shape (400 stacks of 5 x 36 x 256) in bf16,
    in a process of its own: a heap corruption in a CNN kernel aborts it (it did, within 40
    updates, before the shortcuts were sliced)."""
    import subprocess
    import sys

    code = (
        "import torch\n"
        "torch.set_num_threads(2)\n"
        "from vgai_agent.models.policy import build_policy\n"
        "from vgai_train.config import TrainConfig\n"
        "m = TrainConfig(arch='vis-grnn', frames=5, feature_norm=True).model_dict()\n"
        "torch.manual_seed(0)\n"
        "p = build_policy('vis-grnn', m, (36, 256))\n"
        "p.set_precision('bf16')\n"
        "opt = torch.optim.Adam(p.parameters(), lr=1e-3)\n"
        "x = torch.randint(0, 256, (400, 5, 36, 256), dtype=torch.uint8)\n"
        "for _ in range(30):\n"
        "    loss = p.features(x).square().mean()\n"
        "    opt.zero_grad(); loss.backward(); opt.step()\n"
        "assert torch.isfinite(loss)\n"
        "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
