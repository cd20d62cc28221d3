"""Visual state estimators CNN_Psi, eq. (5): camera strip (H, 4W[, 3]) uint8 -> F features.

A registry of front-ends (``make_cnn(name, ...)``), one entry each (``register_cnn``: the
module, and whether it is trained or gives fixed features, and how many):

- ``dronet`` (default): DroNet-style, 5 residual blocks (10 3x3 convolutions, 1x1 projections
  on the shortcuts) and 2 fully connected layers; the feature map is average-pooled along the
  vertical axis only, so every horizontal column (bearing around the drone) keeps its own
  features into the FC layers (paper Fig. 3).
- ``vgg``: a plain VGG-style CNN, 8 3x3 convolutions in 4 stages and 3 fully connected layers,
  with the same vertical-only pooling.
- ``detector``: the frozen drone detector and the paper's 9 box features per view
  (``vgai_agent/models/detector.py``; Section VI-F's YOLO-v3 front-end), 36 per frame.

Weights are shared by all agents: the module maps any batch of strips row-wise.

Input: uint8 strips (B, H, W[, 3]), or with ``frames`` > 1 a stack (B, frames, H, W[, 3]) whose
first entry is the current strip and the others the agent's previous ones (newest first). The
stack enters the network as [x(t), x(t) - x(t-1), ...]: a fixed invertible map of the frames
that hands the first convolution the pixels that moved, the only trace of velocity in a camera.

Weights start He-normal (fan-in, ReLU gain), as in DroNet's own code: PyTorch's default conv
init shrinks the signal ~3x per layer, so after 10 convolutions the features of two different
strips differed by ~1e-5 and training drove the CNN to a constant (RESULTS.md).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from vgai_agent.models.detector import BOX_FEATURES, VIEWS, DetectorFrontEnd

DEFAULT_CNN = "dronet"
"""The paper's front-end (``TrainConfig.cnn``'s default), the one the shipped vision
checkpoints have."""


@dataclass(frozen=True)
class FrontEnd:
    """One front-end's registry entry: its module and what training must know of it (the
    training config's checks and the experiment tables' recipes read these, never its name).

    ``build(image_shape, out_features, frames=frames, **kw)`` is the ``nn.Module`` class (or
    factory); calling the entry calls it (without ``make_cnn``'s init)."""

    name: str
    build: Callable[..., nn.Module]
    trainable: bool = True
    """False: fixed features from a frozen pre-trained part (the detector): nothing of it
    learns, so the options that shape a learned CNN (``center``, ``init_cnn``, ``aux_state``)
    do not apply, and no CNN warm start is needed."""
    features_per_frame: int = 0
    """Features it gives per input frame, where that is fixed (F = this x frames; the
    detector's 9 box features x 4 views); 0: any F (``--features``)."""

    def features(self, frames: int) -> int | None:
        """The F it gives for ``frames`` strips per input, None where F is free."""
        return self.features_per_frame * frames if self.features_per_frame else None

    def __call__(self, *args: Any, **kw: Any) -> nn.Module:
        return self.build(*args, **kw)


CNN_REGISTRY: dict[str, FrontEnd] = {}
"""Front-end name (``--cnn``) -> its entry; ``register_cnn`` adds one."""


def register_cnn(name: str, *, trainable: bool = True, features_per_frame: int = 0
                 ) -> Callable[[type], type]:
    """Class decorator: register an ``nn.Module`` taking ``(image_shape, out_features,
    frames=...)`` as front-end ``name`` (``--cnn name``; ``FrontEnd`` for the keywords). A new
    front-end is this one entry: the training config, the model builder and the tables read
    it (tests/agent/test_cnn_registry.py registers a toy one from a module of its own)."""
    if features_per_frame < 0:
        raise ValueError(f"front-end {name!r}: features_per_frame={features_per_frame} < 0")

    def deco(cls: type) -> type:
        CNN_REGISTRY[name] = FrontEnd(name, cls, trainable, features_per_frame)
        return cls

    return deco


def unregister_cnn(name: str) -> None:
    """Remove a front-end (a test's toy one)."""
    CNN_REGISTRY.pop(name, None)


def front_end(name: str) -> FrontEnd:
    """The entry of front-end ``name``; ValueError naming the known ones if there is none."""
    if name not in CNN_REGISTRY:
        raise ValueError(f"unknown CNN {name!r}; known: {sorted(CNN_REGISTRY)}")
    return CNN_REGISTRY[name]


def make_cnn(name: str, image_shape: Sequence[int], out_features: int, frames: int = 1,
             **kw: object) -> nn.Module:
    """Build front-end ``name`` for strips of ``image_shape`` = (H, W) or (H, W, 3), fed
    ``frames`` consecutive strips per agent."""
    entry = front_end(name)
    if frames < 1:
        raise ValueError(f"frames={frames}: a CNN needs at least the current strip")
    net = entry.build(tuple(image_shape), out_features, frames=frames, **kw)
    for m in net.modules():
        if isinstance(m, (nn.Conv2d, nn.Linear)):
            nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    if hasattr(net, "load_pretrained"):  # a frozen pre-trained part (the detector) keeps its own
        net.load_pretrained()
    return net


def _in_channels(image_shape: tuple[int, ...], frames: int) -> int:
    return frames * (1 if len(image_shape) == 2 else image_shape[2])


def to_input(images: torch.Tensor, frames: int = 1) -> torch.Tensor:
    """uint8 (or float on the 0..255 scale) strips (B, H, W[, 3]), or (B, frames, H, W[, 3])
    stacks, -> float (B, C, H, W): [x(t), x(t) - x(t-1), ...] with x in [-0.5, 0.5].

    Under CPU bf16 autocast a uint8 input comes out as bf16 holding exactly the values the
    fp32 form rounds to at the first convolution (``_to_input_bf16``), so training under
    autocast is unchanged and never builds the fp32 stack (400 stacks of 5 x 36 x 256 are
    74 MB of it: ~1/4 of a training update's time went to building and casting it)."""
    if images.dtype == torch.uint8 and _bf16_autocast():
        x = _to_input_bf16(images, frames)
    else:
        x = images.float() / 255.0 - 0.5
        if frames == 1:
            x = x.unsqueeze(1)
        else:
            x = torch.cat([x[:, :1], x[:, :1] - x[:, 1:]], dim=1)
    if x.dim() == 5:  # colour: (B, frames, H, W, 3) -> (B, frames * 3, H, W)
        x = x.permute(0, 1, 4, 2, 3).flatten(1, 2)
    return x


def _bf16_autocast() -> bool:
    return torch.is_autocast_enabled("cpu") and \
        torch.get_autocast_dtype("cpu") == torch.bfloat16


def _to_input_bf16(images: torch.Tensor, frames: int) -> torch.Tensor:
    """``to_input(images, frames).to(bfloat16)``, bit for bit, from uint8 without an fp32
    stack: the current strip as bf16(x / 255 - 0.5) (fp32, one channel), the differences as
    bf16(a - b) / 255 (a - b in [-255, 255] is exact in bf16, and bf16 division rounds the
    fp32 quotient once: equal to rounding the fp32 form's difference for all 65,536 pairs,
    tested)."""
    if frames == 1:
        return (images.float() / 255.0 - 0.5).to(torch.bfloat16).unsqueeze(1)
    cur = images[:, :1]
    first = (cur.float() / 255.0 - 0.5).to(torch.bfloat16)
    diffs = (cur.to(torch.int16) - images[:, 1:].to(torch.int16)).to(torch.bfloat16) / 255
    return torch.cat([first, diffs], dim=1)


class _ResBlock(nn.Module):
    """Pre-activation residual block: ReLU-conv3x3-ReLU-conv3x3 plus a 1x1 projected shortcut
    (DroNet style, no batch norm, so a batch of one agent gives the same numbers)."""

    def __init__(self, cin: int, cout: int, stride: tuple[int, int]) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=stride, padding=1)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.skip = nn.Conv2d(cin, cout, 1, stride=stride) if (cin != cout or stride != (1, 1)) \
            else nn.Identity()
        self.act = nn.ReLU()
        self.sliced_skip = False
        """Take a strided 1x1 shortcut as a stride-1 one on the strided pixels (the same map):
        set for channels_last training (``FlockPolicy.set_precision``), where oneDNN's
        weight gradient of a strided 1x1 convolution with few input channels (5 or 8 on
        36 x 256) corrupts the heap on AVX-512 CPUs without AMX (torch 2.13.0)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv2(self.act(self.conv1(self.act(x))))
        skip = self.skip
        if self.sliced_skip and isinstance(skip, nn.Conv2d) and skip.stride != (1, 1):
            sh, sw = skip.stride
            return y + nn.functional.conv2d(x[:, :, ::sh, ::sw], skip.weight, skip.bias)
        return y + skip(x)


class _VerticalPoolHead(nn.Module):
    """Average over the image rows only, then fully connected layers."""

    def __init__(self, in_dim: int, widths: Sequence[int], out_features: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        d = in_dim
        for w in widths:
            layers += [nn.Linear(d, w), nn.ReLU()]
            d = w
        layers.append(nn.Linear(d, out_features))
        self.fc = nn.Sequential(*layers)

    def forward(self, fmap: torch.Tensor) -> torch.Tensor:
        return self.fc(fmap.mean(dim=2).flatten(1))


def _feature_dim(body: nn.Module, image_shape: tuple[int, ...], frames: int) -> int:
    with torch.no_grad():
        y = body(torch.zeros(1, _in_channels(image_shape, frames), image_shape[0],
                             image_shape[1]))
    return int(y.shape[1] * y.shape[3])


@register_cnn("dronet")
class DroNet(nn.Module):
    """5 residual blocks (10 convs) + 2 FC; ``strides`` per block as (vertical, horizontal)."""

    def __init__(self, image_shape: tuple[int, ...], out_features: int = 24,
                 channels: Sequence[int] = (16, 16, 32, 32, 64),
                 strides: Sequence[Sequence[int]] = ((2, 2), (2, 2), (2, 2), (2, 1), (2, 1)),
                 fc_width: int = 128, frames: int = 1) -> None:
        super().__init__()
        if len(channels) != 5 or len(strides) != 5:
            raise ValueError("DroNet has exactly 5 residual blocks: give 5 channels and strides")
        self.frames = frames
        cin = _in_channels(image_shape, frames)
        blocks = []
        for c, s in zip(channels, strides, strict=True):
            blocks.append(_ResBlock(cin, c, (int(s[0]), int(s[1]))))
            cin = c
        self.body = nn.Sequential(*blocks, nn.ReLU())
        self.head = _VerticalPoolHead(_feature_dim(self.body, image_shape, frames), [fc_width],
                                      out_features)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(to_input(images, self.frames)))


@register_cnn("vgg")
class VGGNet(nn.Module):
    """8 plain 3x3 convs in 4 stages (2x2 max-pool after each) + 3 FC."""

    def __init__(self, image_shape: tuple[int, ...], out_features: int = 24,
                 channels: Sequence[int] = (16, 32, 32, 64), fc_widths: Sequence[int] = (128, 64),
                 frames: int = 1) -> None:
        super().__init__()
        if len(channels) != 4 or len(fc_widths) != 2:
            raise ValueError("VGG front-end: 4 stages of 2 convs and 2 hidden FC widths")
        self.frames = frames
        cin = _in_channels(image_shape, frames)
        layers: list[nn.Module] = []
        for c in channels:
            layers += [nn.Conv2d(cin, c, 3, padding=1), nn.ReLU(),
                       nn.Conv2d(c, c, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2, ceil_mode=True)]
            cin = c
        self.body = nn.Sequential(*layers)
        self.head = _VerticalPoolHead(_feature_dim(self.body, image_shape, frames), fc_widths,
                                      out_features)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(to_input(images, self.frames)))


register_cnn("detector", trainable=False,
             features_per_frame=BOX_FEATURES * VIEWS)(DetectorFrontEnd)  # defined in its module
