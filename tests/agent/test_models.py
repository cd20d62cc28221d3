"""Learned models: aggregation sequence, batched vs per-agent equivalence, gradient flow."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vgai_agent.learned import LearnedController
from vgai_agent.models.cnn import make_cnn
from vgai_agent.models.gnn import DAGNN, GRNN, delayed_aggregation
from vgai_agent.models.policy import FrameHistory, build_policy, stack_window
from vgai_world.core.bus import run_agents
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import StepInput
from vgai_world.core.graph import shift_operator
from vgai_world.core.rollout import rollout

MODEL = {"cnn": "dronet", "features": 5, "taps": 3, "mlp": [32, 32], "hidden": 8,
         "c_taps": 2, "readout": [16]}
IMG = (12, 32)


def fake_images(positions: np.ndarray) -> np.ndarray:
    """Deterministic stand-in for the renderer: a strip that depends on every agent's place."""
    n = len(positions)
    rel = positions[None, :, :] - positions[:, None, :]
    cols = np.linspace(-3, 3, IMG[1])
    img = np.zeros((n, *IMG))
    for ax in range(2):
        img += np.exp(-(rel[:, :, ax, None] - cols) ** 2).sum(axis=1)[:, None, :] * (ax + 1)
    img += np.arange(IMG[0])[None, :, None]
    return np.clip(img * 20, 0, 255).astype(np.uint8)


def test_aggregation_sequence_on_three_node_graph():
    # path 0 - 1 - 2 at t = 1, 2; fully connected at t = 2's predecessor differs on purpose
    a1 = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], bool)
    a2 = np.array([[0, 1, 1], [1, 0, 0], [1, 0, 0]], bool)
    adj = np.stack([np.zeros((3, 3), bool), a1, a2])
    s = torch.from_numpy(np.stack([shift_operator(a, "mean") for a in adj])).float()[None]
    x = torch.tensor([[[1.0], [10.0], [100.0]], [[2.0], [20.0], [200.0]],
                      [[3.0], [30.0], [300.0]]])[None]  # (1, T=3, N=3, F=1)
    z = delayed_aggregation(x, s, 3)[0, :, :, :, 0]  # (T, N, K)
    assert torch.equal(z[:, :, 0], x[0, :, :, 0])
    assert torch.all(z[0, :, 1:] == 0)  # nothing received at t = 0
    # t = 1, k = 1: mean of neighbours' x(0) over a1
    assert torch.allclose(z[1, :, 1], torch.tensor([10.0, 50.5, 10.0]))
    assert torch.all(z[1, :, 2] == 0)  # S(1) S(0) x(-1): S(0) = 0
    # t = 2: k = 1 over a2 of x(1); k = 2 = S(2) S(1) x(0)
    assert torch.allclose(z[2, :, 1], torch.tensor([110.0, 2.0, 2.0]))
    s1x0 = torch.tensor([10.0, 50.5, 10.0])
    assert torch.allclose(z[2, :, 2], torch.tensor([(50.5 + 10) / 2, 10.0, 10.0]))
    assert torch.allclose(z[2, 1, 2], s1x0[0])


def filter_taps(hist: list[torch.Tensor], s: torch.Tensor, t: int, k: int) -> torch.Tensor:
    """Taps 0..k-1 of signal ``hist`` at t straight from the definition (eqs. 7, 10):
    tap j = S(t) S(t-1) ... S(t-j+1) y(t-j), zero where t - j < 0. s: (T, N, N)."""
    taps = []
    for j in range(k):
        if t - j < 0:
            taps.append(torch.zeros_like(hist[0]))
            continue
        v = hist[t - j]
        for m in range(t - j + 1, t + 1):  # S(t-j+1) first, S(t) last
            v = s[m] @ v
        taps.append(v)
    return torch.cat(taps, dim=-1)


