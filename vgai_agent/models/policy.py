"""A complete learned flocking policy: front-end (perfect state or CNN) + graph network.

``FlockPolicy.step`` is one control step on any batch of agent rows (the whole team, or one
agent in the distributed runtime); ``forward_seq`` is the batched training form over windows of
consecutive steps. Actions come out in m/s^2 (the network predicts u / ``action_scale``).

A vision policy with ``frames`` > 1 observes, per agent, a stack of its last ``frames`` strips
(newest first); ``FrameHistory`` keeps that stack for a deployed controller (the agent's own
camera memory, nothing is sent), ``stack_window`` builds it from stored episodes for training.
Before the first step the history is the first strip repeated, in both.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from vgai_agent.architectures import architecture, learned_names
from vgai_agent.models.cnn import make_cnn
from vgai_agent.models.gnn import DAGNN, GRNN, GraphPolicy
from vgai_world.core.constants import U_MAX

STATE_FEATURES = 6
"""The perfect-state front-end's input: the 6 relative-state sums of expert.relative_features."""


@cache
def cpu_flags() -> frozenset[str]:
    """This CPU's feature flags, from /proc/cpuinfo (empty where it cannot be read)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    return frozenset(flag for line in text.splitlines() if line.startswith("flags")
                     for flag in line.split(":", 1)[1].split())


def cpu_has_amx() -> bool:
    """Whether this CPU has AMX bf16 tiles (Intel Sapphire Rapids and later)."""
    return "amx_bf16" in cpu_flags()


class StateFrontEnd(nn.Module):
    """Perfect neighbour state: the 6 relative features divided by fixed per-feature scales
    (set from the training data before training, saved with the weights)."""

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("scale", torch.ones(STATE_FEATURES))
        self.out_features = STATE_FEATURES

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return feats.float() / self.scale


class FlockPolicy(nn.Module):
    """front-end -> x_i(t) (F features) -> GNN -> u_i(t)."""

    def __init__(self, frontend: nn.Module, gnn: GraphPolicy, image_ndim: int = 0,
                 action_scale: float = U_MAX, frames: int = 1) -> None:
        super().__init__()
        self.frontend, self.gnn = frontend, gnn
        self.vision = image_ndim > 0
        self.frames = frames if self.vision else 1
        self.strip_ndim = image_ndim
        self.feature_norm: nn.Module | None = None
        """Optional per-agent normalisation of x_i(t) (LayerNorm over the F features)."""
        # dims of one agent's observation: 0 perfect state; 2 gray (H, W); 3 colour (H, W, 3);
        # one more for the frame axis of a stack
        self.image_ndim = image_ndim + (self.frames > 1)
        self.action_scale = float(action_scale)
        self.bf16 = False
        """Run the CNN front-end under CPU bf16 autocast (see set_precision)."""
        self.gnn_bf16 = False
        """Run the graph network's layers under CPU bf16 autocast (``set_gnn_precision``)."""

    def set_precision(self, precision: str) -> None:
        """'fp32' or 'bf16' for the CNN front-end (the GNN always runs in fp32). bf16 runs
        the convolutions under torch.autocast with channels_last weights (AMX / AVX-512 BF16
        CPUs: ~2.4x faster training than fp32 contiguous, and channels_last another ~1.3x);
        the features come back as fp32. On an AVX-512 BF16 CPU without AMX (AMD EPYC, torch
        2.13.0) oneDNN's channels_last weight gradient of a strided 1x1 convolution with few
        input channels corrupts the heap (glibc aborts within a few dozen updates), so
        channels_last residual blocks take their strided shortcuts as stride-1 convolutions
        of the strided pixels (``_ResBlock.sliced_skip``: the same map; BENCHMARKS.md,
        "Learning")."""
        if precision not in ("fp32", "bf16"):
            raise ValueError(f"precision={precision!r}: use fp32 or bf16")
        self.bf16 = self.vision and precision == "bf16"
        if self.vision:
            fmt = torch.channels_last if self.bf16 else torch.contiguous_format
            self.frontend.to(memory_format=fmt)
            for m in self.frontend.modules():
                if hasattr(m, "sliced_skip"):
                    m.sliced_skip = self.bf16

    def set_gnn_precision(self, precision: str) -> None:
        """'fp32' (default, what every checkpoint was trained and evaluated with) or 'bf16':
        the graph network's linear layers under CPU bf16 autocast in ``step``, outputs back in
        fp32. Opt-in for large swarms, where DAGNN's 4 x 1024 MLP is the per-step cost (~4x
        faster on AMX/AVX-512 BF16 CPUs); it changes actions at the bf16 rounding level."""
        if precision not in ("fp32", "bf16"):
            raise ValueError(f"precision={precision!r}: use fp32 or bf16")
        self.gnn_bf16 = precision == "bf16"

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """obs: (..., 6) state features, (..., H, W[, 3]) uint8 strips or, with frames > 1,
        (..., frames, H, W[, 3]) stacks -> (..., F)."""
        if not self.vision:
            return self.frontend(obs)
        lead = obs.shape[: obs.dim() - self.image_ndim]
        img = obs.reshape(-1, *obs.shape[len(lead):])
        if hasattr(self, "image_mean"):  # centred strips, still on the 0..255 scale
            img = img.float() - self.image_mean + 127.5
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            x = self.frontend(img)
        x = x.float()
        if self.feature_norm is not None:
            x = self.feature_norm(x)
        return x.reshape(*lead, -1)

    def step(self, obs: torch.Tensor, received: torch.Tensor, hidden: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step on rows: returns (u m/s^2, sent, hidden)."""
        return self.decide(self.features(obs), received, hidden)

    def decide(self, x: torch.Tensor, received: torch.Tensor, hidden: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The graph network's part of ``step``, from the front-end's features ``x``."""
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.gnn_bf16):
            u, sent, hidden = self.gnn.local_step(x, received, hidden)
        if self.gnn_bf16:
            u, sent, hidden = u.float(), sent.float(), hidden.float()
        return u * self.action_scale, sent, hidden

    def forward_seq(self, obs: torch.Tensor, s: torch.Tensor, tbptt: int | None = None
                    ) -> torch.Tensor:
        """obs (B, T, N, ...), s (B, T, N, N) -> u (B, T, N, 2) in units of action_scale."""
        return self.gnn.forward_seq(self.features(obs), s, tbptt)


