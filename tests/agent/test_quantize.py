"""Message quantization (vgai_agent.quantize): sizes, round trips, error bounds, and a
quantized agent over the real radio."""

from __future__ import annotations

import numpy as np
import pytest

from vgai_agent.quantize import QuantizedAgent, decode, encode, nbytes
from vgai_world.core.bus import run_agents
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import AgentObs, Message


@pytest.mark.parametrize("scheme", ["none", "fp16", "int8"])
def test_sizes_and_round_trip(scheme):
    x = np.random.default_rng(0).normal(0, 3, 50)
    data = encode(x, scheme)
    assert data.nbytes == nbytes(50, scheme) == {"none": 400, "fp16": 100, "int8": 54}[scheme]
    if scheme != "none":
        assert data.dtype == np.uint8  # the wire protocol carries uint8, not float16
    y = decode(data, scheme)
    assert y.dtype == np.float64 and y.shape == x.shape
    bound = {"none": 0.0, "fp16": np.abs(x) * 2.0 ** -11,
             "int8": np.abs(x).max() / 127 / 2 + 1e-12}[scheme]
    assert np.all(np.abs(y - x) <= bound)
    if scheme == "int8":
        assert np.abs(y - x).max() > 1e-4  # it is lossy: the bound is not vacuous


def test_int8_edge_cases():
    assert np.array_equal(decode(encode(np.zeros(4), "int8"), "int8"), np.zeros(4))
    y = decode(encode(np.array([1.0, np.nan, np.inf, -np.inf, -2.0]), "int8"), "int8")
    np.testing.assert_allclose(y, [1.0, 0.0, 2.0, -2.0, -2.0], atol=2 / 127)
    with pytest.raises(ValueError, match="shorter than its scale"):
        decode(np.zeros(3, np.uint8), "int8")
    with pytest.raises(ValueError, match="use one of"):
        encode(np.zeros(3), "int4")


class Echo:
    """Sends its position and records what it hears."""

    def __init__(self) -> None:
        self.heard: list[list[Message]] = []

    def reset(self) -> None:
        self.heard.clear()

    def step(self, obs: AgentObs, inbox: list[Message]) -> tuple[np.ndarray, np.ndarray]:
        self.heard.append(inbox)
        return np.zeros(2), np.concatenate([obs.position, obs.velocity])


@pytest.mark.parametrize("scheme", ["fp16", "int8"])
def test_quantized_agents_over_the_radio(scheme):
    """Outboxes go on the air quantized (the radio's byte budget sees the small size) and every
    inbox reaches the policy widened back to float64, close to what was sent."""
    cfg = FlockConfig(n=6, steps=5, radius=10.0)
    inner = [Echo() for _ in range(cfg.n)]
    res = run_agents(cfg, [QuantizedAgent(a, scheme) for a in inner], seed=1,
                     budget_bytes=3 * nbytes(4, scheme))
    assert all(p.nbytes == nbytes(4, scheme) for step in res.outboxes for p in step)
    traj = res.trajectory
    got = 0
    for t in range(1, cfg.steps):
        for a in inner:
            assert len(a.heard[t]) <= 3  # the budget fits three quantized messages
            for m in a.heard[t]:
                sent = np.concatenate([traj.positions[t - 1, m.sender],
                                       traj.velocities[t - 1, m.sender]])
                assert m.payload.dtype == np.float64
                np.testing.assert_allclose(m.payload, sent, atol=np.abs(sent).max() / 100)
                got += 1
    assert got > 0
