"""The sparse (edge list) paths equal the dense (N, N) ones they replaced, at small N.

Three kinds of evidence:
- each sparse function against the dense formula it replaced (copied here verbatim from the
  last dense commit, b16c346), on several seeds, disk and KNN (none / union / mutual);
- the learned controllers' batched step with the sparse CSR GSO against the dense
  ``shift_operator`` @ registers step, for both GSOs ('mean', 'adjacency');
- whole episodes against ``data/dense_costs.json``, written by the dense implementation
  (``data/make_dense_costs.py``): costs, final states and link counts of the centralized,
  local and shipped learned controllers, disk, KNN, loss, budget, N = 75, link models on.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from vgai_world.core.config import FlockConfig
from vgai_world.core.edge_series import EdgeSeries
from vgai_world.core.edges import EdgeList
from vgai_world.core.expert import local_action, relative_features
from vgai_world.core.graph import (
    delivered_mask,
    disk_edges,
    knn_edges,
    link_uniform,
    shift_operator,
    shift_weights,
)
from vgai_world.core.links.medium import Medium, MediumConfig
from vgai_world.core.links.pathloss import PathLoss, PathLossConfig

DATA = Path(__file__).parent / "data" / "dense_costs.json"
SEEDS = (0, 1, 2, 3)


def _graphs(pos: np.ndarray) -> dict[str, EdgeList]:
    return {"disk": disk_edges(pos, 1.5), "knn": knn_edges(pos, 5),
            "knn-union": knn_edges(pos, 5, "union"), "knn-mutual": knn_edges(pos, 5, "mutual")}


def _state(seed: int, n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-3, 3, (n, 2)), rng.normal(size=(n, 2))


# ------------------------------------------------------------ the dense formulas, as they were

def _dense_disk(pos, r):
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    return (d <= r) & ~np.eye(len(pos), dtype=bool)


def _dense_knn(pos, k, symmetry):
    n = len(pos)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.diag(np.full(n, np.inf))
    adj = np.zeros((n, n), bool)
    adj[np.repeat(np.arange(n), k), np.argsort(d, axis=1)[:, :k].ravel()] = True
    return {"none": adj, "union": adj | adj.T, "mutual": adj & adj.T}[symmetry]


def _dense_delivered(adj, seed, step, loss):
    n = adj.shape[0]
    recv, send = np.meshgrid(np.arange(n, dtype=np.uint64), np.arange(n, dtype=np.uint64),
                             indexing="ij")
    return adj & (link_uniform(seed, step, send, recv) >= loss)


def _dense_relative_features(positions, velocities, adj):
    n = len(positions)
    rij = positions[:, None, :] - positions[None, :, :]
    d2 = np.einsum("ijk,ijk->ij", rij, rij)
    a = adj & (d2 > 0)
    inv2 = np.divide(1.0, d2, out=np.zeros_like(d2), where=a)
    dv = (velocities[:, None, :] - velocities[None, :, :]) * a[..., None]
    out = np.empty((n, 6))
    out[:, 0:2] = dv.sum(axis=1)
    out[:, 2:4] = (rij * (inv2**2)[..., None]).sum(axis=1)
    out[:, 4:6] = (rij * inv2[..., None]).sum(axis=1)
    return out


def _dense_consensus(velocities, adj):
    a = adj.astype(np.float64)
    return -(a.sum(axis=1, keepdims=True) * velocities - a @ velocities)


def _dense_local_action(positions, velocities, adj, rho, sign=1.0):
    from scipy.spatial import cKDTree

    out = np.zeros((len(positions), 2))
    pairs = cKDTree(positions).query_pairs(rho, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    rij = positions[i] - positions[j]
    d2 = np.einsum("ij,ij->i", rij, rij)
    d2 = np.where(d2 > 0, d2, np.inf)
    f = 2.0 * rij * (1.0 / d2**2 + sign / d2)[:, None]
    wi, wj = adj[i, j], adj[j, i]
    np.add.at(out, i[wi], f[wi])
    np.add.at(out, j[wj], -f[wj])
    return _dense_consensus(velocities, adj) + out


def _dense_collided(med, positions, t, seed, on_air, nbytes, links):
    n = len(on_air)
    if not on_air.any():
        return np.zeros((n, n), dtype=bool)
    slots = med.slot_count(int(np.max(np.where(on_air, nbytes, 0))))
    slot = med.slots_of(seed, t, n, slots)
    if med.cfg.interference_range_m is None:
        hear = links.copy()
    else:
        dist = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
        hear = dist <= med.cfg.interference_range_m
    np.fill_diagonal(hear, med.cfg.half_duplex)
    loud = (hear & on_air[None, :]).astype(np.int32)
    same = (slot[:, None] == slot[None, :]).astype(np.int32)
    return (loud @ same - loud) > 0


# --------------------------------------------------------------------------------- the tests

@pytest.mark.parametrize("seed", SEEDS)
def test_graphs_equal_brute_force_and_keep_the_edge_contract(seed):
    pos, _ = _state(seed)
    dense = {"disk": _dense_disk(pos, 1.5), "knn": _dense_knn(pos, 5, "none"),
             "knn-union": _dense_knn(pos, 5, "union"), "knn-mutual": _dense_knn(pos, 5, "mutual")}
    for name, e in _graphs(pos).items():
        np.testing.assert_array_equal(e.dense(), dense[name], err_msg=name)
        keys = e.keys
        assert (np.diff(keys) > 0).all() and not (e.recv == e.send).any(), name
        assert e == EdgeList.from_dense(dense[name]), name
        assert e.recv.dtype == e.send.dtype == np.int64
        np.testing.assert_array_equal(e.indptr[1:] - e.indptr[:-1], dense[name].sum(1))
    assert (_graphs(pos)["knn"].in_degree() == 5).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_loss_draws_equal_the_dense_ones(seed):
    pos, _ = _state(seed)
    for e in _graphs(pos).values():
        for loss in (0.0, 0.3):
            got = e.scatter(delivered_mask(e, seed, 5, loss), False, bool)
            np.testing.assert_array_equal(got, _dense_delivered(e.dense(), seed, 5, loss))


@pytest.mark.parametrize("seed", SEEDS)
def test_features_and_local_controller_equal_the_dense_formulas(seed):
    pos, vel = _state(seed)
    pos[3] = pos[4]  # a coincident pair contributes nothing, in both
    for name, e in _graphs(pos).items():
        adj = e.dense()
        # per-receiver sums in the same order over the same terms: bit for bit
        np.testing.assert_array_equal(relative_features(pos, vel, e),
                                      _dense_relative_features(pos, vel, adj), err_msg=name)
        np.testing.assert_array_equal(relative_features(pos, vel, adj),
                                      relative_features(pos, vel, e))
        # the dense form summed a @ v with BLAS: equal up to float64 rounding
        want = _dense_local_action(pos, vel, adj, 1.0)
        np.testing.assert_allclose(local_action(pos, vel, e, 1.0), want, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(local_action(pos, vel, adj, 1.0), want, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("kind", ["mean", "adjacency"])
def test_sparse_gso_equals_the_dense_operator(kind):
    from vgai_agent.models.shift import shift, sparse_shift

    for seed in SEEDS:
        pos, _ = _state(seed)
        for name, e in _graphs(pos).items():
            dense = shift_operator(e.dense(), kind)
            np.testing.assert_array_equal(e.scatter(shift_weights(e, kind), 0.0, float), dense)
            s = sparse_shift(e, kind)
            np.testing.assert_array_equal(s.to_dense().numpy(), dense.astype(np.float32))
            x = torch.randn(len(pos), 18, generator=torch.Generator().manual_seed(seed))
            ref = torch.from_numpy(dense).float() @ x
            torch.testing.assert_close(shift(s, x), ref, rtol=1e-6, atol=1e-6, msg=name)
    empty = EdgeList.empty(5)
    assert not sparse_shift(empty, kind).to_dense().any()
    assert shift(sparse_shift(empty, kind), torch.zeros(5, 0)).shape == (5, 0)


@pytest.mark.parametrize("interference", [None, 2.0])
@pytest.mark.parametrize("half_duplex", [True, False])
def test_collisions_equal_the_dense_matrix_product(interference, half_duplex):
    med = Medium(MediumConfig(enabled=True, slots=5, half_duplex=half_duplex,
                              interference_range_m=interference), 2e6, 9, 0.01)
    for seed in SEEDS:
        pos, _ = _state(seed, 40)
        rng = np.random.default_rng(seed)
        on_air = rng.random(40) < 0.7
        nbytes = rng.integers(8, 64, 40)
        for e in _graphs(pos).values():
            want = _dense_collided(med, pos, 3, seed, on_air, nbytes, e.dense())
            got = med.collided_edges(pos, 3, seed, on_air, nbytes, e)
            np.testing.assert_array_equal(got, e.lookup(want))


def test_path_loss_on_edges_equals_every_pair():
    pl = PathLoss(PathLossConfig(enabled=True, tx_power_dbm=-40.0, max_range_m=2.5), 2e6, 9)
    for seed in SEEDS:
        pos, _ = _state(seed, 40)
        sizes = np.random.default_rng(seed).integers(8, 64, 40)
        in_range, ok = pl.passes(pos, 4, seed, sizes)  # every pair i != j
        for e in _graphs(pos).values():
            r, p = pl.passes_edges(pos, 4, seed, sizes, e)
            np.testing.assert_array_equal(r, e.lookup(in_range))
            np.testing.assert_array_equal(p, e.lookup(ok))
        sh = pl.shadowing(seed, 4, 40)
        np.testing.assert_array_equal(sh, sh.T)


def _dense_step(policy, gso, sent, hidden, step):
    """The batched learned step as it was: dense features, dense GSO @ registers."""
    adj = step.edges.dense()
    obs = torch.from_numpy(_dense_relative_features(step.positions, step.velocities, adj))
    s = torch.from_numpy(shift_operator(adj, gso)).float()
    with torch.no_grad():
        return policy.step(obs, s @ sent, hidden)


@pytest.mark.parametrize("arch", ["dagnn-disk", "grnn-disk"])
@pytest.mark.parametrize("gso", ["mean", "adjacency"])
@pytest.mark.parametrize("comm", ["disk", "knn-none", "knn-union", "knn-mutual"])
def test_learned_batched_step_equals_the_dense_gso_step(arch, gso, comm):
    from vgai_agent.learned import LearnedController, load_checkpoint
    from vgai_world.core.controller import StepInput
    from vgai_world.core.rollout import rollout

    root = Path(__file__).resolve().parents[2] / "checkpoints" / arch
    policy, meta = load_checkpoint(root)
    kw = {} if comm == "disk" else {"comm": "knn", "k_nn": 6,
                                     "knn_symmetry": comm.removeprefix("knn-")}
    cfg = FlockConfig(n=30, steps=20, **kw)
    for seed in (0,):
        traj = rollout(cfg, LearnedController(policy, meta["train"]["arch"], gso, cfg.ts, meta),
                       seed=seed)
        ctrl = LearnedController(policy, meta["train"]["arch"], gso, cfg.ts, meta)
        ctrl.reset(cfg.n)
        sent, hidden = policy.gnn.initial_state(cfg.n)
        worst = 0.0
        for t in range(cfg.steps):
            step = StepInput(t, traj.positions[t], traj.velocities[t], traj.heard[t])
            u = ctrl.act(step)
            u_ref, sent, hidden = _dense_step(policy, gso, sent, hidden, step)
            u_ref = u_ref.double().numpy()
            worst = max(worst, float(np.abs(u - u_ref).max() / (np.abs(u_ref).max() + 1e-9)))
        assert worst < 1e-4, (seed, worst)  # float32 summation order only


def _golden() -> dict:
    return json.loads(DATA.read_text())


def _golden_case(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_dense_costs",
                                                  DATA.parent / "make_dense_costs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod, {c[0]: c for c in mod.cases()}[name]


GOLDEN = sorted(_golden())


@pytest.mark.parametrize("name", GOLDEN)
def test_episodes_reproduce_the_dense_implementation(name, monkeypatch):
    from vgai_train.evaluate import torch_threads
    from vgai_world.core.bus import run_agents
    from vgai_world.core.links.model import LinkModelConfig
    from vgai_world.core.rollout import rollout

    monkeypatch.chdir(Path(__file__).resolve().parents[2])  # checkpoints/ by relative path
    mod, (_, kw, cname, seeds, extra) = _golden_case(name)
    learned = mod.is_learned(cname)
    rows = _golden()[name]
    if learned and mod.cpu_model() != mod.GOLDEN_CPU:
        by_cpu = json.loads((DATA.parent / "dense_costs_by_cpu.json").read_text())
        if mod.cpu_model() not in by_cpu:
            pytest.skip(f"the dense implementation's learned numbers were recorded on "
                        f"{[mod.GOLDEN_CPU, *by_cpu]}, not on this CPU ({mod.cpu_model()!r}), "
                        f"whose float32 kernels round differently: record them with "
                        f"make_dense_costs.py --by-cpu (its docstring)")
        rows = by_cpu[mod.cpu_model()][name]
    kw = dict(kw)
    if "link_model" in kw:
        kw["link_model"] = LinkModelConfig.from_dict(kw["link_model"])
    cfg = FlockConfig(**kw)
    ctrl = mod.controller(cname, cfg, extra)
    # every seed of the cheap controllers; the first seed of a learned one here (a 4 x 1024
    # MLP per step is slow on CI cores). make_dense_costs.py run on this tree compares all.
    for want in rows[:1] if learned else rows:
        seed = want["seed"]
        if extra.get("bus"):
            bus = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], seed=seed)
            tr = bus.trajectory
            hist = np.bincount(bus.links.flat_values, minlength=9)
            hist[0] += cfg.steps * cfg.n * cfg.n - len(bus.links.flat_values)  # NO_LINK
            assert hist.tolist() == want["status_hist"]
            # the golden file predates later counters (lost_in_flight): those must read 0
            assert {k: bus.counters[k] for k in want["counters"]} == want["counters"]
            assert not any(v for k, v in bus.counters.items() if k not in want["counters"])
        else:
            with torch_threads(1):  # the count the file was written with (make_dense_costs.py)
                tr = rollout(cfg, ctrl, seed=seed, budget_bytes=extra.get("budget", 0))
        # measured on the machine that wrote the numbers: centralized and learned bit for
        # bit, local within 3e-16 (cost) and 6e-15 m (positions), its sums' float64 order.
        # Another CPU's float64 gives the same to these margins; its float32 kernels do not
        # (the adjacency-GSO flocks are unstable: 0.03-5 % in cost), hence per-CPU records
        rtol = 1e-6 if learned else 1e-12
        assert tr.cost == pytest.approx(want["cost"], rel=rtol), seed
        np.testing.assert_allclose(tr.positions[-1], want["final_positions"], rtol=0,
                                   atol=1e-6 if learned else 1e-11)
        if not learned:  # the graphs depend on positions only: equal where positions are
            assert tr.heard.total == want["heard"] and tr.graph.total == want["reach"]


# ----------------------------------------------------------------------- files, old and new

def test_trajectory_files_are_edge_series_and_old_dense_files_still_load(tmp_path):
    from vgai_agent.local import LocalController
    from vgai_world.core.rollout import TRAJECTORY_FORMAT, Trajectory, rollout

    cfg = FlockConfig(n=20, steps=12, loss=0.2)
    tr = rollout(cfg, LocalController(cfg.rho), seed=4)
    tr.save(tmp_path / "new.npz", cfg)
    with np.load(tmp_path / "new.npz") as z:
        assert int(z["format"]) == TRAJECTORY_FORMAT == 2
        assert "adj" not in z.files and z["heard_recv"].dtype == np.int32
    back, _ = Trajectory.load(tmp_path / "new.npz")
    assert back.heard == tr.heard and back.graph == tr.graph
    np.testing.assert_array_equal(back.adj, tr.adj)
    # a format-1 file (what every earlier vgai wrote): bit-packed dense matrices, no format key
    z = dict(np.load(tmp_path / "new.npz"))
    old = {k: v for k, v in z.items() if k in ("positions", "velocities", "actions", "meta")}
    old.update(adj=np.packbits(tr.adj, axis=-1), reach=np.packbits(tr.reach, axis=-1))
    np.savez_compressed(tmp_path / "old.npz", **old)
    v1, _ = Trajectory.load(tmp_path / "old.npz")
    assert v1.heard == tr.heard and v1.graph == tr.graph
    np.savez_compressed(tmp_path / "future.npz", **{**z, "format": np.array(3)})
    with pytest.raises(ValueError, match="trajectory format 3"):
        Trajectory.load(tmp_path / "future.npz")


def test_edge_series_layout_is_checked_on_load():
    s = EdgeSeries(4, np.uint8)
    s.append(EdgeList.from_pairs(4, [1, 0, 2], [0, 1, 1]), np.array([1, 2, 3]))
    s.append(EdgeList.empty(4), np.zeros(0, np.uint8))
    a = s.to_arrays("x")
    assert EdgeSeries.from_arrays("x", a, 4) == s
    assert s.dense().shape == (2, 4, 4) and s.dense()[0, 2, 1] == 3
    bad = dict(a, x_recv=a["x_recv"][::-1].copy())
    with pytest.raises(ValueError, match="sorted"):
        EdgeSeries.from_arrays("x", bad, 4)
    with pytest.raises(ValueError, match="outside"):
        EdgeSeries.from_arrays("x", a, 2)
    with pytest.raises(ValueError, match="missing"):
        EdgeSeries.from_arrays("y", a, 4)


def test_links_file_reader_takes_both_formats(tmp_path):
    from vgai_world.runtime.run_files import LINKS_FORMAT, load_links

    status = np.zeros((3, 5, 5), np.uint8)
    status[0, 1, 2], status[2, 4, 0], status[2, 0, 4] = 1, 2, 4
    fallback = np.zeros((3, 5), bool)
    np.savez_compressed(tmp_path / "v1.npz", status=status, fallback=fallback,
                        step_times=np.zeros(3))
    v1 = load_links(tmp_path / "v1.npz")
    np.testing.assert_array_equal(v1["status"], status)
    assert v1["fallback"].shape == (3, 5) and "step_times" in v1.arrays
    series = EdgeSeries.from_dense(status != 0, status)
    np.savez_compressed(tmp_path / "v2.npz", format=np.array(LINKS_FORMAT),
                        **series.to_arrays("status"), fallback=fallback)
    np.testing.assert_array_equal(load_links(tmp_path / "v2.npz").status, status)
    np.savez_compressed(tmp_path / "v9.npz", format=np.array(9), fallback=fallback)
    with pytest.raises(ValueError, match="format 9"):
        load_links(tmp_path / "v9.npz")
