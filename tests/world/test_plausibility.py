"""The world's plausibility check of state messages (core.plausibility; docs/RUNTIME.md, "Trust
model"): honest messages pass bit for bit, a lie is dropped and counted per link, and a
dropped lie costs exactly what losing the liar's messages costs."""

from __future__ import annotations

import numpy as np
import pytest

from vgai_agent.liars import Ignoring, LyingPolicy, Offset
from vgai_agent.local import LocalController
from vgai_world.core.bus import run_agents
from vgai_world.core.config import FlockConfig
from vgai_world.core.links.codes import LinkStatus
from vgai_world.core.plausibility import STATE_LEN, implausible, state_errors

LIAR = 0


def test_state_errors_per_field_and_unverifiable_payloads():
    r, v, u = np.zeros((4, 2)), np.ones((4, 2)), np.full((4, 2), 2.0)
    honest = np.concatenate([r[0], v[0], u[0], [99.0]])  # registers after the state: unchecked
    off_v = honest.copy()
    off_v[3] += 0.3
    short = honest[:STATE_LEN - 1]
    nan = honest.copy()
    nan[4] = np.nan
    err = state_errors([honest, off_v, short, nan], r, v, u)
    assert err[0] == 0 and err[1] == pytest.approx(0.3) and np.isinf(err[2:]).all()
    assert implausible([honest, off_v, short, nan], r, v, u, 0.2).tolist() == [
        False, True, True, True]
    assert not implausible([off_v.astype(np.float32)], r[:1], v[:1], u[:1], 0.31)[0]
    with pytest.raises(ValueError, match="positive"):
        implausible([honest], r[:1], v[:1], u[:1], 0.0)


def _policies(cfg, wrap=None):
    ctrl = LocalController.from_config(cfg)
    pols = [ctrl.agent_policy(i) for i in range(cfg.n)]
    return [wrap(i, p) if wrap else p for i, p in enumerate(pols)]


@pytest.mark.parametrize("flock", [{}, {"loss": 0.3}])
def test_honest_runs_are_unchanged_bit_for_bit(flock):
    cfg = FlockConfig(n=10, steps=40, seed=0, **flock)
    a = run_agents(cfg, _policies(cfg), seed=3)
    b = run_agents(cfg, _policies(cfg), seed=3, plausibility=1e-12)
    np.testing.assert_array_equal(a.trajectory.positions, b.trajectory.positions)
    assert b.counters["dropped_implausible"] == 0
    assert a.counters == b.counters


@pytest.mark.parametrize("flock", [{}, {"loss": 0.3}])
def test_a_rejected_lie_costs_what_losing_the_liars_messages_costs(flock):
    cfg = FlockConfig(n=10, steps=40, seed=0, **flock)
    lying = lambda i, p: LyingPolicy(p, Offset()) if i == LIAR else p  # noqa: E731
    checked = run_agents(cfg, _policies(cfg, lying), seed=3, plausibility=0.1)
    believed = run_agents(cfg, _policies(cfg, lying), seed=3)
    deaf = run_agents(cfg, _policies(cfg, lambda i, p: p if i == LIAR else Ignoring(p, [LIAR])),
                      seed=3)
    np.testing.assert_array_equal(checked.trajectory.positions, deaf.trajectory.positions)
    assert np.abs(believed.trajectory.positions - deaf.trajectory.positions).max() > 1e-3
    # one count per link the liar's frame got through: the links the lie would have used
    got = (checked.status[:, :, LIAR] == LinkStatus.DELIVERED).sum()
    assert checked.counters["dropped_implausible"] == got > 0
    # the radio carried the same frames as in the reference, whose receivers ignore the liar
    assert checked.counters["delivered"] + got == deaf.counters["delivered"]
    assert not checked.trajectory.heard.dense()[:, :, LIAR].any()


def test_with_delays_the_lie_is_dropped_when_it_would_arrive():
    cfg = FlockConfig(n=10, steps=40, seed=0,
                      link_model={"delay": {"enabled": True, "base_steps": 2,
                                          "jitter": "uniform"}})
    lying = lambda i, p: LyingPolicy(p, Offset()) if i == LIAR else p  # noqa: E731
    checked = run_agents(cfg, _policies(cfg, lying), seed=3, plausibility=0.1)
    deaf = run_agents(cfg, _policies(cfg, lambda i, p: p if i == LIAR else Ignoring(p, [LIAR])),
                      seed=3)
    np.testing.assert_array_equal(checked.trajectory.positions, deaf.trajectory.positions)
    assert checked.counters["dropped_implausible"] > 0
