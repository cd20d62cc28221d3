"""Eq. (1) without an engine: the control saturation and the closed-form double-integrator step.

Kept apart from ``physics`` (MuJoCo) so that controllers in an agent process saturate their
actions exactly as the world does without loading MuJoCo.
"""

from __future__ import annotations

import numpy as np

from vgai_world.core.constants import U_MAX


def saturate(u: np.ndarray, limit: float = U_MAX) -> np.ndarray:
    """Clip accelerations per axis to [-limit, limit] (paper VI-A); NaN becomes 0."""
    return np.clip(np.nan_to_num(np.asarray(u, dtype=np.float64), nan=0.0), -limit, limit)


def closed_form_step(
    r: np.ndarray, v: np.ndarray, u: np.ndarray, ts: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (1) written out, the reference the physics is tested against."""
    return r + v * ts + u * ts**2 / 2, v + u * ts
