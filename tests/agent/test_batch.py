"""A host's agents in one vectorized call (``AgentBatch``): the same trajectory as the per-agent
form and the in-process rollout (for vision policies: the batched rollout's, bit for bit), rows
that depend only on their own agent, bit for bit whatever the grouping, atomic failures, and a
host that isolates a failing agent."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
import torch

from vgai_agent.learned import LearnedBatch
from vgai_agent.local import LocalBatch, LocalController
from vgai_agent.registry import make_controller
from vgai_world.core.bus import run_agents, run_batches
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import AgentBatch, Message, PerAgentBatch, agent_batch
from vgai_world.core.episode import Episode
from vgai_world.core.rollout import rollout

ROOT = Path(__file__).resolve().parents[2]
HOSTS = [range(0, 3), range(3, 11), range(11, 18)]  # uneven blocks, one below 16 agents


@pytest.fixture
def one_thread():
    """The agent host's torch setting (node.pin_torch_threads): the bit-for-bit guarantees of
    ``LearnedBatch`` are stated for one thread."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _controller(name: str, cfg: FlockConfig):
    if name == "local":
        return LocalController.from_config(cfg)
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)  # "trained at steps=100"
    return make_controller(name, cfg)


@pytest.mark.parametrize("name", ["local", "dagnn-disk", "grnn-disk"])
@pytest.mark.parametrize("loss,budget", [(0.0, 0), (0.2, 0), (0.1, 300)])
def test_batched_hosts_fly_the_per_agent_and_in_process_trajectory(name, loss, budget,
                                                                    one_thread):
    cfg = FlockConfig(n=18, steps=40, loss=loss)
    ctrl = _controller(name, cfg)
    batches = [agent_batch(ctrl, ids) for ids in HOSTS]
    assert all(b.atomic and not isinstance(b, PerAgentBatch) for b in batches)
    got = run_batches(cfg, batches, seed=2, budget_bytes=budget)
    per = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], seed=2,
                     budget_bytes=budget)
    ref = rollout(cfg, ctrl, seed=2, budget_bytes=budget)
    assert (got.trajectory.adj == ref.adj).all() and (got.trajectory.reach == ref.reach).all()
    assert (per.trajectory.adj == ref.adj).all()
    assert all(p.nbytes == ctrl.payload_nbytes for out in got.outboxes for p in out)
    if budget:
        assert got.counters["dropped_budget"] > 0
    assert np.abs(ref.actions).max() > 0.1  # the controller acts: no zero run
    # the batch runs the in-process formulas on its inboxes (dead-reckoned states: ~1e-15 m);
    # the per-agent form has its own float arithmetic (float32 networks: ~1e-7)
    np.testing.assert_allclose(got.trajectory.positions, ref.positions, rtol=0, atol=1e-9)
    atol = 1e-9 if name == "local" else 1e-5
    np.testing.assert_allclose(got.trajectory.positions, per.trajectory.positions, rtol=0,
                               atol=atol)
    np.testing.assert_allclose(got.trajectory.actions, per.trajectory.actions, rtol=0,
                               atol=atol * 100)


def _step_inputs(cfg: FlockConfig, ctrl, steps: int, images=None):
    """Every agent's (obs, inbox) at each of ``steps`` steps of a per-agent episode."""
    pols = [ctrl.agent_policy(i) for i in range(cfg.n)]
    ep = Episode(cfg, 1, images=images)
    out = []
    for _ in range(steps):
        relay, obs = ep.deliver(), ep.observe()
        o = [obs.agent(i) for i in range(cfg.n)]
        out.append((o, [relay.inboxes[i] for i in range(cfg.n)]))
        u = np.empty((cfg.n, 2))
        for i in range(cfg.n):
            u[i], payload = pols[i].step(o[i], relay.inboxes[i])
            ep.submit(i, payload)
        ep.apply(u)
    return out


