"""The link models (vgai_world/core/links): each model's statistics against its formula within
sampling error, determinism, the disk-limit case, and that the defaults change nothing.

Statistical checks use fixed seeds, so they are deterministic; their bounds are ~4 standard
errors (two-sided ~6e-5 per check), so a correct model passes for any seed set."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.constants import T_S
from vgai_world.core.graph import disk_graph, reachable
from vgai_world.core.links import (
    DelayConfig,
    DelayLine,
    Dropout,
    FailureConfig,
    FailureSchedule,
    LinkCode,
    LinkModel,
    LinkModelConfig,
    Medium,
    MediumConfig,
    PathLoss,
    PathLossConfig,
    Silence,
    free_space_loss_db,
    link_delays,
    link_fates,
)
from vgai_world.core.links.draws import pair_ids, uniform
from vgai_world.core.radio import Radio, step_graph
from vgai_world.runtime.protocol import LinkStatus

Z = 4.0  # standard errors allowed in every statistical check


def _binomial_ok(hits: np.ndarray, n: int | np.ndarray, p: np.ndarray) -> np.ndarray:
    """hits ~ Binomial(n, p) within Z standard errors (+ 1/2 for the discreteness)."""
    return np.abs(hits - n * p) <= Z * np.sqrt(n * p * (1 - p)) + 0.5


def _scatter(n: int, seed: int = 0, side: float = 4.0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0, side, size=(n, 2))


# ------------------------------------------------------------------------- codes and config

def test_codes_extend_protocol_link_status_unchanged():
    for s in LinkStatus:
        assert LinkCode[s.name] == s.value
    assert [c.value for c in LinkCode] == list(range(len(LinkCode)))


def test_config_round_trips_through_json_and_rejects_unknown_keys():
    cfg = LinkModelConfig.from_dict({
        "pathloss": {"enabled": True, "tx_power_dbm": -40.0},
        "medium": {"enabled": True, "interference_range_m": 3.0},
        "delay": {"enabled": True, "jitter": "geometric"},
        "failures": {"dropouts": [{"agents": [1, 2], "start": 3, "stop": 9, "act": False}],
                     "silences": [{"start": 5, "region": [0.0, 0.0, 2.0]}]},
    })
    assert cfg.enabled and not LinkModelConfig().enabled
    assert LinkModelConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    for bad, key in [({"pathlos": {}}, "pathlos"), ({"medium": {"slot": 3}}, "slot"),
                     ({"failures": {"dropouts": [{"agents": [1], "start": 0, "when": 1}]}},
                      "when")]:
        with pytest.raises(ConfigError, match=key):
            LinkModelConfig.from_dict(bad)


@pytest.mark.parametrize("build, field", [
    (lambda: PathLossConfig(shadowing_steps=0), "shadowing_steps"),
    (lambda: PathLossConfig(modulation="ofdm"), "modulation"),
    (lambda: PathLossConfig(max_range_m=0.0), "max_range_m"),
    (lambda: MediumConfig(slots=-1), "slots"),
    (lambda: DelayConfig(base_steps=0), "base_steps"),
    (lambda: DelayConfig(inbox="latest"), "inbox"),
    (lambda: DelayConfig(max_steps=0), "max_steps"),
    (lambda: LinkModelConfig(bitrate_bps=0.0), "bitrate_bps"),
    (lambda: Dropout(agents=(1,), start=5, stop=5), "stop"),
    (lambda: Silence(start=0, region=(0.0, 0.0, 0.0)), "region"),
    (lambda: FailureSchedule(FailureConfig(dropouts=(Dropout((7,), 0),)), n=4), "below n=4"),
])
def test_bad_values_name_the_field_and_the_fix(build, field):
    with pytest.raises(ConfigError, match=field):
        build()


def test_defaults_reproduce_the_current_radio():
    cfg = FlockConfig(n=12, min_degree=0, loss=0.3)
    radio, model = Radio(cfg, seed=5), LinkModel(LinkModelConfig(), cfg.n, cfg.ts)
    rng = np.random.default_rng(1)
    sent = np.zeros(cfg.n, dtype=bool)  # nothing before t = 0
    for t in range(8):
        pos = _scatter(cfg.n, seed=t, side=3.0)
        rel = radio.relay(t, pos)
        reach, passed = step_graph(cfg, pos, t, 5)
        f = model.fates(pos, t, 5, np.full(cfg.n, 48), reach, sent, passed)
        assert np.array_equal(f.status, rel.status), t
        sent = rng.uniform(size=cfg.n) < 0.8  # some agents are late at t
        for j in np.flatnonzero(sent):
            radio.submit(int(j), t, np.zeros(6))


# -------------------------------------------------------------------------------- path loss

def test_default_radio_matches_free_space_and_its_datasheet():
    pl = PathLoss(PathLossConfig(), 2e6, 9)
    assert PathLossConfig().ref_loss_db == pytest.approx(free_space_loss_db(1.0, 2.4e9), abs=0.01)
    assert pl.noise_dbm == pytest.approx(-101.0, abs=0.05)  # -174 + 63 + 10
    assert pl.sensitivity_dbm(1e-3) == pytest.approx(-82.0, abs=0.5)  # nRF24L01+ at 2 Mbit/s
    # at the sensitivity the modelled BER is 1e-3; PER of 8L bits follows from it exactly
    d = 10 ** ((0.0 - pl.sensitivity_dbm() - 40.05) / 20.0)
    assert pl.ber(pl.snr_db(d)) == pytest.approx(1e-3, rel=1e-3)
    assert pl.per(d, 48) == pytest.approx(1 - (1 - 1e-3) ** (8 * 57), rel=1e-3)


@pytest.mark.parametrize("sigma", [0.0, 3.0])
def test_delivered_fraction_follows_the_per_curve(sigma):
    """Receiver 0 at the origin, senders on a line across the PER knee, two message sizes."""
    pl = PathLoss(PathLossConfig(enabled=True, tx_power_dbm=-40.0, shadowing_db=sigma),
                  2e6, 9)
    dist = np.linspace(0.6, 2.4, 16)
    pos = np.zeros((len(dist) + 1, 2))
    pos[1:, 0] = dist
    sizes = np.where(np.arange(len(pos)) % 2, 16, 256)
    hits, trials = np.zeros(len(dist)), 0
    for seed in range(3):
        for t in range(1, 301):
            in_range, ok = pl.passes(pos, t, seed, sizes)
            hits += ok[0, 1:]
            trials += 1
    p_ok = 1.0 - pl.mean_per(dist, sizes[1:])
    assert in_range[0, 1:].all()
    assert _binomial_ok(hits, trials, p_ok).all(), np.c_[dist, hits / trials, p_ok]
    small, large = pl.mean_per(dist, 16), pl.mean_per(dist, 256)
    assert (small <= large).all() and (small < large - 0.05).any()  # PER grows with size


def test_shadowing_is_symmetric_gaussian_and_held_for_blocks():
    pl = PathLoss(PathLossConfig(shadowing_db=3.0, shadowing_steps=5), 2e6, 9)
    x = np.stack([pl.shadowing(7, 5 * b, 30) for b in range(40)])
    assert np.array_equal(x, x.transpose(0, 2, 1))
    vals = x[:, *np.triu_indices(30, 1)].ravel()  # independent pairs and blocks
    se = 3.0 / math.sqrt(len(vals))
    assert abs(vals.mean()) < Z * se
    assert abs(vals.std() - 3.0) < Z * 3.0 / math.sqrt(2 * len(vals))
    assert np.array_equal(pl.shadowing(7, 10, 30), pl.shadowing(7, 14, 30))
    assert not np.array_equal(pl.shadowing(7, 14, 30), pl.shadowing(7, 15, 30))


def test_disk_model_is_the_limit_case():
    radius = 1.5
    pl_cfg = PathLossConfig(enabled=True, shadowing_db=0.0, tx_power_dbm=300.0,
                            max_range_m=radius)
    cfg = LinkModelConfig(pathloss=pl_cfg)
    for seed in range(5):
        pos = _scatter(40, seed=seed)
        everyone = np.ones((40, 40), dtype=bool)
        f = link_fates(cfg, pos, 3, seed, np.full(40, 1000), everyone, ts=T_S)
        assert np.array_equal(f.status == LinkCode.DELIVERED, disk_graph(pos, radius))
        assert np.array_equal(f.status == LinkCode.DELIVERED,
                              reachable(pos, FlockConfig(n=40, radius=radius, min_degree=0)))


# ----------------------------------------------------------------------------------- medium

def _star(k: int) -> np.ndarray:
    """Receiver 0 at the origin, k senders on a circle of 1 m around it."""
    a = 2 * np.pi * np.arange(k) / k
    return np.vstack([[0.0, 0.0], np.c_[np.cos(a), np.sin(a)]])


@pytest.mark.parametrize("half_duplex", [False, True])
def test_collision_fraction_follows_slotted_aloha(half_duplex):
    slots, steps = 8, 2500
    med = Medium(MediumConfig(enabled=True, slots=slots, half_duplex=half_duplex), 2e6, 9, 0.01)
    for k in (1, 2, 4, 8, 16):
        pos = _star(k)
        n = k + 1
        links = ~np.eye(n, dtype=bool)
        on_air = np.ones(n, dtype=bool)
        on_air[0] = half_duplex  # the receiver transmits too only in the half-duplex case
        hits = sum(not med.collided(pos, t, 11, on_air, np.full(n, 48), links)[0, 1]
                   for t in range(steps))
        contenders = k + (1 if half_duplex else 0)
        p = (1 - 1 / slots) ** (contenders - 1)
        assert _binomial_ok(np.array(hits), steps, np.array(p)).all(), (k, hits / steps, p)


def test_hidden_terminals_collide_and_unheard_senders_do_not():
    # 1 -- 0 -- 2 in a chain 1 m apart: 1 and 2 cannot hear each other but 0 hears both;
    # 3 hears only 2 and, being 5 m from 1, is never disturbed by it
    pos = np.array([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    links = disk_graph(pos, 1.2)
    med = Medium(MediumConfig(enabled=True, slots=4, half_duplex=False), 2e6, 9, 0.01)
    on_air = np.array([False, True, True, False])
    seen = False
    for t in range(200):
        slot = med.slots_of(4, t, 4, 4)
        hit = med.collided(pos, t, 4, on_air, np.full(4, 48), links)
        assert hit[0, 1] == hit[0, 2] == (slot[1] == slot[2])
        assert not hit[3, 2]
        seen |= bool(hit[0, 1])
    assert seen


def test_airtime_sets_the_slot_count():
    med = Medium(MediumConfig(enabled=True), 2e6, 9, 0.01)
    assert med.slot_count(48) == 27  # 10 ms / (57 B * 8 / 2 Mbit/s + 130 us)
    assert med.slot_count(200) < med.slot_count(48)
    assert med.slot_count(10_000) == 1  # longer than a step: one shared slot


def test_dense_flocks_lose_more():
    cfg = LinkModelConfig(medium=MediumConfig(enabled=True))
    frac = []
    for n in (10, 80):
        pos = _scatter(n, side=4.0)
        reach = disk_graph(pos, 1.5)
        col = [(link_fates(cfg, pos, t, 0, np.full(n, 48), reach, ts=T_S).status
                == LinkCode.COLLIDED).sum() / max(reach.sum(), 1) for t in range(1, 40)]
        frac.append(np.mean(col))
    assert frac[1] > 2 * frac[0] > 0


# ------------------------------------------------------------------------------------ delay

def test_fixed_and_distance_delays():
    pos = np.array([[0.0, 0.0], [0.4, 0.0], [1.3, 0.0], [40.0, 0.0]])
    assert (link_delays(DelayConfig(enabled=True, base_steps=3), pos, 1, 0) == 3).all()
    d = link_delays(DelayConfig(enabled=True, steps_per_metre=2.0), pos, 1, 0)
    assert d[0, 1] == 1 + 0 and d[0, 2] == 1 + 2 and d[2, 0] == 3 and d[0, 3] == 10  # capped
    assert (link_delays(DelayConfig(), pos, 1, 0) == 1).all()


@pytest.mark.parametrize("cfg, mean, var, tail", [
    (DelayConfig(enabled=True, jitter="uniform", jitter_steps=4, max_steps=20), 2.0, 2.0,
     lambda k: (5 - k) / 5),
    (DelayConfig(enabled=True, jitter="geometric", retry_prob=0.3, max_steps=40),
     0.3 / 0.7, 0.3 / 0.49, lambda k: 0.3**k),
])
def test_jitter_distribution_moments(cfg, mean, var, tail):
    pos = _scatter(40)
    j = np.stack([link_delays(cfg, pos, t, 2) for t in range(20)]) - cfg.base_steps
    j = j[:, ~np.eye(40, dtype=bool)].ravel()
    n = len(j)
    assert abs(j.mean() - mean) < Z * math.sqrt(var / n)
    assert abs(j.var() - var) < 0.05 * var
    for k in (1, 2, 3):
        assert _binomial_ok(np.array((j >= k).sum()), n, np.array(tail(k))).all()


def test_delay_line_releases_in_order_with_ages():
    line: DelayLine[str] = DelayLine(3, inbox="all")
    delays = np.array([[1, 3, 1], [2, 1, 1], [1, 1, 1]])
    through = ~np.eye(3, dtype=bool)
    line.push(0, {0: "a0", 1: "b0", 2: "c0"}, delays, through)
    assert len(line) == 6
    got = line.pop(1)
    assert [(a.sender, a.age, a.item) for a in got[0]] == [(2, 1, "c0")]
    assert [a.sender for a in got[1]] == [2] and [a.sender for a in got[2]] == [0, 1]
    assert [(a.sender, a.age) for a in line.pop(2)[1]] == [(0, 2)]
    assert [(a.sender, a.age, a.item) for a in line.pop(3)[0]] == [(1, 3, "b0")]
    assert len(line) == 0 and not any(line.pop(4))


@pytest.mark.parametrize("policy, at3, stale", [("newest", [(2, 1)], 1),
                                                ("all", [(0, 3), (2, 1)], 0)])
def test_inbox_policy_for_late_and_out_of_order_frames(policy, at3, stale):
    line: DelayLine[int] = DelayLine(2, inbox=policy)
    only = np.array([[False, True], [False, False]])  # sender 1 -> receiver 0
    for t_sent, d in [(0, 3), (1, 1), (2, 1)]:  # frame 0 overtaken by frames 1 and 2
        line.push(t_sent, {1: t_sent}, np.full((2, 2), d), only)
        if t_sent == 1:
            assert [(a.t_sent, a.age) for a in line.pop(2)[0]] == [(1, 1)]
    assert [(a.t_sent, a.age) for a in line.pop(3)[0]] == at3
    assert line.dropped_stale == stale


def test_in_flight_frames_arrive_through_the_delay_line():
    cfg = LinkModelConfig(delay=DelayConfig(enabled=True, jitter="uniform", jitter_steps=3))
    model, n = LinkModel(cfg, 20, T_S), 20
    pos, line = _scatter(n), DelayLine(n, inbox="all")
    reach, expected, got, delays = disk_graph(pos, 1.5), 0, 0, {}
    for t in range(1, 30):
        f = model.fates(pos, t, 9, np.full(n, 48), reach)
        assert ((f.status == LinkCode.IN_FLIGHT) == (f.through & (f.delay > 1))).all()
        line.push(t - 1, {j: (j, t - 1) for j in range(n)}, f.delay, f.through)
        expected, delays[t - 1] = expected + int(f.through.sum()), f.delay
        arrivals = line.pop(t)
        for i, box in enumerate(arrivals):
            for a in box:
                assert a.item == (a.sender, a.t_sent)
                assert a.age == t - a.t_sent == delays[a.t_sent][i, a.sender]
        got += sum(map(len, arrivals))
    assert got + len(line) == expected and len(line) > 0


# --------------------------------------------------------------------------------- failures

def test_dropout_windows_and_flags():
    sched = FailureSchedule(FailureConfig(dropouts=(
        Dropout((1,), start=5, stop=8, act=False),
        Dropout((2, 3), start=4, receive=False),
    )), n=4)
    assert [sched.transmits(1, t) for t in (4, 5, 7, 8)] == [True, False, False, True]
    assert all(sched.acts(1, t) for t in range(10))
    assert sched.receives(2, 3) and not sched.transmits(2, 4) and not sched.acts(3, 1000)
    assert sched.receives(2, 1000) and not sched.receives(1, 6)


def test_silence_all_agents_and_region():
    pos = np.array([[0.0, 0.0], [5.0, 0.0], [0.5, 0.5]])
    sched = FailureSchedule(FailureConfig(silences=(
        Silence(start=2, stop=4),
        Silence(start=10, region=(0.0, 0.0, 1.0)),
        Silence(start=20, stop=21, agents=(1,)),
    )), n=3)
    assert sched.needs_positions
    assert sched.transmitting(1, pos).all() and not sched.receiving(3, pos).any()
    assert list(sched.transmitting(12, pos)) == [False, True, False]
    assert list(sched.receiving(20, pos)) == [False, False, False]
    assert list(sched.receiving(21, pos)) == [False, True, False]
    with pytest.raises(ValueError, match="positions"):
        sched.transmitting(10)


def test_fates_report_down_radios_first():
    n = 5
    cfg = LinkModelConfig(failures=FailureConfig(dropouts=(
        Dropout((1,), start=2, receive=False), Dropout((3,), start=2, transmit=False))))
    model, pos = LinkModel(cfg, n, T_S), np.zeros((n, 2))
    reach = ~np.eye(n, dtype=bool)
    sent = np.array([True, True, False, True, True])
    before = model.fates(pos, 2, 0, np.full(n, 8), reach, sent).status  # frames of t = 1
    others = np.arange(n) != 2
    assert (before[others, 2] == LinkCode.SILENT).all()  # dropouts start with frames of t = 2
    assert (before[reach & others[None, :]] == LinkCode.DELIVERED).all()
    s = model.fates(pos, 3, 0, np.full(n, 8), reach, sent).status  # frames of t = 2
    assert (s[[0, 2, 4], 1] == LinkCode.SENDER_DOWN).all()
    assert (s[3, [0, 4]] == LinkCode.RECEIVER_DOWN).all()
    assert (s[[0, 1, 3, 4], 2] == LinkCode.SILENT).all() and s[3, 1] == LinkCode.SENDER_DOWN
    assert s[0, 4] == s[4, 0] == LinkCode.DELIVERED


# ------------------------------------------------------------------------------ determinism

ALL_ON = LinkModelConfig(
    pathloss=PathLossConfig(enabled=True, tx_power_dbm=-40.0),
    medium=MediumConfig(enabled=True),
    delay=DelayConfig(enabled=True, jitter="geometric", retry_prob=0.3),
)


def test_fates_do_not_depend_on_call_order_or_driver():
    n = 30
    pos = [_scatter(n, seed=t, side=3.0) for t in range(20)]
    reach = [disk_graph(p, 1.5) for p in pos]
    sizes = np.arange(n) * 4

    def run(order):
        model = LinkModel(ALL_ON, n, T_S)
        return {t: model.fates(pos[t], t, 3, sizes, reach[t]) for t in order}

    a, b = run(range(20)), run(np.random.default_rng(0).permutation(20).tolist())
    assert all(np.array_equal(a[t].status, b[t].status) for t in range(20))
    assert all(np.array_equal(a[t].delay, b[t].delay) for t in range(20))
    other = LinkModel(ALL_ON, n, T_S).fates(pos[5], 5, 4, sizes, reach[5]).status
    assert not np.array_equal(other, a[5].status)


def test_per_link_fates_do_not_depend_on_the_other_agents():
    """Path loss and delay are per link: a sub-team's fates are the full team's sub-matrix."""
    cfg = LinkModelConfig(pathloss=ALL_ON.pathloss, delay=ALL_ON.delay)
    pos = _scatter(30, side=3.0)
    reach = np.ones((30, 30), dtype=bool)
    full = link_fates(cfg, pos, 7, 1, np.full(30, 48), reach, ts=T_S)
    sub = link_fates(cfg, pos[:12], 7, 1, np.full(12, 48), reach[:12, :12], ts=T_S)
    assert np.array_equal(sub.status, full.status[:12, :12])
    assert np.array_equal(sub.delay, full.delay[:12, :12])


def test_streams_are_independent():
    recv, send = pair_ids(60)
    a, b = uniform(0, 1, 3, send, recv).ravel(), uniform(0, 2, 3, send, recv).ravel()
    assert abs(np.corrcoef(a, b)[0, 1]) < Z / math.sqrt(len(a))
