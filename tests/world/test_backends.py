"""One registry entry per link backend (vgai_world.core.links.impairments.BACKENDS, written to
links/contract.py's ``LinkBackend``, as ns-3 is): a toy one registered from a module of its own
is a ``link_model`` section (config, JSON, ``--link-model NAME:VALUE``), decides the fates of
the stages it replaces, hands its IN_FLIGHT frames over later through ``LinkModel.late``, flies
the same in every driver (the in-process rollout and the message bus), is refused beside an
impairment of a stage it replaces, and is gone once unregistered."""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType

import numpy as np
import pytest
from toy_parts import Listener, StandStill, toy_fixture

from vgai_world.core.bus import BusRun, run_agents
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.edges import EdgeList
from vgai_world.core.hashing import link_uniform
from vgai_world.core.links.codes import LinkCode
from vgai_world.core.links.impairments import BACKENDS, Backend, unregister_backend
from vgai_world.core.links.model import LinkModel, LinkModelConfig
from vgai_world.core.rollout import rollout
from vgai_world.core.trajectory import Trajectory

COURIER = "courier"
TOY = '''
from dataclasses import dataclass

import numpy as np

from vgai_world.core.hashing import link_uniform
from vgai_world.core.links.codes import LinkCode
from vgai_world.core.links.contract import LateArrivals
from vgai_world.core.links.impairments import Backend, register_backend

DROP = 0xC0_0121  # the courier's stream of loss draws


@dataclass
class CourierConfig:
    enabled: bool = False
    lag: int = 2
    """Steps from sending to arrival of every frame it carries."""
    reach_m: float = 1.0
    """It carries the frames of links no longer than this at t; the others are LOST at once."""
    drop: float = 0.0
    """Probability a carried frame is lost on the way, drawn per (run seed, t-1, sender,
    receiver)."""


@dataclass(frozen=True)
class CourierFates:
    code: np.ndarray


class Courier:
    """Takes every frame of t-1 over a short link (IN_FLIGHT) and hands it over at t-1 + lag,
    unless the draw lost it or lag passes max_steps (too late to use): both lost in flight."""

    def __init__(self, cfg, n, ts, seed, max_steps):
        self.cfg, self.seed, self.max_steps = cfg, seed, max_steps
        self.t = -1
        self.bags = {}  # arrival step -> (recv, send, t_sent)

    def step(self, t, positions, on_air, sizes, edges, extra_db=None):
        if t != self.t + 1:
            raise RuntimeError(f"courier stepped to t={t} after t={self.t}")
        self.t = t
        length = np.linalg.norm(positions[edges.recv] - positions[edges.send], axis=1)
        code = np.full(len(edges), LinkCode.SILENT, np.uint8)
        carried = on_air[edges.send]
        code[carried & (length > self.cfg.reach_m)] = LinkCode.LOST
        take = carried & (length <= self.cfg.reach_m)
        code[take] = LinkCode.IN_FLIGHT
        self.bags[t - 1 + self.cfg.lag] = (edges.recv[take], edges.send[take], t - 1)
        return CourierFates(code)

    def late(self, t):
        none = np.zeros(0, np.int64)
        recv, send, s = self.bags.pop(t, (none, none, -1))
        if s < 0:  # nothing was sent before t = 0
            return LateArrivals(none, none, none, 0)
        kept = link_uniform(self.seed ^ DROP, s, send, recv) >= self.cfg.drop
        if self.cfg.lag > self.max_steps:
            kept[:] = False
        return LateArrivals(recv[kept], send[kept], np.full(int(kept.sum()), s, np.int64),
                            int((~kept).sum()))


register_backend(Backend("courier", CourierConfig, Courier,
                         "a courier: frames over short links arrive lag steps late",
                         "the courier", replaces=("reach", "contention", "delay"),
                         shorthand="lag"))
'''
N, STEPS, SEED = 8, 10, 3
FLOCK = dict(n=N, steps=STEPS, radius=3.0)

toy = toy_fixture("toy_backend", TOY, lambda: unregister_backend(COURIER))


def fly(link_model: str) -> tuple[Trajectory, BusRun, list[Listener]]:
    """The rollout's and the message bus's runs of one stand-still flock under ``link_model``,
    and the bus's listeners."""
    cfg = FlockConfig(**FLOCK, link_model=link_model)
    traj = rollout(cfg, StandStill(), seed=SEED)
    listeners = [Listener(i) for i in range(N)]
    return traj, run_agents(cfg, listeners, seed=SEED), listeners


def test_a_toy_backend_is_a_link_model_section(toy: ModuleType) -> None:
    assert BACKENDS[COURIER].replaces == ("reach", "contention", "delay")
    cfg = FlockConfig(**FLOCK, link_model=f"{COURIER}:3")  # the shorthand, as ns3:wifi is
    lm = cfg.link_model
    assert lm.enabled and lm.delays and lm.courier == toy.CourierConfig(enabled=True, lag=3)
    assert lm == FlockConfig(**FLOCK, link_model=f"{COURIER}.enabled=true,"
                                                 f"{COURIER}.lag=3").link_model
    doc = cfg.to_dict()
    assert doc["link_model"][COURIER] == {"enabled": True, "lag": 3, "reach_m": 1.0, "drop": 0.0}
    assert FlockConfig.from_dict(doc) == cfg  # its section round-trips through a config file
    assert COURIER not in LinkModelConfig().to_dict()  # off: not written


