"""The flocking problem's configuration: one typed, validated dataclass shared by every driver."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vgai_world.core.constants import T_S, U_MAX
from vgai_world.core.fields import ConfigError, check_field_types, field_docs, known_fields
from vgai_world.core.links.impairments import BACKENDS
from vgai_world.core.links.model import LinkModelConfig
from vgai_world.core.topology import DISK, TOPOLOGIES, topology

KNN_SYMMETRY = ("none", "union", "mutual")
GSO_KINDS = ("adjacency", "mean")
POTENTIALS = ("paper", "tanner")
INIT_DISCS = ("sqrt_n", "quarter_n", "constant_density")
DYNAMICS = ("paper", "published-code")
"""Settings of the flocking model (``FlockConfig.dynamics``): the paper's equations, or the
published implementation's offline model (docs/CORE.md, "Two settings")."""
PUBLISHED_GAIN = 0.1
"""The published code's forward model applies 0.1 u (and scales the potential's gradient by
0.1): both are this one constant there."""
PUBLISHED_MIN_DIST = 0.1
"""The published code's initial-spacing rule (the paper's text says 0.2 m)."""
"""Initial-position discs (``FlockConfig.init_disc``). 'sqrt_n' and 'quarter_n' are the paper's
text and its published code; 'constant_density' keeps the N = 50 'quarter_n' density at every N,
because the N^(1/4) disc's density N / (pi sqrt(N)) grows as sqrt(N): at N = 10,000 it is 32
agents per m^2, and a 0.2 m spacing would need a packing fraction of ~0.98 (above a hexagonal
packing's 0.907), so the min_dist rule cannot be met at all."""


