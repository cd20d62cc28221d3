"""A complete learned flocking policy: front-end (perfect state or CNN) + graph network.

``FlockPolicy.step`` is one control step on any batch of agent rows (the whole team, or one
agent in the distributed runtime); ``forward_seq`` is the batched training form over windows of
consecutive steps. Actions come out in m/s^2 (the network predicts u / ``action_scale``).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from vgai_agent.models.cnn import make_cnn
from vgai_agent.models.gnn import DAGNN, GRNN, GraphPolicy
from vgai_world.constants import U_MAX

STATE_FEATURES = 6
"""The perfect-state front-end's input: the 6 relative-state sums of expert.relative_features."""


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
                 action_scale: float = U_MAX) -> None:
        super().__init__()
        self.frontend, self.gnn = frontend, gnn
        self.image_ndim = image_ndim  # 0: perfect state; 2: gray (H, W); 3: colour (H, W, 3)
        self.vision = image_ndim > 0
        self.action_scale = float(action_scale)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """obs: (..., 6) state features or (..., H, W[, 3]) uint8 strips -> (..., F)."""
        if not self.vision:
            return self.frontend(obs)
        lead = obs.shape[: obs.dim() - self.image_ndim]
        img = obs.reshape(-1, *obs.shape[len(lead):])
        if hasattr(self, "image_mean"):  # centred strips, still on the 0..255 scale
            img = img.float() - self.image_mean + 127.5
        return self.frontend(img).reshape(*lead, -1)

    def step(self, obs: torch.Tensor, received: torch.Tensor, hidden: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step on rows: returns (u m/s^2, sent, hidden)."""
        u, sent, hidden = self.gnn.local_step(self.features(obs), received, hidden)
        return u * self.action_scale, sent, hidden

    def forward_seq(self, obs: torch.Tensor, s: torch.Tensor, tbptt: int | None = None
                    ) -> torch.Tensor:
        """obs (B, T, N, ...), s (B, T, N, N) -> u (B, T, N, 2) in units of action_scale."""
        return self.gnn.forward_seq(self.features(obs), s, tbptt)


def build_policy(arch: str, model: dict[str, Any], image_shape: tuple[int, ...] | None = None
                 ) -> FlockPolicy:
    """Build from the ``model`` section of a training config (see vgai_train.config)."""
    vision = arch.startswith("vis-")
    if vision:
        if image_shape is None:
            raise ValueError(f"{arch} needs the camera image shape")
        frontend: nn.Module = make_cnn(model["cnn"], image_shape, model["features"])
        f = model["features"]
    else:
        frontend = StateFrontEnd()
        f = STATE_FEATURES
    kind = arch.removeprefix("vis-")
    if kind == "dagnn":
        gnn: GraphPolicy = DAGNN(f, model["taps"], model["mlp"])
    elif kind == "grnn":
        gnn = GRNN(f, model["hidden"], model["taps"], model["c_taps"], model["readout"])
    else:
        raise ValueError(f"unknown arch {arch!r}: use dagnn, grnn, vis-dagnn or vis-grnn")
    policy = FlockPolicy(frontend, gnn, len(image_shape) if vision and image_shape else 0)
    if vision and model.get("center"):
        policy.register_buffer("image_mean", torch.full(tuple(image_shape), 127.5))
    return policy