def _run(batch: AgentBatch, inputs, groups) -> dict[int, list]:
    """Each agent's (action, outbox) per step with the agents stepped in ``groups`` per step."""
    batch.reset()
    rows: dict[int, list] = {i: [] for g in groups for i in g}
    for obs, boxes in inputs:
        for g in groups:
            u, out = batch.step(g, [obs[i] for i in g], [boxes[i] for i in g])
            for k, i in enumerate(g):
                rows[i].append((np.array(u[k]), np.array(out[k])))
    return rows


def _grouping_mismatches(ctrl, inputs, ids: list[int]) -> tuple[dict[int, list], list]:
    """(the rows of one call for all, the (agent, grouping) pairs whose bits differ from them
    when the agents go one by one or in shuffled uneven groups)."""
    whole = _run(agent_batch(ctrl, ids), inputs, [ids])
    order = np.random.default_rng(0).permutation(len(ids)).tolist()
    bad = []
    for groups in ([[i] for i in ids], [order[:5], order[5:6], order[6:]]):
        got = _run(agent_batch(ctrl, ids), inputs, groups)
        bad += [(i, len(groups)) for i in ids
                if not all(np.array_equal(u1, u2) and np.array_equal(o1, o2)
                           for (u1, o1), (u2, o2) in zip(whole[i], got[i], strict=True))]
    return whole, bad


def _replaced(inputs, agent: int, swap) -> list:
    """``inputs`` with ``agent``'s (obs, inbox) replaced by ``swap(obs, inbox)`` at every step."""
    out = []
    for obs, boxes in inputs:
        obs, boxes = list(obs), list(boxes)
        obs[agent], boxes[agent] = swap(obs[agent], boxes[agent])
        out.append((obs, boxes))
    return out


def _moved_rows(ctrl, noisy, whole: dict[int, list], ids: list[int]) -> list[int]:
    """The agents whose rows differ from ``whole`` when stepped on ``noisy`` inputs."""
    got = _run(agent_batch(ctrl, ids), noisy, [ids])
    return [i for i in ids
            if not all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
                       for a, b in zip(got[i], whole[i], strict=True))]


@pytest.mark.parametrize("name", ["local", "dagnn-disk", "grnn-disk"])
def test_a_row_is_its_own_agents_whatever_the_grouping(name, one_thread):
    """Bit for bit: one call for all, agents one by one, shuffled uneven groups; and another
    agent's inputs, even garbage, do not move a row (no information crosses rows)."""
    cfg = FlockConfig(n=20, steps=6)
    ctrl = _controller(name, cfg)
    inputs = _step_inputs(cfg, ctrl, 6)
    ids = list(range(cfg.n))
    whole, bad = _grouping_mismatches(ctrl, inputs, ids)
    assert not bad, (name, bad)
    rng = np.random.default_rng(0)

    def noise(o, box):  # agent 7's observation and inbox replaced by noise at every step
        return (type(o)(o.t, 7, rng.normal(size=2) * 5, rng.normal(size=2)),
                [Message(j, o.t - 1, rng.normal(size=m.payload.shape)) for j, m in
                 zip(range(8, 8 + len(box)), box, strict=False)])

    assert _moved_rows(ctrl, _replaced(inputs, 7, noise), whole, ids) == [7]


