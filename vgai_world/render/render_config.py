"""RenderConfig: how the drones' cameras are rendered (resolution, environment, gray,
test-time degradation). Kept apart from the renderer so that configs load without GL."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from vgai_world.core.config import ConfigError, check_field_types
from vgai_world.render.scene import ENVIRONMENTS

PRESETS = {"default": (72, 128), "paper": (144, 256), "tiny": (36, 64)}
"""(height, width) of one camera image. 'paper' is the paper's 144 x 256; 'default' is the CPU
default (BENCHMARKS.md, Rendering: ~2x the paper preset's throughput; a 0.33 m drone at the
1.5 m link radius is still ~14 px wide); 'tiny' is for tests."""


@dataclass
class RenderConfig:
    """How the drones' cameras are rendered; one camera image is height x width."""

    width: int = PRESETS["default"][1]
    """Width of one camera image in pixels (paper: 256). The strip of four is 4 x width."""
    height: int = PRESETS["default"][0]
    """Height of one camera image in pixels (paper: 144)."""
    env: str = "plain"
    """Environment: 'plain' (sky and ground) or 'mountain' (heightfield valley)."""
    gray: bool = True
    """Grayscale (H, 4W) images instead of RGB (H, 4W, 3): all drones look alike, so colour
    carries nothing the CNN needs, and it is a third of the storage."""
    degrade: str = "none"
    """Test-time degradation applied to every image: 'none', 'noise' (N(0, 100)) or 'blur'
    (5 x 5 box); see vgai_world/render/degrade.py. Never use it for training data."""
    degrade_seed: int = 0
    """Seed of the degradation noise stream (only for degrade='noise')."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError with an actionable message for the first bad value."""
        check_field_types(self, "render.")
        for name in ("width", "height"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 8 <= v <= 4096:
                raise ConfigError(f"{name}={v!r}: image sizes are integers in [8, 4096] pixels; "
                                  f"presets: {PRESETS}")
        if self.env not in ENVIRONMENTS:
            raise ConfigError(f"env={self.env!r}: unknown environment; use one of {ENVIRONMENTS}")
        from vgai_world.render.degrade import DEGRADATIONS

        if self.degrade not in DEGRADATIONS:
            raise ConfigError(f"degrade={self.degrade!r}: use one of {DEGRADATIONS}")
        if not isinstance(self.degrade_seed, int) or self.degrade_seed < 0:
            raise ConfigError(f"degrade_seed={self.degrade_seed!r}: seeds are non-negative ints")

    @classmethod
    def preset(cls, name: str, **changes) -> RenderConfig:
        """A config at a named resolution preset ('default', 'paper', 'tiny')."""
        if name not in PRESETS:
            raise ConfigError(f"preset {name!r}: use one of {sorted(PRESETS)}")
        h, w = PRESETS[name]
        return cls(width=w, height=h, **changes)

    def replace(self, **changes) -> RenderConfig:
        return dataclasses.replace(self, **changes)


__all__ = ["PRESETS", "RenderConfig"]