def test_a_toy_backend_decides_the_fates_and_both_drivers_agree(toy: ModuleType) -> None:
    lag = 2
    traj, bus, listeners = fly(f"{COURIER}:{lag},{COURIER}.drop=0.3")
    assert np.array_equal(traj.positions, bus.trajectory.positions)
    c = bus.counters
    flying, lost = [], 0
    for t in range(STEPS):
        links, codes = bus.links[t], bus.links.values(t)
        pos = traj.positions[t]  # where the courier saw them
        length = np.linalg.norm(pos[links.recv] - pos[links.send], axis=1)
        if t == 0:  # nothing was sent at t-1
            assert (codes == LinkCode.SILENT).all()
        else:  # the courier decided every link: too long LOST, the rest IN_FLIGHT
            np.testing.assert_array_equal(codes, np.where(length > 1.0, LinkCode.LOST,
                                                          LinkCode.IN_FLIGHT))
        flying.append(links.select(codes == LinkCode.IN_FLIGHT))
        # frames sent at s = t - lag, taken at relay step s + 1, arrive at t, unless dropped
        s = t - lag
        if s >= 0:
            sent = flying[s + 1]
            kept = link_uniform(SEED ^ toy.DROP, s, sent.send, sent.recv) >= 0.3
            lost += int((~kept).sum())
            expected = sent.select(kept)
        else:
            expected = EdgeList.from_pairs(N, np.zeros(0, np.int64), np.zeros(0, np.int64))
        assert bus.trajectory.heard[t] == expected == traj.heard[t], t
        for i, p in enumerate(listeners):  # what each agent's inbox held
            assert p.heard[t] == sorted(expected.send[expected.recv == i].tolist())
    in_flight = sum(len(f) for f in flying)
    assert in_flight
    assert (np.concatenate([bus.links.values(t) for t in range(1, STEPS)])
            == LinkCode.LOST).any()  # some links are too long
    assert lost and c["lost_in_flight"] == lost
    assert c["in_flight"] == in_flight
    assert c["delivered"] == c["delivered_late"] == sum(len(traj.heard[t]) for t in range(STEPS))
    # pending at the end: the frames of the last lag - 1 steps
    assert c["delivered"] + lost + sum(len(f) for f in flying[STEPS - lag + 1:]) == in_flight
    assert c["dropped_loss"] == sum(int((bus.links.values(t) == LinkCode.LOST).sum())
                                    for t in range(STEPS))
    assert bus.trajectory.heard == traj.heard and bus.trajectory.graph == traj.graph


def test_a_toy_backends_late_frames_past_max_steps_are_lost_in_flight(toy: ModuleType) -> None:
    traj, bus, _ = fly(f"{COURIER}:3,delay.max_steps=2")
    c = bus.counters
    assert not any(len(traj.heard[t]) for t in range(STEPS)) and c["delivered"] == 0
    due = sum(int((bus.links.values(t) == LinkCode.IN_FLIGHT).sum())
              for t in range(1, STEPS - 3 + 1))  # taken at s + 1, due at s + 3 <= STEPS - 1
    assert due and c["lost_in_flight"] == due
    assert bus.trajectory.heard == traj.heard


@pytest.mark.parametrize("impairment", ["pathloss", "medium", "delay"])
def test_an_impairment_in_a_stage_the_toy_backend_replaces_is_refused(
        toy: ModuleType, impairment: str) -> None:
    with pytest.raises(ConfigError) as err:
        FlockConfig(link_model=f"{COURIER}:2,{impairment}.enabled=true")
    assert str(err.value) == (f"courier is on with {impairment}: the courier models path loss, "
                              "the medium and delays itself; turn those off (delay.max_steps "
                              "and delay.inbox still apply)")


def test_the_toy_backend_is_one_radio_beside_the_other_stages(toy: ModuleType) -> None:
    with pytest.raises(ConfigError, match="link backends ns3, courier are on: one radio"):
        LinkModelConfig.from_dict({"ns3": {"enabled": True}, COURIER: {"enabled": True}})
    # an impairment of a stage it leaves to the model runs beside it (failures: radios)
    silence = '[{"start": 2, "stop": 5, "agents": [1]}]'
    assert FlockConfig(link_model=f"{COURIER}:2,failures.silences={silence}").link_model.enabled


def test_a_frame_the_model_stopped_is_not_handed_over_later(toy: ModuleType) -> None:
    cfg = FlockConfig(**FLOCK, loss=0.5, link_model=f"{COURIER}:2")
    bus = run_agents(cfg, [Listener(i) for i in range(N)], seed=SEED)
    for t in range(2, STEPS):  # lag 2: the frames IN_FLIGHT at t - 1 arrive at t
        flying = bus.links[t - 1].select(bus.links.values(t - 1) == LinkCode.IN_FLIGHT)
        assert bus.trajectory.heard[t] == flying, t


def test_a_backend_declares_stages_the_model_can_leave_to_it(toy: ModuleType) -> None:
    with pytest.raises(ValueError, match="use stages of"):
        Backend("bad", toy.CourierConfig, toy.Courier, "", "bad", replaces=("route",))
    with pytest.raises(ValueError, match="must replace 'delay'"):
        Backend("bad", toy.CourierConfig, toy.Courier, "", "bad", replaces=("reach",))


def test_an_unregistered_backend_is_an_unknown_section(
        toy_module: Callable[[str, str], ModuleType]) -> None:
    try:
        toy_module("toy_backend_gone", TOY)
        assert COURIER in BACKENDS
        LinkModel(LinkModelConfig.from_dict({COURIER: {"enabled": True}}), N, 0.01)
    finally:
        unregister_backend(COURIER)
    assert list(BACKENDS) == ["ns3"]
    with pytest.raises(ConfigError, match=r"unknown link model keys \['courier'\]"):
        LinkModelConfig.from_dict({COURIER: {"enabled": True}})
    with pytest.raises(ConfigError, match="--link-model courier:2: cannot read it as a JSON"):
        FlockConfig(link_model=f"{COURIER}:2")
    unregister_backend(COURIER)  # gone twice is no error
