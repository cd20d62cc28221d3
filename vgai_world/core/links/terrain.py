"""Terrain blocks the radio: a link whose line of sight crosses the scene pays a diffraction
loss (``link_model.terrain``; issue 31, part 3).

``SceneBlockage`` ray casts a MuJoCo model of the scene's static geometry (the mountain's
terrain mesh, a wall in a test; no drones, no sky): per sender j, one ``mj_multiRay`` towards
all its receivers finds the links whose segment hits a geom. For each blocked link, vertical
rays at ``samples`` points along the path find the obstacle's top, and the highest point
above the line of sight is the knife edge: with clearance h, distances d1 and d2 to the ends
and wavelength lambda,

    v = h sqrt(2 (d1 + d2) / (lambda d1 d2))
    J(v) = 6.9 + 20 log10(sqrt((v - 0.1)^2 + 1) + v - 0.1) dB   for v > -0.78, else 0

(ITU-R P.526-15, eq. 31: single knife-edge diffraction). ``model = 'constant'`` charges a
fixed ``constant_db`` to every blocked link instead. The loss adds to the link's path loss in the
built-in model and is set per pair on ns-3's channel (a ``MatrixPropagationLossModel`` at the
end of its loss chain). Unblocked links pay nothing (a partly cleared first Fresnel zone's few
dB are left out). Costs O(N) ray fans per step, plus the profile rays of blocked links only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vgai_world.core.fields import ConfigError, check_field_types

TERRAIN_MODELS = ("knife-edge", "constant")
_SCENE: dict[str, SceneBlockage | None] = {"scene": None}


@dataclass
class TerrainConfig:
    """Links whose line of sight the scene blocks pay a loss (off by default)."""

    enabled: bool = False
    """On: needs the scene (``--env mountain`` in ``vgai eval`` / ``vgai world``, or a
    ``SceneBlockage`` handed to the driver)."""
    model: str = "knife-edge"
    """'knife-edge' (ITU-R P.526 single knife edge) or 'constant' (``constant_db``)."""
    constant_db: float = 20.0
    """Loss of a blocked link with model='constant' (20 dB: a typical hill's shadow at 2.4 GHz
    when its geometry is not modelled)."""
    samples: int = 32
    """Points along a blocked path where the obstacle's height is probed (its top is taken as
    the knife edge)."""
    frequency_hz: float = 2.4e9
    """Carrier for the wavelength of the built-in model (ns-3 uses its profile's own)."""

    def __post_init__(self) -> None:
        check_field_types(self, "terrain.")
        if self.model not in TERRAIN_MODELS:
            raise ConfigError(f"terrain.model={self.model!r}: use one of {list(TERRAIN_MODELS)}")
        if not (math.isfinite(self.constant_db) and self.constant_db >= 0):
            raise ConfigError(f"terrain.constant_db={self.constant_db!r}: use a loss in dB >= 0")
        if self.samples < 2:
            raise ConfigError(f"terrain.samples={self.samples!r}: use 2 or more")
        if not (math.isfinite(self.frequency_hz) and self.frequency_hz > 0):
            raise ConfigError(f"terrain.frequency_hz={self.frequency_hz!r}: use a frequency > 0")


def knife_edge_db(v: np.ndarray) -> np.ndarray:
    """ITU-R P.526 J(v) in dB (0 for v <= -0.78)."""
    v = np.asarray(v, dtype=np.float64)
    j = 6.9 + 20 * np.log10(np.sqrt((v - 0.1) ** 2 + 1) + v - 0.1)
    return np.where(v > -0.78, j, 0.0)


class SceneBlockage:
    """Line-of-sight tests against the static geoms of a MuJoCo model (the scene without
    drones): which links the scene blocks, and what diffraction costs them."""

    def __init__(self, xml: str) -> None:
        import mujoco

        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self._ray = mujoco.mj_ray
        self._multi = mujoco.mj_multiRay
        self.top = 1e4  # the probing rays start 10 km up, above any scene

    def blocked(self, pos: np.ndarray, recv: np.ndarray, send: np.ndarray) -> np.ndarray:
        """(E,) bool: the segment from sender to receiver (3-D ``pos``) hits the scene."""
        out = np.zeros(len(recv), dtype=bool)
        order = np.argsort(send, kind="stable")
        s_sorted = send[order]
        cuts = np.flatnonzero(np.diff(s_sorted)) + 1
        for group in np.split(order, cuts):
            if not len(group):
                continue
            j = int(send[group[0]])
            vec = pos[recv[group]] - pos[j]
            dist = np.linalg.norm(vec, axis=1)
            unit = vec / np.maximum(dist, 1e-9)[:, None]
            hit = np.full(len(group), -1.0)
            gid = np.full(len(group), -1, dtype=np.int32)
            self._multi(self.model, self.data, pos[j].astype(np.float64),
                        np.ascontiguousarray(unit.ravel()), None, True, -1, gid, hit, None,
                        len(group), float(dist.max()) + 1.0)
            out[group] = (hit >= 0) & (hit < dist)
        return out

    def obstacle_top(self, xy: np.ndarray) -> np.ndarray:
        """Height (m) of the scene's highest surface under each (x, y): a ray cast down."""
        down = np.array([0.0, 0.0, -1.0])
        tops = np.full(len(xy), -np.inf)
        gid = np.zeros(1, dtype=np.int32)
        for k, (x, y) in enumerate(np.asarray(xy, dtype=np.float64)):
            d = self._ray(self.model, self.data, np.array([x, y, self.top]), down, None, True,
                          -1, gid)
            if d >= 0:
                tops[k] = self.top - d
        return tops

    def extra_loss_db(self, pos: np.ndarray, recv: np.ndarray, send: np.ndarray,
                      cfg: TerrainConfig, frequency_hz: float | None = None) -> np.ndarray:
        """(E,) dB the scene adds to each link j -> i (0 where the line of sight is clear)."""
        pos = np.asarray(pos, dtype=np.float64)
        recv = np.asarray(recv, dtype=np.int64)
        send = np.asarray(send, dtype=np.int64)
        loss = np.zeros(len(recv))
        if not len(recv):
            return loss
        hit = self.blocked(pos, recv, send)
        if cfg.model == "constant":
            loss[hit] = cfg.constant_db
            return loss
        lam = 299_792_458.0 / (frequency_hz or cfg.frequency_hz)
        f = (np.arange(cfg.samples) + 0.5) / cfg.samples  # interior points of the path
        for e in np.flatnonzero(hit):
            a, b = pos[send[e]], pos[recv[e]]
            pts = a[None] + f[:, None] * (b - a)[None]
            h = self.obstacle_top(pts[:, :2]) - pts[:, 2]
            k = int(np.argmax(h))
            d = float(np.linalg.norm(b - a))
            d1, d2 = f[k] * d, (1 - f[k]) * d
            v = h[k] * math.sqrt(2 * d / (lam * d1 * d2))
            loss[e] = float(knife_edge_db(v))
        return loss


def set_scene(scene: SceneBlockage | None) -> None:
    """The scene that blocks this process's radio links (a process flies in one environment):
    ``vgai eval --env`` and ``vgai world`` set it from the rendered environment
    (``render.scene.use_radio_scene``); a ``LinkModel`` with terrain on and no scene of its own
    uses it."""
    _SCENE["scene"] = scene


def get_scene() -> SceneBlockage | None:
    return _SCENE["scene"]
