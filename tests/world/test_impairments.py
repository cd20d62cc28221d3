"""One registry entry per impairment (vgai_world.core.links.impairments): a toy one registered
from a module of its own is a ``link_model`` section (config, JSON, ``--link-model``), runs in
its stage of every step's fates and drops what it should in every driver (the in-process
rollout and the message bus); the built-in five keep their documented order."""

from __future__ import annotations

from types import ModuleType

import pytest
from toy_parts import Listener, StandStill, toy_fixture

from vgai_world.core.bus import run_agents
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.links.codes import LinkCode
from vgai_world.core.links.contract import STAGES
from vgai_world.core.links.impairments import BACKENDS, IMPAIRMENTS, unregister_impairment
from vgai_world.core.links.model import LinkModelConfig
from vgai_world.core.rollout import rollout

ODD_DROP = "odd_drop"
TOY = '''
from dataclasses import dataclass

from vgai_world.core.links.impairments import Impairment, register_impairment


@dataclass
class OddDropConfig:
    enabled: bool = False
    parity: int = 1
    """Links whose sender id has this parity are lost."""


def drop_odd(cfg, step):
    step.ok &= step.edges.send % 2 != cfg.parity


register_impairment(Impairment("odd_drop", OddDropConfig, "reach", drop_odd,
                               "every frame of a sender of the given parity is lost"))
'''


toy = toy_fixture("toy_impairment", TOY, lambda: unregister_impairment(ODD_DROP))


def test_a_toy_impairment_runs_end_to_end_through_the_registry(toy: ModuleType) -> None:
    assert IMPAIRMENTS[ODD_DROP].stage == "reach"
    cfg = FlockConfig(n=10, steps=6, radius=3.0, link_model=f"{ODD_DROP}.enabled=true")
    assert cfg.link_model.enabled and cfg.link_model.odd_drop.enabled
    doc = cfg.to_dict()
    assert doc["link_model"][ODD_DROP] == {"enabled": True, "parity": 1}
    assert FlockConfig.from_dict(doc) == cfg  # its section round-trips through a config file
    assert ODD_DROP not in FlockConfig(link_model="delay.enabled=true").to_dict()["link_model"]

    traj = rollout(cfg, StandStill(), seed=2)
    existed = sum(len(traj.graph[t]) for t in range(1, cfg.steps))
    assert existed and not any((traj.heard[t].send % 2 == 1).any() for t in range(cfg.steps))
    assert any((traj.heard[t].send % 2 == 0).any() for t in range(1, cfg.steps))
    assert any((traj.graph[t].send % 2 == 1).any() for t in range(1, cfg.steps))

    policies = [Listener(i) for i in range(cfg.n)]
    bus = run_agents(cfg, policies, seed=2)
    heard = [j for p in policies for step in p.heard for j in step]
    assert heard and all(j % 2 == 0 for j in heard)
    for t in range(1, cfg.steps):
        links, codes = bus.links[t], bus.links.values(t)
        odd = links.send % 2 == 1
        assert (codes[odd] == LinkCode.LOST).all() and (codes[~odd] == LinkCode.DELIVERED).all()

    even = FlockConfig(n=10, steps=6, radius=3.0,
                       link_model=f"{ODD_DROP}.enabled=true,{ODD_DROP}.parity=0")
    traj = rollout(even, StandStill(), seed=2)
    assert not any((traj.heard[t].send % 2 == 0).any() for t in range(even.steps))


def test_a_toy_impairment_in_a_backends_stage_is_refused_with_it(toy: ModuleType) -> None:
    with pytest.raises(ConfigError, match=r"ns3 is on with odd_drop: ns-3 models path loss, "
                                          r"the medium and delays itself"):
        LinkModelConfig.from_dict({"ns3": {"enabled": True}, ODD_DROP: {"enabled": True}})


def test_an_unregistered_section_is_an_unknown_key() -> None:
    with pytest.raises(ConfigError, match=r"unknown link model keys \['odd_drop'\]"):
        LinkModelConfig.from_dict({"odd_drop": {"enabled": True}})


def test_the_built_in_impairments_and_their_stages() -> None:
    assert {k: v.stage for k, v in IMPAIRMENTS.items()} == {
        "pathloss": "reach", "medium": "contention", "delay": "delay", "failures": "radios",
        "terrain": "budget"}
    assert STAGES == ("budget", "reach", "radios", "contention", "delay")
    assert list(BACKENDS) == ["ns3"] and BACKENDS["ns3"].replaces == ("reach", "contention",
                                                                        "delay")
    # the paper's radio writes what it wrote before the registry: no backend, no terrain
    assert list(LinkModelConfig().to_dict()) == ["bitrate_bps", "overhead_bytes", "pathloss",
                                                 "medium", "delay", "failures"]
