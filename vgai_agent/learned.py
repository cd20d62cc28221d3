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
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vgai_agent.models.policy import STATE_FEATURES, FlockPolicy, FrameHistory, build_policy
from vgai_agent.models.shift import shift, sparse_shift
from vgai_agent.neighbour_state import (
    STATE_LEN,
    dead_reckon,
    encode_state,
    neighbour_states,
    stack_inboxes,
)
from vgai_agent.registry import LEARNED, register
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.constants import U_MAX
from vgai_world.core.controller import AgentObs, Message, StepInput
from vgai_world.core.dynamics import saturate
from vgai_world.core.edges import inbox_edges
from vgai_world.core.expert import relative_features, relative_features_one
from vgai_world.core.graph import link_weight

log = logging.getLogger(__name__)


class LearnedController:
    """Batched form of a learned decentralized controller (uses only adj rows and own obs)."""

    decentralized = True

    def __init__(self, policy: FlockPolicy, arch: str, gso: str = "mean", ts: float = 0.01,
                 meta: dict[str, Any] | None = None, gain: float = 1.0,
                 u_limit: float = U_MAX) -> None:
        self.policy = policy.eval()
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
        else:
            obs = torch.from_numpy(relative_features(step.positions, step.velocities, edges))
        s = sparse_shift(edges, self.gso)
        with torch.no_grad():
            u, self._sent, self._hidden = self.policy.step(obs, shift(s, self._sent),
                                                           self._hidden)
        return u.double().numpy()

    def agent_policy(self, i: int) -> LearnedAgent:
        return LearnedAgent(self.policy, self.gso, self.ts, self.gain, self.u_limit)

    def agent_batch(self, ids: Sequence[int]) -> LearnedBatch | None:
        """Agents ``ids`` in one vectorized call (``AgentBatch``) for the perfect-state
        networks; None for a vision one (its hosts step ``agent_policy`` per agent: a CNN's
        float result depends on its batch's shape, see ``LearnedBatch``)."""
        if self.needs_images:
            return None
        return LearnedBatch(self.policy, ids, self.gso, self.ts, self.gain, self.u_limit)


class LearnedAgent:
    """Per-agent form: own observation + neighbours' t-1 messages -> (u, message)."""

    def __init__(self, policy: FlockPolicy, gso: str = "mean", ts: float = 0.01,
                 gain: float = 1.0, u_limit: float = U_MAX) -> None:
        self.policy, self.gso, self.ts = policy.eval(), gso, ts
        self.gain, self.u_limit = gain, u_limit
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
            x = torch.from_numpy(relative_features_one(obs.position, obs.velocity, r_n, v_n))[None]
        msg_dim = self.policy.gnn.msg_dim
        folded = np.zeros(msg_dim)
        if inbox and msg_dim:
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