@dataclass
class FlockConfig:
    """Everything that defines a flocking episode: team, dynamics, initial state, radio graph."""

    n: int = 50
    """Number of agents N (paper default 50)."""
    steps: int = 100
    """Control steps per episode (paper: 100)."""
    ts: float = T_S
    """Sampling interval T_s in seconds (paper: 0.01)."""
    v_init: float = 3.0
    """Maximum initial speed per axis in m/s (paper default 3.0)."""
    comm: str = DISK
    """Topology of the radio graph (``topology.TOPOLOGIES``): 'disk' (radius R) or 'knn'
    (K_NN nearest)."""
    radius: float = 1.5
    """Disk model radius R in metres (paper default 1.5)."""
    k_nn: int = 10
    """Number of neighbours in the KNN model (paper default 10)."""
    knn_symmetry: str = "none"
    """How KNN links are symmetrized: 'none' (agent i hears exactly its K_NN nearest, the paper's
    wording), 'union' (a link if either end picks the other), 'mutual' (only if both do)."""
    gso: str = "mean"
    """Graph shift operator: 'mean' (row-normalised adjacency, s_ij = 1/|N_i|) or 'adjacency'
    (s_ij = 1). Both are computable by agent i alone from the messages it received, which the
    distributed runtime needs; 'mean' keeps every tap on the scale of x for any degree, which is
    what lets a controller trained at N = 50 run at N' = 75."""
    rho: float = 1.0
    """Cut-off rho of the collision-avoidance potential, eq. (4), in metres. The paper gives no
    value. 1.0 m: below the disk radius R = 1.5 m, so the spacing the repulsion settles at stays
    inside radio range, and equal to the minimum of the Tanner variant (1/r^2 + log r^2 has its
    minimum at r = 1), so that variant's force is continuous at the cut-off."""
    potential: str = "paper"
    """Potential U: 'paper' (1/r^2 - log r^2, eq. 4 as printed) or 'tanner' (1/r^2 + log r^2,
    the published code's and Tanner et al.'s)."""
    init_disc: str = "quarter_n"
    """Initial-position disc: 'sqrt_n' (radius sqrt(N), the paper's text), 'quarter_n' (radius
    N^(1/4), what the published code's radius = sqrt(U(0, sqrt N)) draws) or 'constant_density'
    (radius 50^(1/4) sqrt(N/50): the N = 50 'quarter_n' disc's 2.25 agents per m^2 at every N,
    the same disc at N = 50). The N^(1/4) disc's density N / (pi sqrt(N)) grows as sqrt(N); at
    N = 10,000 (32 per m^2) a 0.2 m spacing cannot be packed, so large swarms need this option.
    See docs/CORE.md, "Initial states"."""
    dynamics: str = "paper"
    """Setting of the flocking model: 'paper' (eqs. 1-4 and Section VI-A as printed) or
    'published-code' (the published implementation's offline model, problems/flocking.py:
    0.1 gain on u in the forward model, the Tanner potential's gradient scaled by 0.1 and cut
    off where r^2 > R, cost summed from t = 0, velocity bias up to v_init, 0.1 m initial
    spacing, KNN as the K - 1 nearest symmetrized by sign(A + A^T)). Under 'published-code'
    the fields rho, potential, min_dist and knn_symmetry are replaced by those choices. See
    docs/CORE.md, "Two settings"."""
    min_degree: int = 2
    """Initial states need every agent to have at least this many disk-model neighbours."""
    min_dist: float = 0.2
    """Initial states need every pair at least this far apart, in metres (paper: 0.2)."""
    max_redraws: int = 100_000
    """Upper bound on single-agent redraws while sampling an initial state."""
    seed: int = 0
    """Seed of the episode: initial state and any link loss derive from it."""
    loss: float = 0.0
    """Per-link packet-loss probability of the radio (0 reproduces the paper)."""
    link_model: LinkModelConfig = field(default_factory=lambda: _link_model({}))
    """The radio's link models (path loss, shared medium, delays, failures; docs/RUNTIME.md,
    "Link models"), all off by default (the paper's radio). On the command line: a JSON object,
    a JSON file, or dotted assignments, e.g. 'delay.enabled=true,delay.base_steps=3'."""

    def __post_init__(self) -> None:
        self.link_model = _link_model(self.link_model)
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError with an actionable message for the first bad value."""
        check_field_types(self)
        if not isinstance(self.n, int) or self.n < 2:
            raise ConfigError(f"n={self.n!r}: a swarm needs at least 2 agents; pass --n 2 or more")
        if not isinstance(self.steps, int) or self.steps < 1:
            raise ConfigError(f"steps={self.steps!r}: need at least 1 step; pass --steps 1 or more")
        if not (self.ts > 0 and math.isfinite(self.ts)):
            raise ConfigError(f"ts={self.ts!r}: the sampling interval must be a positive number")
        if not (self.v_init >= 0 and math.isfinite(self.v_init)):
            raise ConfigError(f"v_init={self.v_init!r}: must be a non-negative speed in m/s")
        topo = topology(self.comm)  # a registered topology, else a ConfigError naming them
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise ConfigError(f"radius={self.radius!r}: the disk radius must be positive (metres)")
        if not isinstance(self.k_nn, int) or self.k_nn < 1:
            raise ConfigError(f"k_nn={self.k_nn!r}: must be a positive integer")
        if topo.check is not None:  # the topology's own rules (KNN: k_nn below n)
            topo.check(self)
        if self.knn_symmetry not in KNN_SYMMETRY:
            raise ConfigError(f"knn_symmetry={self.knn_symmetry!r}: use one of {KNN_SYMMETRY}")
        if self.gso not in GSO_KINDS:
            raise ConfigError(f"gso={self.gso!r}: use one of {GSO_KINDS}")
        if not (self.rho > 0 and math.isfinite(self.rho)):
            raise ConfigError(f"rho={self.rho!r}: the potential cut-off must be positive (metres)")
        if self.potential not in POTENTIALS:
            raise ConfigError(f"potential={self.potential!r}: use one of {POTENTIALS}")
        if self.init_disc not in INIT_DISCS:
            raise ConfigError(f"init_disc={self.init_disc!r}: use one of {INIT_DISCS}")
        if self.dynamics not in DYNAMICS:
            raise ConfigError(f"dynamics={self.dynamics!r}: use one of {DYNAMICS}")
        if not isinstance(self.min_degree, int) or not 0 <= self.min_degree < self.n:
            raise ConfigError(
                f"min_degree={self.min_degree!r}: must be an integer in [0, n-1={self.n - 1}]"
            )
        if not self.min_dist >= 0:
            raise ConfigError(f"min_dist={self.min_dist!r}: must be >= 0 metres")
        if not 0.0 <= self.loss < 1.0:
            raise ConfigError(f"loss={self.loss!r}: a packet-loss probability must be in [0, 1)")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed={self.seed!r}: seeds are non-negative integers")
        if self.link_model.failures.enabled:
            from vgai_world.core.links.failures import FailureSchedule

            FailureSchedule(self.link_model.failures, self.n)  # agent ids must exist

    @property
    def published(self) -> bool:
        """True in the published code's setting (``dynamics='published-code'``)."""
        return self.dynamics == "published-code"

    @property
    def u_gain(self) -> float:
        """Factor between the commanded action u and the acceleration the plant applies."""
        return PUBLISHED_GAIN if self.published else 1.0

    @property
    def u_limit(self) -> float:
        """Saturation of the commanded u per axis: the paper's +-30 m/s^2 on the acceleration
        actually applied, i.e. U_MAX / u_gain in units of u (docs/CORE.md, "Two settings")."""
        return U_MAX / self.u_gain

    @property
    def grad_scale(self) -> float:
        """Factor on the potential's gradient in the expert and the position-based controller."""
        return PUBLISHED_GAIN if self.published else 1.0

    @property
    def cutoff(self) -> float:
        """Distance (m) beyond which the potential exerts no force: rho, or sqrt(R) where the
        published code cuts at r^2 > R (R the disk radius, also under KNN links)."""
        return math.sqrt(self.radius) if self.published else self.rho

    @property
    def potential_kind(self) -> str:
        """The potential in use: ``potential``, or 'tanner' (the published code's)."""
        return "tanner" if self.published else self.potential

    @property
    def spacing(self) -> float:
        """Minimum initial distance between agents in use: ``min_dist`` or 0.1 m."""
        return PUBLISHED_MIN_DIST if self.published else self.min_dist

    @property
    def bias_fraction(self) -> float:
        """The flock-wide velocity bias is uniform in +-bias_fraction * v_init per axis: 0.3
        (the paper's text) or 1.0 (the published code's v_bias = v_max)."""
        return 1.0 if self.published else 0.3

    @property
    def cost_from(self) -> int:
        """First state the cost charges: 1 (each action charged for the state it produces) or
        0 (the published code: each action charged for the state it acts on, t = 0..T-1)."""
        return 0 if self.published else 1

    @property
    def disc_radius(self) -> float:
        """Radius of the disc the initial positions are drawn from."""
        if self.init_disc == "sqrt_n":
            return math.sqrt(self.n)
        if self.init_disc == "constant_density":
            return 50**0.25 * math.sqrt(self.n / 50)
        return self.n**0.25

    def replace(self, **changes: Any) -> FlockConfig:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict. ``link_model`` is left out while every link model is off (it then
        changes nothing), and ``dynamics`` while it is 'paper', so configs, trajectories and
        recordings of the paper's setting are unchanged; ``from_dict`` fills the defaults
        back in."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if not self.published:
            # the paper's setting writes what it wrote before the field existed
            del out["dynamics"]
        if self.link_model.enabled:
            out["link_model"] = self.link_model.to_dict()
        else:
            del out["link_model"]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FlockConfig:
        """Build from a dict, rejecting unknown keys (a typo must not silently fall back)."""
        return cls(**known_fields(cls, data, "config"))


