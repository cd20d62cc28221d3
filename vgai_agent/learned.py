"""Learned controllers (DAGNN, GRNN, VGAI) behind the controller interface of the core.

``make_controller("vis-grnn", cfg, checkpoint=DIR)`` loads ``DIR/model.pt`` and
``DIR/config.json`` written by ``vgai train``. The batched ``act`` folds the team's messages
with S(t) as a sparse CSR matrix (``models.shift.sparse_shift`` of the delivered ``EdgeList``,
O(E), no (N, N) array); ``agent_policy(i)`` is the same network run by one agent
over real messages:

- perfect-state (dagnn, grnn) payload, float64: [r, v, u_applied (6, for exact dead
  reckoning, vgai_agent.neighbour_state), GNN registers (msg_dim)];
- vision (vis-dagnn, vis-grnn) payload, float32: [GNN registers (msg_dim)].

The receiver folds the register part with s_ij = link_weight(gso, |inbox|) (eq. 6).

Two options against lying neighbours (issue 32; both off by default, every shipped number
unchanged): ``trim`` > 0 replaces every sum over neighbours (the perfect-state features and the
register fold) by a coordinate-wise trimmed sum (``vgai_agent.aggregation``), and ``bounds``
clips each received message's registers into a ``RegisterBounds`` range before the fold
(``vgai_agent.register_bounds``). All three forms apply them alike.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vgai_agent.aggregation import relative_terms, trimmed_sum
from vgai_agent.models.policy import STATE_FEATURES, FlockPolicy, FrameHistory, build_policy
from vgai_agent.models.shift import shift, sparse_shift
from vgai_agent.neighbour_state import (
    STATE_LEN,
    dead_reckon,
    encode_state,
    neighbour_states,
    stack_inboxes,
)
from vgai_agent.register_bounds import RegisterBounds, load_bounds
from vgai_agent.train_keys import TRAIN_KEYS
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.constants import U_MAX
from vgai_world.core.controller import AgentObs, Message, StepInput
from vgai_world.core.cpus import worker_threads
from vgai_world.core.dynamics import saturate
from vgai_world.core.edges import inbox_edges
from vgai_world.core.expert import relative_features, relative_features_one
from vgai_world.core.graph import link_weight
from vgai_world.core.timing import PhaseTimes

log = logging.getLogger(__name__)


class LearnedController:
    """Batched form of a learned decentralized controller (uses only adj rows and own obs)."""

    decentralized = True

    def __init__(self, policy: FlockPolicy, arch: str, gso: str = "mean", ts: float = 0.01,
                 meta: dict[str, Any] | None = None, gain: float = 1.0,
                 u_limit: float = U_MAX, trim: int = 0,
                 bounds: RegisterBounds | None = None) -> None:
        self.policy = policy.eval()
        self.trim, self.bounds = _robust_options(trim, bounds, policy.gnn.msg_dim)
        self.name, self.arch, self.gso, self.ts = arch, arch, gso, ts
        self.gain, self.u_limit = gain, u_limit
        """The plant's factor on u and the command saturation (``FlockConfig.u_gain`` /
        ``u_limit``): the per-agent form saturates and dead-reckons as the world does."""
        self.needs_images = policy.vision
        self.meta = meta or {}
        self.render_config: dict[str, Any] | None = self.meta.get("render")
        """RenderConfig fields the policy was trained with (vision only): eval must render
        the same camera strips (size, gray) for the checkpoint to make sense."""
        self._sent = self._hidden = None
        self._frames = FrameHistory(policy.frames, policy.strip_ndim)
        msg_dim = policy.gnn.msg_dim
        self.payload_nbytes = msg_dim * 4 if policy.vision else (STATE_LEN + msg_dim) * 8
        """Bytes of one agent's outbox (``LearnedAgent.step``; see the module docstring)."""
        self.phases = PhaseTimes()
        """Wall time of ``act`` in the front-end (``cnn`` or ``features``) and the ``gnn``."""
        self.cnn_threads = worker_threads("VGAI_CNN_THREADS")
        """Threads the batched form's CNN runs its row chunks on (``_features``)."""
        self._pool: ThreadPoolExecutor | None = None

    def reset(self, n: int) -> None:
        self._sent, self._hidden = self.policy.gnn.initial_state(n)
        self._frames.reset()

    def act(self, step: StepInput) -> np.ndarray:
        if self._sent is None or self._sent.shape[0] != len(step.positions):
            self.reset(len(step.positions))
        edges = step.edges
        if self.needs_images:
            if step.images is None:
                raise ValueError(f"{self.name} needs camera images in StepInput.images")
            obs = torch.from_numpy(np.ascontiguousarray(self._frames.push(step.images)))
        elif self.trim:
            i, j = edges.recv, edges.send
            terms = relative_terms(step.positions[i] - step.positions[j],
                                   step.velocities[i] - step.velocities[j])
            obs = torch.from_numpy(trimmed_sum(terms, edges.indptr, self.trim))
        else:
            obs = torch.from_numpy(relative_features(step.positions, step.velocities, edges))
        n = len(step.positions)
        if self.trim or self.bounds is not None:
            fold = _robust_fold(self._sent.double().numpy()[edges.send], edges.indptr,
                                self.gso, self.trim, self.bounds)
        else:
            fold = shift(sparse_shift(edges, self.gso), self._sent)
        x, received, hidden = _padded(obs, fold, self._hidden)
        t0 = time.perf_counter()
        with torch.no_grad():
            feats = self._features(x)
            t1 = time.perf_counter()
            u, sent, hidden = self.policy.decide(feats, received, hidden)
        self.phases.add("cnn" if self.needs_images else "features", t1 - t0)
        self.phases.add("gnn", time.perf_counter() - t1)
        self._sent, self._hidden = sent[:n], hidden[:n]
        return u[:n].double().numpy()

    def _features(self, x: torch.Tensor) -> torch.Tensor:
        """``policy.features`` of the team's rows, a vision CNN's in contiguous chunks of at
        least ``MIN_ROWS`` rows on ``cnn_threads`` threads when torch runs on one thread (the
        in-process drivers' setting): each chunk's rows are the bits one call over all the
        rows gives (``MIN_ROWS``), so the thread count changes no result (tested)."""
        chunks = min(self.cnn_threads, len(x) // MIN_ROWS) if self.needs_images else 1
        if chunks <= 1 or torch.get_num_threads() != 1:
            return self.policy.features(x)
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.cnn_threads, thread_name_prefix="vgai-cnn")
        cuts = np.linspace(0, len(x), chunks + 1).round().astype(int)
        parts = [self._pool.submit(_features_no_grad, self.policy, x[a:b])
                 for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        return torch.cat([p.result() for p in parts])

    def agent_policy(self, i: int) -> LearnedAgent:
        return LearnedAgent(self.policy, self.gso, self.ts, self.gain, self.u_limit,
                            self.trim, self.bounds)

    def agent_batch(self, ids: Sequence[int]) -> LearnedBatch:
        """Agents ``ids`` in one vectorized call (``AgentBatch``): one network pass (the CNN
        too, for a vision policy) over all of a host's agents per step."""
        return LearnedBatch(self.policy, ids, self.gso, self.ts, self.gain, self.u_limit,
                            self.trim, self.bounds)


class LearnedAgent:
    """Per-agent form: own observation + neighbours' t-1 messages -> (u, message)."""

    def __init__(self, policy: FlockPolicy, gso: str = "mean", ts: float = 0.01,
                 gain: float = 1.0, u_limit: float = U_MAX, trim: int = 0,
                 bounds: RegisterBounds | None = None) -> None:
        self.policy, self.gso, self.ts = policy.eval(), gso, ts
        self.gain, self.u_limit = gain, u_limit
        self.trim, self.bounds = _robust_options(trim, bounds, policy.gnn.msg_dim)
        self.vision = policy.vision
        self._frames = FrameHistory(policy.frames, policy.strip_ndim)
        self.reset()

    def reset(self) -> None:
        _, self._hidden = self.policy.gnn.initial_state(1)
        self._frames.reset()

    def step(self, obs: AgentObs, inbox: list[Message]) -> tuple[np.ndarray, np.ndarray]:
        off = 0 if self.vision else STATE_LEN
        if self.vision:
            if obs.image is None:
                raise ValueError("vision controller: AgentObs.image is missing")
            x = torch.from_numpy(np.ascontiguousarray(self._frames.push(obs.image[None])))
        else:
            r_n, v_n = neighbour_states(inbox, self.ts, self.gain)
            if self.trim:
                terms = relative_terms(obs.position - r_n, obs.velocity - v_n)
                x = torch.from_numpy(trimmed_sum(terms, np.array([0, len(terms)]), self.trim))
            else:
                x = torch.from_numpy(
                    relative_features_one(obs.position, obs.velocity, r_n, v_n))[None]
        msg_dim = self.policy.gnn.msg_dim
        folded = np.zeros(msg_dim)
        if inbox and msg_dim and (self.trim or self.bounds is not None):
            regs = np.stack([np.asarray(m.payload[off:off + msg_dim], dtype=np.float64)
                             for m in inbox])
            folded = _robust_fold(regs, np.array([0, len(regs)]), self.gso, self.trim,
                                  self.bounds)[0].numpy().astype(np.float64)
        elif inbox and msg_dim:
            w = link_weight(self.gso, len(inbox))
            folded = w * np.sum([np.asarray(m.payload[off:off + msg_dim], dtype=np.float64)
                                 for m in inbox], axis=0)
        received = torch.from_numpy(folded).float()[None]
        with torch.no_grad():
            u, sent, self._hidden = self.policy.step(x, received, self._hidden)
        u_applied = saturate(u[0].double().numpy(), self.u_limit)
        regs = sent[0].numpy()
        if self.vision:
            return u_applied, regs.astype(np.float32)
        return u_applied, np.concatenate([encode_state(obs.position, obs.velocity, u_applied),
                                          regs.astype(np.float64)])


MIN_ROWS = 16
"""Fewest rows a batched network call runs on (zero rows padded below it). A row's float result
does not depend on the other rows of its call once the call is this tall: MKL's fp32 GEMM takes
another kernel below 16 rows, and oneDNN's convolutions another below 4 (rows then round
differently, ~1e-7). So the whole team in-process, a host's block and a single agent stepped in
a batch all give the same bits (one torch thread: tests/agent/test_batch.py)."""


def _features_no_grad(policy: FlockPolicy, x: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():  # grad mode is per thread: a pool thread starts with it on
        return policy.features(x)


def _robust_options(trim: int, bounds: RegisterBounds | None, msg_dim: int
                    ) -> tuple[int, RegisterBounds | None]:
    if not isinstance(trim, int) or trim < 0:
        raise ConfigError(f"trim={trim!r}: give 0 (the plain sum over neighbours) or how many "
                          f"extreme neighbour terms to drop at each end, e.g. 1")
    if bounds is not None and len(bounds.lo) != msg_dim:
        raise ConfigError(f"register bounds of {len(bounds.lo)} registers for a network that "
                          f"sends {msg_dim}; calibrate them on this checkpoint")
    return trim, bounds


def _indptr(counts: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)


def _robust_fold(regs: np.ndarray, indptr: np.ndarray, gso: str, trim: int,
                 bounds: RegisterBounds | None) -> torch.Tensor:
    """(K, D) float32 eq. (6) of the senders' registers ``regs`` (E, D), receiver k's in rows
    ``indptr[k]:indptr[k + 1]``: each message clipped into ``bounds``, then the trimmed sum
    times s_ij = ``link_weight(gso, |N_k|)`` (the plain sum for ``trim`` 0)."""
    if bounds is not None:
        regs = bounds.clip(regs)
    counts = np.diff(indptr)
    w = np.array([link_weight(gso, int(c)) for c in counts])
    return torch.from_numpy(trimmed_sum(regs, indptr, trim) * w[:, None]).float()


def _padded(obs: torch.Tensor, received: torch.Tensor, hidden: torch.Tensor
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The three row inputs of ``FlockPolicy.step`` with zero rows added up to ``MIN_ROWS``."""
    k = obs.shape[0]
    if k >= MIN_ROWS:
        return obs, received, hidden
    pad = MIN_ROWS - k

    def grow(x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, x.new_zeros((pad, *x.shape[1:]))])

    return grow(obs), grow(received), grow(hidden)


class LearnedBatch:
    """``AgentBatch`` of ``LearnedAgent`` s: the batched form's core (the front-end, the
    sparse GSO fold ``shift(sparse_shift(...))`` and ``FlockPolicy.step``) on the graph of the
    agents' inboxes (``edges.inbox_edges``), with the senders' registers (and, for the
    perfect-state networks, their dead-reckoned states) at the message nodes; each agent's
    recurrent state and, for a vision policy, its camera memory (the last ``frames`` strips)
    are its own rows, read and written only for the agents stepped.

    Row independence, bit for bit: the features and the fold sum one receiver's inbox each;
    the CNN and the linear layers are oneDNN / MKL kernels whose rows do not depend on each
    other for a fixed kernel, and every call runs on at least ``MIN_ROWS`` rows, so the kernel
    is the one the in-process team uses. That holds on one torch thread, the agent host's
    setting (``node.pin_torch_threads``); with more, a kernel may split a small call's sums
    between threads (tested in tests/agent/test_batch.py). For a vision policy a host's
    batch thus computes exactly what the in-process batched rollout does (``vgai swarm
    --check``). Atomic: ``hidden`` and the camera memory are written after the network ran."""

    atomic = True

    def __init__(self, policy: FlockPolicy, ids: Sequence[int], gso: str = "mean",
                 ts: float = 0.01, gain: float = 1.0, u_limit: float = U_MAX, trim: int = 0,
                 bounds: RegisterBounds | None = None) -> None:
        self.policy, self.gso, self.ts = policy.eval(), gso, ts
        self.gain, self.u_limit = gain, u_limit
        self.trim, self.bounds = _robust_options(trim, bounds, policy.gnn.msg_dim)
        self.vision = policy.vision
        self.ids = sorted(ids)
        self._row = {i: k for k, i in enumerate(self.ids)}
        self.phases = PhaseTimes()
        """Wall time per phase of ``step``: inputs (inboxes, camera memory, fold), the CNN
        (or the perfect-state features), the GNN, outputs."""
        self.reset()

    def reset(self) -> None:
        _, self._hidden = self.policy.gnn.initial_state(len(self.ids))
        self._stacks: np.ndarray | None = None
        """Vision: (len(ids), frames, H, W[, 3]) uint8, each row's newest strips first."""
        self._started = np.zeros(len(self.ids), bool)

    def step(self, agents: Sequence[int], obs: Sequence[AgentObs],
             inboxes: Sequence[Sequence[Message]]) -> tuple[np.ndarray, np.ndarray]:
        k, msg_dim = len(agents), self.policy.gnn.msg_dim
        t0 = time.perf_counter()
        rows = np.array([self._row[i] for i in agents], dtype=np.int64)
        width = msg_dim if self.vision else STATE_LEN + msg_dim
        counts, payload = stack_inboxes(inboxes, width)
        edges = inbox_edges(counts)
        if self.vision:
            stacks = self._stacked(rows, obs)
            x = torch.from_numpy(stacks)
            regs_in = payload
        else:
            r_n, v_n = dead_reckon(payload, self.ts, self.gain)
            r = np.array([o.position for o in obs], dtype=np.float64).reshape(k, 2)
            v = np.array([o.velocity for o in obs], dtype=np.float64).reshape(k, 2)
            if self.trim:
                own = np.repeat(np.arange(k), counts)
                terms = relative_terms(r[own] - r_n, v[own] - v_n)
                x = torch.from_numpy(trimmed_sum(terms, _indptr(counts), self.trim))
            else:
                x = torch.from_numpy(relative_features(np.concatenate([r, r_n]),
                                                       np.concatenate([v, v_n]), edges)[:k])
            regs_in = payload[:, STATE_LEN:]
        if self.trim or self.bounds is not None:
            # as the batched form holds them: float32 (exact, they were float32)
            regs = regs_in.astype(np.float32).astype(np.float64)
            received = _robust_fold(regs, _indptr(counts), self.gso, self.trim, self.bounds)
        else:
            # the registers as the batched form holds them (float32; exact, they were float32)
            sent = torch.zeros(edges.n, msg_dim)
            sent[k:] = torch.from_numpy(regs_in).float()
            received = shift(sparse_shift(edges, self.gso), sent)[:k]
        x, received, hidden = _padded(x, received, self._hidden[torch.from_numpy(rows)])
        t1 = time.perf_counter()
        with torch.no_grad():
            feats = self.policy.features(x)
            t2 = time.perf_counter()
            u, regs, new_hidden = self.policy.decide(feats, received, hidden)
        t3 = time.perf_counter()
        self._hidden[torch.from_numpy(rows)] = new_hidden[:k]
        u_applied = saturate(u[:k].double().numpy(), self.u_limit)
        if self.vision:
            if self.policy.frames > 1:
                if self._stacks is None:
                    self._stacks = np.zeros((len(self.ids), *stacks.shape[1:]), np.uint8)
                self._stacks[rows] = stacks
            self._started[rows] = True
            out = regs[:k].numpy().astype(np.float32)
        else:
            out = np.concatenate([r, v, u_applied, regs[:k].double().numpy()], axis=1)
        add = self.phases.add
        add("inputs", t1 - t0)
        add("cnn" if self.vision else "features", t2 - t1)
        add("gnn", t3 - t2)
        add("outputs", time.perf_counter() - t3)
        return u_applied, out

    def warm_up(self, image_shape: Sequence[int] | None = None) -> None:
        """One network pass over zero inputs of every row, outside any run: the first call
        of a oneDNN kernel for a shape builds it (~10x a step). Changes no state."""
        k = max(len(self.ids), MIN_ROWS)
        if self.vision:
            if image_shape is None:
                raise ValueError("a vision batch warms up on its strips' shape")
            frames = () if self.policy.frames == 1 else (self.policy.frames,)
            x = torch.zeros((k, *frames, *image_shape), dtype=torch.uint8)
        else:
            x = torch.zeros((k, STATE_FEATURES), dtype=torch.float64)
        _, hidden = self.policy.gnn.initial_state(k)
        with torch.no_grad():
            self.policy.step(x, torch.zeros(k, self.policy.gnn.msg_dim), hidden)

    def _stacked(self, rows: np.ndarray, obs: Sequence[AgentObs]) -> np.ndarray:
        """The agents' frame stacks after this step's strips (``FrameHistory.push`` row by
        row), not yet stored: (k, frames, H, W[, 3]), or the strips themselves (frames 1)."""
        if any(o.image is None for o in obs):
            raise ValueError("vision controller: AgentObs.image is missing")
        strips = np.stack([np.asarray(o.image) for o in obs])
        frames = self.policy.frames
        if frames == 1:
            return strips
        if self._stacks is not None and self._stacks.shape[2:] != strips.shape[1:]:
            raise ValueError(f"camera strips of shape {strips.shape[1:]}, where this batch's "
                             f"agents had {self._stacks.shape[2:]}")
        old = (np.zeros((len(rows), frames, *strips.shape[1:]), np.uint8)
               if self._stacks is None else self._stacks[rows])
        fresh = ~self._started[rows]
        old[fresh] = strips[fresh][:, None]  # before the first step: the first strip repeated
        return np.concatenate([strips[:, None], old[:, :frames - 1]], axis=1)


def load_checkpoint(checkpoint: Path) -> tuple[FlockPolicy, dict[str, Any]]:
    """(policy in eval mode, the run's config.json) from a ``vgai train`` output directory."""
    checkpoint = Path(checkpoint)
    cfg_path, weights = checkpoint / "config.json", checkpoint / "model.pt"
    if not cfg_path.is_file() or not weights.is_file():
        raise ConfigError(f"{checkpoint}: not a finished vgai train directory (needs config.json "
                          f"and model.pt; an interrupted run resumes with the same vgai train)")
    # Every failure below is a ConfigError (one line, exit 2), never a traceback, and never a
    # retry with weights_only=False: that would execute whatever pickle the file holds.
    try:
        meta = json.loads(cfg_path.read_text())
        train = meta["train"]
        shape = tuple(meta["image_shape"]) if meta.get("image_shape") else None
        section = _model_section(train)
        unknown = sorted(set(train) - TRAIN_KEYS)
        if unknown:
            raise ConfigError(f"{cfg_path}: unknown train keys {unknown}; this vgai knows "
                              f"{sorted(TRAIN_KEYS)} (a newer or edited checkpoint?)")
        policy = build_policy(train["arch"], section, shape)
    except ConfigError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"{cfg_path}: not a valid vgai train config ({type(e).__name__}: "
                          f"{e}); re-run vgai train or restore the file") from None
    try:
        state = torch.load(weights, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types for a damaged file
        first = str(e).strip().splitlines()[0][:160] if str(e).strip() else type(e).__name__
        raise ConfigError(f"{weights}: not a readable weights file ({first}); it is truncated, "
                          f"empty or not a vgai checkpoint: re-run vgai train") from None
    try:
        policy.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as e:
        first = str(e).strip().splitlines()[0][:160]
        raise ConfigError(f"{weights}: weights of another architecture than {cfg_path} "
                          f"describes ({first}); keep model.pt and config.json of one run "
                          f"together") from None
    return policy.eval(), meta


def _model_section(train: dict[str, Any]) -> dict[str, Any]:
    keys = ("cnn", "features", "taps", "mlp", "hidden", "c_taps", "readout")
    # checkpoints written before these options existed had their defaults of the time
    return {**{k: train[k] for k in keys}, "center": train.get("center", False),
            "frames": train.get("frames", 1), "feature_norm": train.get("feature_norm", False)}


def learned_controller(arch: str, cfg: FlockConfig, checkpoint: Path | None = None,
                       trim: int = 0, clip_registers: bool = False, **_: Any
                       ) -> LearnedController:
    """The learned controller ``arch`` from ``checkpoint`` (a ``vgai train`` directory), run
    in ``cfg`` (what the registry's factory of a learned architecture builds). ``trim``: the
    trimmed neighbour aggregation (0: off); ``clip_registers``: clip received registers into
    the checkpoint's ``register_bounds.json``, else the architecture's bounds."""
    policy, meta = load_checkpoint(Path(checkpoint))
    trained = meta["train"]["arch"]
    if trained != arch:
        raise ConfigError(f"checkpoint {checkpoint} holds a {trained!r} controller; "
                          f"use --controller {trained}")
    from vgai_agent.zoo import trained_differently

    diffs = trained_differently(meta, cfg.to_dict())
    if diffs:
        log.warning("%s was trained under a different config (%s); evaluating it here "
                    "measures generalization", checkpoint, "; ".join(diffs))
    gso = meta["flock"]["gso"]
    if gso != cfg.gso:
        log.warning("%s was trained with gso=%s; using it (eval config says %s)",
                    checkpoint, gso, cfg.gso)
    bounds = load_bounds(checkpoint, policy.gnn, gso) if clip_registers else None
    return LearnedController(policy, arch, gso, cfg.ts, meta, cfg.u_gain, cfg.u_limit, trim,
                             bounds)