def test_a_failing_batch_changes_no_agent_and_the_host_isolates_the_agent(one_thread):
    """A malformed inbox (a payload too short to hold a state) makes the batch raise before it
    touches any recurrent state; the host then steps the agents one by one, and only that
    agent reports policy_error."""
    from vgai_agent.node import AgentHost
    from vgai_world.runtime import protocol as P

    cfg = FlockConfig(n=6, steps=3)
    ctrl = _controller("grnn-disk", cfg)
    inputs = _step_inputs(cfg, ctrl, 3)
    batch = agent_batch(ctrl, range(6))
    assert isinstance(batch, LearnedBatch)
    obs, boxes = inputs[2]
    boxes = list(boxes)
    j = next(i for i in range(6) if len(boxes[i]))
    boxes[j] = [Message(m.sender, m.t, m.payload[:3]) for m in boxes[j]]
    _run(batch, inputs[:2], [list(range(6))])
    hidden = batch._hidden.clone()
    with pytest.raises(ValueError, match="shorter"):
        batch.step(list(range(6)), obs, boxes)
    assert torch.equal(batch._hidden, hidden)

    class Pub:
        def __init__(self) -> None:
            self.sent: list[bytes] = []

        def put(self, payload: bytes, **_: object) -> None:
            self.sent.append(payload)

    host = AgentHost(None, "iso", batch, n=6)  # no session: its two publishers are stubs
    host._action = {i: Pub() for i in range(6)}
    host._outbox = {i: Pub() for i in range(6)}
    host.session = type("S", (), {"new_timestamp": lambda self: None})()
    host._run_jobs([(i, 2, obs[i], boxes[i]) for i in range(6)])
    assert host.counters["policy_error"] == 1
    for i in range(6):
        t, agent, u = P.decode_action(host._action[i].sent[0])
        assert (t, agent) == (2, i) and ((u is None) == (i == j)), i
        assert len(host._outbox[i].sent) == (0 if i == j else 1)


def test_controllers_without_a_vectorized_form_fall_back_per_agent():
    class PerAgentOnly:
        def agent_policy(self, i):
            return LocalController(1.0).agent_policy(i)

    b = agent_batch(PerAgentOnly(), [0, 2])
    assert isinstance(b, PerAgentBatch) and not b.atomic and b.ids == [0, 2]
    assert isinstance(agent_batch(LocalController(1.0), [1]), LocalBatch)


VISION = ["vis-grnn-disk", "vis-dagnn-disk-f12"]


def _vision(name: str, cfg: FlockConfig):
    from vgai_train.checkpoint import make_images

    ctrl = _controller(name, cfg)
    return ctrl, make_images(ctrl, cfg)


@pytest.mark.parametrize("name", VISION)
def test_vision_hosts_fly_the_in_process_batched_trajectory_bit_for_bit(name, one_thread):
    """One CNN pass per host block (uneven blocks, one below MIN_ROWS) computes what the
    batched in-process rollout does over the whole team: equal positions, not close ones
    (``vgai swarm --check`` relies on it). The per-agent form (one strip per CNN call, float64
    fold) is a different float computation: close, not equal."""
    cfg = FlockConfig(n=18, steps=12)
    ctrl, images = _vision(name, cfg)
    with images:
        batches = [agent_batch(ctrl, ids) for ids in HOSTS]
        assert all(isinstance(b, LearnedBatch) and b.atomic for b in batches)
        got = run_batches(cfg, batches, seed=3, images=images)
        ref = rollout(cfg, ctrl, seed=3, images=images)
        per = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], seed=3,
                         images=images)
    assert np.abs(ref.actions).max() > 0.1
    assert all(p.nbytes == ctrl.payload_nbytes for out in got.outboxes for p in out)
    assert np.array_equal(got.trajectory.actions, ref.actions)
    assert np.array_equal(got.trajectory.positions, ref.positions)
    np.testing.assert_allclose(per.trajectory.positions, ref.positions, rtol=0, atol=1e-4)


@pytest.mark.parametrize("name", VISION)
def test_a_vision_row_is_its_own_agents_camera_memory_whatever_the_grouping(name, one_thread):
    """Bit for bit whatever the grouping (all at once, one by one, shuffled uneven groups):
    each row keeps its own last strips; another agent's strip, even noise, moves no other row."""
    cfg = FlockConfig(n=18, steps=4)
    ctrl, images = _vision(name, cfg)
    with images:
        inputs = _step_inputs(cfg, ctrl, 4, images)
    ids = list(range(cfg.n))
    whole, bad = _grouping_mismatches(ctrl, inputs, ids)
    assert not bad, (name, bad)
    rng = np.random.default_rng(1)

    def noise(o, box):  # agent 7 sees a noise strip at every step
        return type(o)(o.t, 7, o.position, o.velocity,
                       rng.integers(0, 256, o.image.shape, dtype=np.uint8)), box

    assert _moved_rows(ctrl, _replaced(inputs, 7, noise), whole, ids) == [7]