class FrameHistory:
    """An agent's (or a team's) last ``frames`` strips: push(x(t)) -> (..., frames, H, W[, 3])
    stack [x(t), x(t-1), ...]; after reset the missing past repeats the first strip.
    ``strip_ndim``: 2 for gray (H, W) strips, 3 for colour (H, W, 3)."""

    def __init__(self, frames: int, strip_ndim: int = 2) -> None:
        self.frames, self.strip_ndim = frames, strip_ndim
        self._stack: np.ndarray | None = None

    def reset(self) -> None:
        self._stack = None

    def push(self, images: np.ndarray) -> np.ndarray:
        if self.frames == 1:
            return images
        axis = images.ndim - self.strip_ndim
        new = np.expand_dims(images, axis)
        if self._stack is None or self._stack.shape[:axis] != images.shape[:axis]:
            self._stack = np.repeat(new, self.frames, axis=axis)
        else:
            older = np.take(self._stack, np.arange(self.frames - 1), axis=axis)
            self._stack = np.concatenate([new, older], axis=axis)
        return self._stack


def stack_window(episode_obs: torch.Tensor, steps: torch.Tensor, frames: int) -> torch.Tensor:
    """Training form of FrameHistory: episode_obs (T, N, H, W[, 3]), steps (W,) ->
    (W, N, frames, H, W[, 3]) with frame f of step t the strip of max(t - f, 0)."""
    if frames == 1:
        return episode_obs[steps]
    idx = (steps[:, None] - torch.arange(frames)[None, :]).clamp_min(0)  # (W, frames)
    return episode_obs[idx].transpose(1, 2)


GNN_BUILDERS: dict[str, Callable[[int, dict[str, Any]], GraphPolicy]] = {
    "dagnn": lambda f, model: DAGNN(f, model["taps"], model["mlp"]),
    "grnn": lambda f, model: GRNN(f, model["hidden"], model["taps"], model["c_taps"],
                                  model["readout"]),
}
"""Graph network kind (``architectures.GNN_KINDS``) -> its builder from F and a model section."""


def build_policy(arch: str, model: dict[str, Any], image_shape: tuple[int, ...] | None = None
                 ) -> FlockPolicy:
    """Build from the ``model`` section of a training config (see vgai_train.config): the
    front-end and graph network of ``arch``'s entry (``vgai_agent.architectures``)."""
    entry = architecture(arch)
    if entry is None:
        names = learned_names()
        raise ValueError(f"unknown arch {arch!r}: use {', '.join(names[:-1])} or {names[-1]}")
    vision = entry.vision
    if vision:
        if image_shape is None:
            raise ValueError(f"{arch} needs the camera image shape")
        frontend: nn.Module = make_cnn(model["cnn"], image_shape, model["features"],
                                       frames=int(model.get("frames", 1)))
        f = model["features"]
    else:
        frontend = StateFrontEnd()
        f = STATE_FEATURES
    gnn = GNN_BUILDERS[entry.gnn](f, model)
    policy = FlockPolicy(frontend, gnn, len(image_shape) if vision and image_shape else 0,
                         frames=int(model.get("frames", 1)))
    if vision and model.get("feature_norm"):
        policy.feature_norm = nn.LayerNorm(f)
    if vision and model.get("center"):
        policy.register_buffer("image_mean", torch.full(tuple(image_shape), 127.5))
    return policy