class LearnedBatch:
    """``AgentBatch`` of perfect-state ``LearnedAgent`` s: the batched form's core
    (``relative_features``, the sparse GSO fold ``shift(sparse_shift(...))`` and
    ``FlockPolicy.step``) on the graph of the agents' inboxes (``edges.inbox_edges``), with the
    senders' dead-reckoned states and registers at the message nodes; each agent's recurrent
    state is its own row of ``hidden``, read and written only for the agents stepped.

    Row independence, bit for bit: the features and the fold sum one receiver's inbox each;
    the network's linear layers are torch GEMMs, whose rows do not depend on each other for a
    fixed kernel, but MKL's fp32 GEMM takes another kernel below 16 rows (rows then round
    differently, ~1e-7): a step of fewer agents runs on ``MIN_ROWS`` rows padded with zeros.
    That holds on one torch thread, the agent host's setting (``node.pin_torch_threads``);
    with more, MKL may split a small GEMM's sums between threads (tested in
    tests/agent/test_batch.py). Atomic: ``hidden`` is written after the network ran."""

    atomic = True
    MIN_ROWS = 16

    def __init__(self, policy: FlockPolicy, ids: Sequence[int], gso: str = "mean",
                 ts: float = 0.01, gain: float = 1.0, u_limit: float = U_MAX) -> None:
        if policy.vision:
            raise ValueError("LearnedBatch runs perfect-state networks; a vision policy's "
                             "hosts step agent_policy(i) per agent")
        self.policy, self.gso, self.ts = policy.eval(), gso, ts
        self.gain, self.u_limit = gain, u_limit
        self.ids = sorted(ids)
        self._row = {i: k for k, i in enumerate(self.ids)}
        self.reset()

    def reset(self) -> None:
        _, self._hidden = self.policy.gnn.initial_state(len(self.ids))

    def step(self, agents: Sequence[int], obs: Sequence[AgentObs],
             inboxes: Sequence[Sequence[Message]]) -> tuple[np.ndarray, np.ndarray]:
        k, msg_dim = len(agents), self.policy.gnn.msg_dim
        rows_of = torch.tensor([self._row[i] for i in agents], dtype=torch.long)
        counts, rows = stack_inboxes(inboxes, STATE_LEN + msg_dim)
        r_n, v_n = dead_reckon(rows, self.ts, self.gain)
        r = np.array([o.position for o in obs], dtype=np.float64).reshape(k, 2)
        v = np.array([o.velocity for o in obs], dtype=np.float64).reshape(k, 2)
        edges = inbox_edges(counts)
        m = max(k, self.MIN_ROWS)
        x = np.zeros((m, STATE_FEATURES))
        x[:k] = relative_features(np.concatenate([r, r_n]), np.concatenate([v, v_n]),
                                  edges)[:k]
        # the registers as the batched form holds them (float32; exact, they were float32)
        sent = torch.zeros(edges.n, msg_dim)
        sent[k:] = torch.from_numpy(rows[:, STATE_LEN:]).float()
        received = torch.zeros(m, msg_dim)
        received[:k] = shift(sparse_shift(edges, self.gso), sent)[:k]
        hidden = torch.zeros(m, self._hidden.shape[1])
        hidden[:k] = self._hidden[rows_of]
        with torch.no_grad():
            u, regs, new_hidden = self.policy.step(torch.from_numpy(x), received, hidden)
        self._hidden[rows_of] = new_hidden[:k]
        u_applied = saturate(u[:k].double().numpy(), self.u_limit)
        return u_applied, np.concatenate([r, v, u_applied, regs[:k].double().numpy()], axis=1)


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
        known = _train_keys()
        unknown = sorted(set(train) - known) if known else []
        if unknown:
            raise ConfigError(f"{cfg_path}: unknown train keys {unknown}; this vgai knows "
                              f"{sorted(known)} (a newer or edited checkpoint?)")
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


def _train_keys() -> frozenset[str]:
    """Keys a checkpoint's ``train`` section may have (``registry.TRAIN_KEYS``: TrainConfig's
    fields once ``vgai_train.config`` is imported; empty, i.e. not checked, before that)."""
    from vgai_agent.registry import TRAIN_KEYS

    return frozenset(TRAIN_KEYS)


def _model_section(train: dict[str, Any]) -> dict[str, Any]:
    keys = ("cnn", "features", "taps", "mlp", "hidden", "c_taps", "readout")
    # checkpoints written before these options existed had their defaults of the time
    return {**{k: train[k] for k in keys}, "center": train.get("center", False),
            "frames": train.get("frames", 1), "feature_norm": train.get("feature_norm", False)}


def _factory(arch: str):
    def make(cfg: FlockConfig, checkpoint: Path | None = None, **_: Any) -> LearnedController:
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
        return LearnedController(policy, arch, gso, cfg.ts, meta, cfg.u_gain, cfg.u_limit)

    return make


for _arch in LEARNED:
    register(_arch, _factory(_arch))