def _link_model(value: Any) -> LinkModelConfig:
    """A ``LinkModelConfig`` from itself, a dict, or a string: JSON text, a JSON file's path, or
    dotted assignments 'section.key=value,...' (values parsed as JSON, else kept as strings), where
    the item 'NAME:VALUE' of a link backend with a shorthand (``Backend.shorthand``) is short for
    'NAME.enabled=true,NAME.<shorthand>=VALUE' ('ns3:PROFILE': ns3.profile=PROFILE) and
    'calibrated:PROFILE' stands for the shipped calibration's sections (``links.calibrated``)."""
    if isinstance(value, LinkModelConfig):
        return value
    if isinstance(value, str):
        value = _parse_link_model(value)
    if not isinstance(value, dict):
        raise ConfigError(f"link_model={value!r}: give a JSON object, a JSON file or "
                          "'section.key=value,...'")
    return LinkModelConfig.from_dict(value)


def _parse_link_model(text: str) -> dict[str, Any]:
    text = text.strip()
    if text.startswith("{"):
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise ConfigError(f"--link-model: not valid JSON ({e})") from None
    short = {f"{name}:": b.shorthand for name, b in BACKENDS.items() if b.shorthand}
    if "=" not in text and not text.startswith((*short, "calibrated:")):
        try:
            return json.loads(Path(text).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"--link-model {text}: cannot read it as a JSON file ({e}); or "
                              "give JSON or 'delay.enabled=true,...'") from None
    out: dict[str, Any] = {}
    for item in filter(None, (x.strip() for x in _split_top(text))):
        name, colon, value = item.partition(":")
        if colon and "=" not in item and f"{name}:" in short:  # a backend's: ns3:PROFILE
            out.setdefault(name, {}).update({"enabled": True, short[f"{name}:"]: _value(value)})
            continue
        if item.startswith("calibrated:") and "=" not in item:  # the built-in fitted to ns-3
            from vgai_world.core.links.calibrated import calibrated_link_model

            for sec, val in calibrated_link_model(item[len("calibrated:"):]).items():
                if isinstance(val, dict):
                    out.setdefault(sec, {}).update(val)
                else:
                    out[sec] = val
            continue
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--link-model item {item!r}: use section.key=value")
        val = _value(raw)
        *path, leaf = key.split(".")
        node = out
        for part in path:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--link-model item {item!r}: {part} is not a section")
        node[leaf] = val
    return out