def test_a_vision_batch_without_an_image_changes_no_row(one_thread):
    cfg = FlockConfig(n=4, steps=2)
    ctrl, images = _vision("vis-grnn-disk", cfg)
    with images:
        ep = Episode(cfg, 0, images=images)
        relay, obs = ep.deliver(), ep.observe()
    batch = agent_batch(ctrl, range(4))
    o = [obs.agent(i) for i in range(4)]
    batch.step([0, 1], o[:2], [relay.inboxes[0], relay.inboxes[1]])
    hidden, stacks = batch._hidden.clone(), batch._stacks.copy()
    blind = [type(x)(x.t, x.agent, x.position, x.velocity, None) for x in o]
    with pytest.raises(ValueError, match="image is missing"):
        batch.step([0, 1, 2, 3], [o[0], blind[1], o[2], o[3]], [relay.inboxes[i]
                                                                for i in range(4)])
    assert torch.equal(batch._hidden, hidden) and np.array_equal(batch._stacks, stacks)
    small = [type(x)(x.t, x.agent, x.position, x.velocity, x.image[:, :-4]) for x in o]
    with pytest.raises(ValueError, match="camera strips of shape"):
        batch.step([2, 3], small[2:], [relay.inboxes[2], relay.inboxes[3]])
    assert torch.equal(batch._hidden, hidden) and np.array_equal(batch._stacks, stacks)


def test_a_one_frame_vision_batch_is_the_batched_rollout(one_thread):
    """A policy that sees only its current strip (frames 1; untrained, seeded weights) keeps
    no camera memory and still equals the batched rollout."""
    from vgai_agent.learned import LearnedController
    from vgai_agent.models.policy import build_policy
    from vgai_train.config import TrainConfig
    from vgai_world.render.renderer import RenderConfig, make_image_source

    cfg = FlockConfig(n=18, steps=5)
    torch.manual_seed(0)
    model = TrainConfig(arch="vis-grnn", frames=1, features=8, hidden=16).model_dict()
    ctrl = LearnedController(build_policy("vis-grnn", model, (36, 256)), "vis-grnn")
    assert ctrl.policy.frames == 1
    with make_image_source(cfg, RenderConfig(width=64, height=36)) as images:
        got = run_batches(cfg, [agent_batch(ctrl, ids) for ids in HOSTS], seed=3,
                          images=images)
        ref = rollout(cfg, ctrl, seed=3, images=images)
    assert np.abs(ref.actions).max() > 1e-3  # it acts
    assert np.array_equal(got.trajectory.actions, ref.actions)


@pytest.mark.parametrize("name", VISION)
def test_the_in_process_cnn_gives_the_same_bits_on_any_number_of_threads(name, one_thread,
                                                                          monkeypatch):
    """The batched form runs its CNN in row chunks of >= MIN_ROWS on ``cnn_threads`` threads:
    every chunking gives the bits of one call over the whole team, so an episode is the same
    on 1, 2 or 3 threads (and the hosts' batches still equal it)."""
    cfg = FlockConfig(n=50, steps=6)
    trajs = {}
    for threads in ("1", "2", "3"):
        monkeypatch.setenv("VGAI_CNN_THREADS", threads)
        ctrl, images = _vision(name, cfg)
        assert ctrl.cnn_threads == int(threads)
        with images:
            trajs[threads] = rollout(cfg, ctrl, seed=4, images=images)
    for threads in ("2", "3"):
        assert np.array_equal(trajs[threads].actions, trajs["1"].actions), threads
    assert np.abs(trajs["1"].actions).max() > 0.1
