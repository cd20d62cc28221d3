"""One registry entry per topology (vgai_world.core.topology): a toy one registered from a module
of its own is a valid ``comm``, builds the graph every driver flies (the in-process rollout and
the message bus), and plans its memory; the built-in ones are the paper's disk and KNN."""

from __future__ import annotations

from types import ModuleType

import numpy as np
import pytest
from toy_parts import Listener, StandStill, toy_fixture

from vgai_world.core import config as core_config
from vgai_world.core.bus import run_agents
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.edges import EdgeList
from vgai_world.core.graph import disk_edges, reachable_edges
from vgai_world.core.rollout import rollout
from vgai_world.core.topology import DISK, KNN, TOPOLOGIES, topology, unregister_topology
from vgai_world.runtime.runtime_config import expected_degree

RING = "toy-ring"
TOY = '''
import numpy as np

from vgai_world.core.edges import EdgeList
from vgai_world.core.topology import Topology, register_topology


def ring(positions, cfg):
    """Agent i hears i - 1 and i + 1 (mod N), wherever they are."""
    n = len(positions)
    i = np.arange(n)
    recv = np.concatenate([i, i])
    send = np.concatenate([(i - 1) % n, (i + 1) % n])
    return EdgeList.from_pairs(n, recv, send)


register_topology(Topology("toy-ring", ring, "each agent hears its two ring neighbours",
                           degree=lambda cfg, margin: 2.0))
'''


def ring(n: int) -> EdgeList:
    i = np.arange(n)
    return EdgeList.from_pairs(n, np.concatenate([i, i]),
                               np.concatenate([(i - 1) % n, (i + 1) % n]))


toy = toy_fixture("toy_topology", TOY, lambda: unregister_topology(RING))


def test_a_toy_topology_flies_end_to_end_through_the_registry(toy: ModuleType) -> None:
    assert RING in TOPOLOGIES and RING in core_config.COMM_MODELS  # the CLI's --comm choices
    n = 8
    cfg = FlockConfig(n=n, steps=4, comm=RING, radius=0.5, min_degree=1)  # a valid comm now
    assert cfg.to_dict()["comm"] == RING and FlockConfig.from_dict(cfg.to_dict()) == cfg
    ctrl = StandStill()
    traj = rollout(cfg, ctrl, seed=1)
    pos = traj.positions[0]
    assert disk_edges(pos, cfg.radius) != ring(n)  # the disk would give another graph
    for t in range(cfg.steps):
        assert traj.graph[t] == ring(n) == reachable_edges(traj.positions[t], cfg)
    assert all(heard == ring(n) for heard in ctrl.heard[1:])  # what the controller got
    assert expected_degree(cfg) == 2.0

    policies = [Listener(i) for i in range(n)]
    bus = run_agents(cfg, policies, seed=1)  # the per-agent form over the radio
    assert all(bus.links[t] == ring(n) for t in range(cfg.steps))
    for i, p in enumerate(policies):
        assert p.heard[0] == [] and all(h == sorted({(i - 1) % n, (i + 1) % n})
                                        for h in p.heard[1:])


def test_an_unregistered_topology_is_one_clear_config_error() -> None:
    with pytest.raises(ConfigError, match=r"comm='ring': unknown topology; use one of "
                                          r"\('disk', 'knn'"):
        FlockConfig(comm="ring")


def test_the_built_in_topologies_are_the_papers_disk_and_knn() -> None:
    assert tuple(TOPOLOGIES)[:2] == (DISK, KNN) == ("disk", "knn")
    assert topology(DISK).reads == ("radius",) and "k_nn" in topology(KNN).reads
    pos = np.random.default_rng(0).uniform(-2, 2, (20, 2))
    assert reachable_edges(pos, FlockConfig(n=20)) == disk_edges(pos, 1.5)
    # the published code's KNN: the K - 1 nearest, symmetrized
    pub = FlockConfig(n=20, comm=KNN, k_nn=4, dynamics="published-code")
    direct = FlockConfig(n=20, comm=KNN, k_nn=3, knn_symmetry="union")
    assert reachable_edges(pos, pub) == reachable_edges(pos, direct)