def _value(raw: str) -> Any:
    """An item's value: parsed as JSON, else kept as the string."""
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


def _split_top(text: str) -> list[str]:
    """Split on commas outside brackets, braces and double quotes (JSON values may hold them)."""
    parts, depth, quoted, start = [], 0, False, 0
    for k, ch in enumerate(text):
        if ch == '"' and (k == 0 or text[k - 1] != "\\"):
            quoted = not quoted
        elif not quoted and ch in "[{":
            depth += 1
        elif not quoted and ch in "]}":
            depth -= 1
        elif not quoted and depth == 0 and ch == ",":
            parts.append(text[start:k])
            start = k + 1
    parts.append(text[start:])
    return parts


def __getattr__(name: str) -> Any:
    # COMM_MODELS: the registered topologies' names now, read when asked (a topology registered
    # after this module loaded is one too); the registry is ``topology.TOPOLOGIES``.
    if name == "COMM_MODELS":
        return tuple(TOPOLOGIES)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ConfigError", "FlockConfig", "check_field_types", "field_docs", "known_fields"]


def parse_index_list(spec: str, what: str, examples: str, n: int | None = None,
                     distinct: bool = False) -> list[int]:
    """Parse the command line's index lists (seeds, agent ids): 'START:STOP' -> START..STOP-1,
    'I' -> [I], 'I,J,K' -> [I, J, K]. At least one index, none negative; ``distinct`` refuses
    repeats, ``n`` indices >= n. ValueError names ``what`` and shows ``examples``."""
    try:
        if ":" in spec:
            a, b = spec.split(":")
            out = list(range(int(a), int(b)))
        else:
            out = [int(x) for x in spec.split(",") if x]
    except ValueError:
        raise ValueError(f"{what} {spec!r}: use {examples}") from None
    if not out or min(out) < 0 or (distinct and len(set(out)) != len(out)):
        raise ValueError(f"{what} {spec!r}: need at least one, all "
                         f"{'distinct and ' if distinct else ''}non-negative")
    if n is not None and max(out) >= n:
        raise ValueError(f"{what} {spec!r}: the swarm has agents 0..{n - 1}")
    return out