def reference_forward(gnn, x: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """DAGNN (eq. 9) and GRNN (eqs. 10-12) by their definitions, one episode and step at a
    time, without the models' shift registers or vectorized aggregation."""
    out = []
    for b in range(x.shape[0]):
        xs = [x[b, t] for t in range(x.shape[1])]
        us, zs = [], []
        for t in range(len(xs)):
            if isinstance(gnn, DAGNN):
                us.append(gnn.net(filter_taps(xs, s[b], t, gnn.k)))
                continue
            z_prev = [torch.zeros(x.shape[2], gnn.hidden_dim)] + zs  # Z(t-1) for t = 0..
            z = torch.tanh(gnn.a(filter_taps(xs, s[b], t, gnn.k))
                           + gnn.b(filter_taps(z_prev, s[b], t, gnn.k)))
            zs.append(z)
            us.append(gnn.c(filter_taps(zs, s[b], t, gnn.c_taps)))
        out.append(torch.stack(us))
    return torch.stack(out)


@pytest.mark.parametrize("gnn", [DAGNN(4, 4, (16,)), GRNN(4, 6, 3, 2, (8,)),
                                 GRNN(4, 5, 2, 3, ())])
def test_batched_forms_equal_the_definitions(gnn):
    """forward_seq (vectorized DAGNN; GRNN's step-by-step shift registers) against the
    filter definitions computed independently."""
    torch.manual_seed(0)
    x = torch.randn(2, 7, 5, 4)
    adj = torch.rand(2, 7, 5, 5) < 0.5
    adj[:, 0] = False
    s = torch.from_numpy(np.stack([[shift_operator(a.numpy(), "mean") for a in b]
                                   for b in adj])).float()
    with torch.no_grad():
        ref = reference_forward(gnn, x, s)
        got = gnn.forward_seq(x, s)
    assert ref.abs().max() > 1e-3
    assert torch.allclose(got, ref, atol=1e-5), float((got - ref).abs().max())


@pytest.mark.parametrize("arch,frames,norm", [
    ("dagnn", 1, False), ("grnn", 1, False), ("vis-dagnn", 1, False), ("vis-grnn", 1, False),
    ("vis-dagnn", 2, False), ("vis-grnn", 3, True)])
def test_per_agent_equals_batched(arch, frames, norm):
    torch.manual_seed(1)
    policy = build_policy(arch, {**MODEL, "frames": frames, "feature_norm": norm}, IMG)
    if not policy.vision:
        policy.frontend.scale.fill_(5.0)
    cfg = FlockConfig(n=6, steps=12, seed=3)
    ctrl = LearnedController(policy, arch, cfg.gso, cfg.ts)
    images = fake_images if policy.vision else None
    traj = rollout(cfg, ctrl, images=images)
    assert traj.adj[1:].any()
    bus = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], images=images)
    assert (bus.trajectory.adj == traj.adj).all()
    assert all(p.nbytes == ctrl.payload_nbytes for out in bus.outboxes for p in out)
    np.testing.assert_allclose(bus.trajectory.actions, traj.actions, rtol=1e-4, atol=1e-4)
    assert np.abs(traj.actions).max() > 1e-3  # not trivially zero


def test_gradients_reach_the_cnn_through_the_gnn():
    torch.manual_seed(2)
    policy = build_policy("vis-dagnn", MODEL, IMG)
    imgs = torch.from_numpy(fake_images(np.random.default_rng(0).normal(size=(4, 2))))
    obs = imgs[None, None].repeat(1, 3, 1, 1, 1).float().requires_grad_(True)
    adj = np.zeros((3, 4, 4), bool)
    adj[1:, 0, 1] = True  # agent 0 hears agent 1 only, from t = 1
    s = torch.from_numpy(np.stack([shift_operator(a) for a in adj])).float()[None]
    # differentiate through the features directly (uint8 images are not differentiable)
    x = policy.frontend.head(policy.frontend.body(obs.reshape(-1, 1, *IMG) / 255.0 - 0.5))
    u = policy.gnn.forward_seq(x.reshape(1, 3, 4, -1), s)
    u[0, 2, 0].sum().backward()
    g = obs.grad[0]  # (T, N, H, W)
    assert g[1, 1].abs().sum() > 0  # neighbour 1's image at t-1 shapes agent 0's action at t
    assert g[2, 2].abs().sum() == 0 and g[2, 3].abs().sum() == 0  # non-neighbours do not
    assert all(p.grad is not None and p.grad.abs().sum() > 0
               for p in policy.frontend.parameters())


@pytest.mark.parametrize("name", ["dronet", "vgg"])
def test_cnn_front_ends_shapes(name):
    net = make_cnn(name, IMG, 24)
    out = net(torch.zeros(3, *IMG, dtype=torch.uint8))
    assert out.shape == (3, 24)
    n_conv = sum(isinstance(m, torch.nn.Conv2d) and m.kernel_size == (3, 3) for m in net.modules())
    assert n_conv == (10 if name == "dronet" else 8)


def test_step_input_unused_fields_do_not_leak():
    """The batched act only reads own state, images and adj rows (decentralized)."""
    torch.manual_seed(0)
    policy = build_policy("dagnn", MODEL)
    ctrl = LearnedController(policy, "dagnn")
    ctrl.reset(3)
    pos = np.array([[0.0, 0], [1, 0], [5, 5]])
    vel = np.array([[1.0, 0], [0, 1], [3, 3]])
    adj = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], bool)
    u1 = ctrl.act(StepInput(1, pos, vel, adj))
    ctrl.reset(3)
    pos2, vel2 = pos.copy(), vel.copy()
    pos2[2], vel2[2] = [9, 9], [-3, 0]  # agent 2 is nobody's neighbour
    u2 = ctrl.act(StepInput(1, pos2, vel2, adj))
    np.testing.assert_allclose(u1[:2], u2[:2])


def test_frame_history_equals_training_stacks():
    """The deployed camera memory (team-wide and per agent) feeds the CNN the same stacks as
    training builds from a stored episode, including the repeated first strip at t = 0."""
    rng = np.random.default_rng(4)
    seq = rng.integers(0, 256, size=(6, 3, *IMG), dtype=np.uint8)  # (T, N, H, W)
    want = stack_window(torch.from_numpy(seq), torch.arange(6), 3).numpy()  # (T, N, 3, H, W)
    team, solo = FrameHistory(3), FrameHistory(3)
    for t in range(6):
        np.testing.assert_array_equal(team.push(seq[t]), want[t])
        np.testing.assert_array_equal(solo.push(seq[t, 1:2]), want[t, 1:2])
    assert np.array_equal(want[0, :, 2], seq[0]) and np.array_equal(want[4, :, 2], seq[2])
    team.reset()
    np.testing.assert_array_equal(team.push(seq[5]), np.repeat(seq[5][:, None], 3, axis=1))


def test_cnn_features_tell_strips_apart_at_initialisation():
    """Two strips that differ only where a few small drones are must give clearly different
    features before any training (PyTorch's default init left them ~1e-5 apart, and the
    trained CNN collapsed to a constant)."""
    torch.manual_seed(0)
    shape = (36, 256)
    strips = np.full((8, *shape), 170, np.uint8)
    strips[:, 18:] = 110  # ground below the horizon
    rng = np.random.default_rng(0)
    for k in range(8):
        for col in rng.integers(0, 250, size=4):
            strips[k, 16:19, col:col + 4] = 20  # a few dark drones at the horizon
    for name in ("dronet", "vgg"):
        net = make_cnn(name, shape, 24, frames=2)
        x = torch.from_numpy(np.stack([strips, strips[::-1]], axis=1))
        with torch.no_grad():
            f = net(x)
        spread = (f - f.mean(0)).norm(dim=1).mean() / f.norm(dim=1).mean()
        assert spread > 0.05, (name, float(spread))


def test_in_place_relus_change_no_number_forward_or_backward():
    """``gnn.mlp``'s in-place ReLUs (a speed change) against the same layers out of place."""
    torch.manual_seed(0)
    net = DAGNN(6, k=3, widths=(64, 64)).net
    ref = torch.nn.Sequential(*[torch.nn.ReLU() if isinstance(m, torch.nn.ReLU) else m
                                for m in net])
    assert any(getattr(m, "inplace", False) for m in net)
    x = torch.randn(40, 18)
    a, b = net(x), ref(x)
    assert torch.equal(a, b)
    ga = torch.autograd.grad(a.square().sum(), list(net.parameters()))
    gb = torch.autograd.grad(b.square().sum(), list(ref.parameters()))
    assert all(torch.equal(p, q) for p, q in zip(ga, gb, strict=True))
