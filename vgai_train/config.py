"""Training configuration (one typed, validated dataclass) and the ``paper`` / ``ci`` presets.

A training run is fully described by three sections saved together in ``DIR/config.json``:
``flock`` (vgai_world.core.config.FlockConfig), ``train`` (TrainConfig, below) and, for the vision
architectures, ``render`` (vgai_world.render.RenderConfig).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from vgai_agent.architectures import architecture, is_vision, learned_names
from vgai_world.core.config import ConfigError, FlockConfig, check_field_types, known_fields
from vgai_world.core.topology import DISK

ARCHS = learned_names()
"""The built-in trainable architectures (``vgai_agent.architectures``; ``TrainConfig``
accepts any registered one, ``learned_names()``)."""
PRESETS = ("paper", "ci")
PRECISIONS = ("auto", "bf16", "fp32")
"""TrainConfig.precision values."""
LR_SCHEDULES = ("constant", "cosine")
"""TrainConfig.lr_schedule values."""


def _int_tuple(value: Any, name: str) -> tuple[int, ...]:
    if isinstance(value, str):
        value = [v for v in value.replace(" ", "").split(",") if v]
    try:
        out = tuple(int(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}={value!r}: give layer widths as a comma list, e.g. 64,64"
                          ) from None
    if any(w < 1 for w in out):
        raise ConfigError(f"{name}={value!r}: every layer width must be >= 1")
    return out


@dataclass
class TrainConfig:
    """Imitation learning of a decentralized controller from the centralized expert."""

    arch: str = "dagnn"
    """Architecture: 'dagnn' / 'grnn' (perfect neighbour state, F = 6) or 'vis-dagnn' /
    'vis-grnn' (VGAI: CNN features from the camera strip)."""
    cnn: str = "dronet"
    """Front-end of the vision architectures (``vgai_agent.models.cnn.CNN_REGISTRY``):
    'dronet' (paper default), 'vgg', or 'detector' (the frozen drone detector's 9 box features
    per view, Section VI-F; needs features = 36 x frames and 36 x 64 gray views). A frozen
    front-end with fixed features (its entry) fixes ``features`` and takes no ``center``,
    ``init_cnn`` or ``aux_state``."""
    features: int = 24
    """F, features per agent from the CNN (paper: 24). Perfect-state models always use 6."""
    taps: int = 4
    """K, filter taps (K - 1 radio exchanges; paper: 4)."""
    mlp: tuple[int, ...] = (1024, 1024, 1024, 1024)
    """DAGNN per-agent MLP hidden widths, comma list (paper: 4 layers of 1024, ReLU)."""
    frames: int = 5
    """Vision: consecutive camera strips per CNN input (the current one and the agent's
    previous frames - 1, kept on board, never sent). The paper's H(t) is "a collection of raw
    images"; it does not say how many per step. One strip shows where the neighbours are but
    not how they move, while the expert's action is mostly velocity consensus: with 1 the CNN
    features collapsed to a constant (RESULTS.md). 5 because a neighbour 1 m away crossing at
    2.4 m/s (a typical v_init = 3 difference) moves ~1 px per step on a 64 px, 90 deg camera;
    x(t) - x(t-4) shows it ~4 px away, where x(t) - x(t-1) is a 1 px flicker."""
    feature_norm: bool = False
    """Vision: LayerNorm of each agent's F CNN features (per agent, learnable gain and bias)
    before the GNN. Without it the CNN's features drifted to large common offsets with a small
    spread across agents: the GRNN's tanh saturated (98 % of hidden units at |z| > 0.99) and
    the DAGNN's MLP died (5 % of second-layer units ever active); both then stopped learning
    (RESULTS.md). The vision paper preset turns it on."""
    init_cnn: str = ""
    """Vision: a weights file of another vision run (e.g. runs/vgai_grnn/phase0.pt) to start
    the CNN front-end (and feature norm) from; the CNN is still trained jointly here. Empty:
    He-normal init. Our CNN + DAGNN needed it: from scratch its 4 x 1024 ReLU MLP died while
    the CNN had nothing to offer yet (RESULTS.md)."""
    aux_state: float = 0.0
    """Vision, training only ("learning by cheating"): weight of an auxiliary L1 loss that makes
    the first 6 CNN features regress the agent's 6 perfect-state features (relative velocity
    and position sums over its radio neighbours, scaled as the perfect-state front-end scales
    them), computed from the simulator's ground truth. The deployed controller still sees
    only its camera strips and its neighbours' messages. 0 = the paper's recipe."""
    init_gnn: str = ""
    """Vision: a perfect-state run's weights file (e.g. checkpoints/dagnn-disk/model.pt) to
    start the GNN from; needs features = 6 and the same GNN sizes. With aux_state the CNN then
    learns to feed that GNN the features it was trained on, and imitation fine-tunes both."""
    init_policy: str = ""
    """A whole trained policy's weights file of the same architecture and sizes (e.g.
    checkpoints/dagnn-disk/model.pt) to fine-tune, e.g. under radio impairments (``--loss``,
    ``--link-model``: the training rollouts and the delivered graphs they store see them).
    Every tensor is loaded, the front end's fixed scales (perfect state) and mean strip
    (vision) included, and kept: they are not recomputed from the new data, so the inputs the
    loaded weights were fit to keep their units. Empty: train from scratch."""
    center: bool = False
    """Vision: subtract the training set's mean strip (per pixel, fixed) before the CNN, so the
    background every agent sees alike does not swamp the few pixels of the drones."""
    hidden: int = 64
    """GRNN hidden-state size H (the paper does not give it)."""
    c_taps: int = 1
    """GRNN output filter C taps (1: each agent reads out its own hidden state)."""
    readout: tuple[int, ...] = ()
    """GRNN hidden widths of an MLP after the C filter (empty: C linear, sigma_o = identity)."""
    n_expert: int = 15
    """Trajectories collected with the expert before the first training phase (paper: 15)."""
    n_dagger: int = 5
    """Trajectories added per DAgger round with the mixed policy (paper: 5)."""
    rounds: int = 1
    """DAgger rounds after the expert phase (paper: 1)."""
    beta: float = 0.33
    """DAgger mixing: applied u = beta * expert + (1 - beta) * learner (paper: 0.33)."""
    updates: int = 2000
    """Optimizer updates per training phase (phase 0 on the expert data, then one per round)."""
    dagger_updates: int = 0
    """Optimizer updates in each DAgger phase (after round r >= 1, warm-started from the
    previous phase); 0 = ``updates``. A warm start needs fewer updates than phase 0."""
    batch: int = 2
    """Windows (consecutive steps of one trajectory, all N agents) per update."""
    window: int = 0
    """Steps per training window; 0 = whole trajectories. Shorter windows cut image memory."""
    early_frac: float = 0.0
    """Fraction of training windows that start within the first ``window`` steps (the rest
    start uniformly anywhere). The expert acts hard only in the first ~10 steps, where the
    velocities still differ, and those steps carry most of the cost; with uniform windows
    they are ~10 % of the scored steps and a vision model fit to the quiet later steps got
    their actions backwards (RESULTS.md). 0 = uniform, as for the perfect-state runs."""
    max_rows: int = 1024
    """DAGNN only: agent-steps per update the MLP is evaluated on (random subset of the
    batch's); 0 = all of them."""
    tbptt: int = 0
    """GRNN truncated back-propagation length in steps; 0 = K (the paper's K-step BPTT)."""
    lr: float = 1e-3
    """Adam learning rate (paper: 0.001)."""
    lr_schedule: str = "constant"
    """Learning rate over each training phase: 'constant' (the paper's Adam at ``lr``) or
    'cosine' (from ``lr`` down to 0 at the phase's last update, restarted each phase). The
    paper gives only the rate. With a constant rate a vision cell's final weights are wherever
    the last noisy updates left them, and one training seed moved a cell by 0.8-1.1
    (RESULTS.md, Table II); a decaying rate ends each phase in a settled minimum."""
    warmup: int = 0
    """Updates of linear learning-rate warm-up at the start of each phase (0: none). A phase
    that starts from trained weights (a DAgger phase, or ``init_cnn``) takes its first Adam
    steps before Adam's moment estimates mean anything."""
    augment: str = ""
    """Vision, training only: image augmentations of each training window, a comma list of
    'noise', 'blur', 'brightness' (``vgai_train.augment``: strengths drawn per drone and window,
    ranges covering Table VIII's test degradations). Empty: clean renders, as the paper
    trains. The paper tests its degradations on a controller trained on clean images only."""
    augment_p: float = 0.5
    """Probability that each listed augmentation is applied to a (window, drone): 0.5 keeps
    half the training views clean, so the clean-image cost is not given up for robustness."""
    augment_noise: float = 14.0
    """Upper end of the training noise's sigma, drawn U(0, augment_noise) grey levels per
    (window, drone) (``vgai_train.augment``). 14 covers the test's sigma = 10 with margin but
    puts only 2 in 7 of the noisy views at 10 or more; 20 makes 10 the median."""
    adam_beta1: float = 0.9
    """Adam first forgetting factor (paper: 0.9)."""
    adam_beta2: float = 0.999
    """Adam second forgetting factor (paper: 0.999)."""
    seed: int = 0
    """Seed of weight initialisation and batch sampling."""
    data_seed: int = 0
    """Episode seed of the first training trajectory; trajectory j uses data_seed + j. Keep the
    evaluation seeds (e.g. 1000:1020) outside [data_seed, data_seed + total trajectories)."""
    precision: str = "auto"
    """CNN arithmetic in training: 'bf16' (torch CPU autocast, channels_last on AMX CPUs),
    'fp32', or 'auto' = bf16 where the CPU has native bf16 (AMX / AVX-512 BF16), else fp32."""
    threads: int = 2
    """torch CPU threads."""
    eval_seeds: int = 5
    """Held-out episodes (seeds 1000, 1001, ...) scored at the end for the summary table."""
    log_every: int = 50
    """Updates between training-curve rows (and resumable checkpoints)."""

    def __post_init__(self) -> None:
        self.mlp = _int_tuple(self.mlp, "mlp")
        self.readout = _int_tuple(self.readout, "readout")
        self.validate()

    def validate(self) -> None:
        check_field_types(self)
        if architecture(self.arch) is None:
            raise ConfigError(f"arch={self.arch!r}: use one of {learned_names()}")
        at_least = {1: ("features", "frames", "taps", "hidden", "c_taps", "updates", "batch",
                        "threads", "log_every", "n_expert"),
                    0: ("dagger_updates", "n_dagger", "rounds", "window", "max_rows", "tbptt",
                        "seed", "data_seed", "warmup",
                        "eval_seeds")}
        for minimum, names in at_least.items():
            for name in names:
                v = getattr(self, name)
                if not isinstance(v, int) or v < minimum:
                    raise ConfigError(f"{name}={v!r}: must be an integer >= {minimum}")
        if self.window and self.window < self.taps:
            raise ConfigError(f"window={self.window} < taps={self.taps}: a window must hold K "
                              f"steps; pass --window {self.taps} or more, or 0 for whole runs")
        if not 0.0 <= self.early_frac <= 1.0:
            raise ConfigError(f"early_frac={self.early_frac!r}: a fraction of windows, in [0, 1]")
        if not 0.0 <= self.beta <= 1.0:
            raise ConfigError(f"beta={self.beta!r}: the DAgger mixing weight is in [0, 1]")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ConfigError(f"lr={self.lr!r}: must be a positive learning rate")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ConfigError(f"lr_schedule={self.lr_schedule!r}: use one of {LR_SCHEDULES}")
        if not 0 <= self.warmup < min(self.updates, self.dagger_updates or self.updates):
            raise ConfigError(f"warmup={self.warmup!r}: updates of warm-up per phase, an "
                              f"integer from 0 to fewer than the phase's updates")
        if not (0 <= self.adam_beta1 < 1 and 0 <= self.adam_beta2 < 1):
            raise ConfigError("adam betas must be in [0, 1), e.g. 0.9 and 0.999")
        if self.augment:
            from vgai_train.augment import parse_kinds

            try:
                parse_kinds(self.augment)
            except ValueError as e:
                raise ConfigError(str(e)) from None
            if not self.vision:
                raise ConfigError(f"augment={self.augment!r}: image augmentation needs a "
                                  f"vision architecture, not arch={self.arch!r}")
        if not (isinstance(self.augment_p, (int, float)) and 0.0 <= self.augment_p <= 1.0):
            raise ConfigError(f"augment_p={self.augment_p!r}: a probability in [0, 1]")
        if not (isinstance(self.augment_noise, (int, float))
                and 0.0 < self.augment_noise <= 255.0):
            raise ConfigError(f"augment_noise={self.augment_noise!r}: the noise sigma's upper "
                              f"end in grey levels, in (0, 255], e.g. 14 or 20")
        if self.precision not in PRECISIONS:
            raise ConfigError(f"precision={self.precision!r}: use one of {PRECISIONS}")
        from vgai_agent.models.cnn import CNN_REGISTRY  # torch: only when a config is built

        if self.cnn not in CNN_REGISTRY:
            raise ConfigError(f"cnn={self.cnn!r}: use one of {tuple(sorted(CNN_REGISTRY))}")
        if self.vision:  # what the front-end's entry says of it, whichever it is
            entry = CNN_REGISTRY[self.cnn]
            want = entry.features(self.frames)
            if want is not None and self.features != want:
                raise ConfigError(f"features={self.features}: cnn={self.cnn!r} gives "
                                  f"{entry.features_per_frame} features per frame x "
                                  f"{self.frames} frames; pass --features {want}")
            if not entry.trainable and (self.center or self.init_cnn or self.aux_state):
                raise ConfigError(f"cnn={self.cnn!r} is frozen and reads raw strips: drop "
                                  f"--center, --init-cnn and --aux-state")

    @property
    def vision(self) -> bool:
        return is_vision(self.arch)

    def lr_at(self, update: int, n_updates: int) -> float:
        """Learning rate of update ``update`` (0-based) of a phase of ``n_updates``."""
        scale = 1.0
        if self.warmup and update < self.warmup:
            scale = (update + 1) / (self.warmup + 1)
        if self.lr_schedule == "cosine":
            scale *= 0.5 * (1.0 + math.cos(math.pi * update / n_updates))
        return self.lr * scale

    def phase_updates(self, phase: int) -> int:
        """Optimizer updates of training phase ``phase`` (0: expert data only)."""
        return self.updates if phase == 0 or not self.dagger_updates else self.dagger_updates

    @property
    def total_trajectories(self) -> int:
        return self.n_expert + self.rounds * self.n_dagger

    def model_dict(self) -> dict[str, Any]:
        """The ``model`` argument of vgai_agent.models.policy.build_policy."""
        return {"cnn": self.cnn, "features": self.features, "taps": self.taps,
                "center": self.center, "frames": self.frames,
                "feature_norm": self.feature_norm,
                "mlp": list(self.mlp), "hidden": self.hidden, "c_taps": self.c_taps,
                "readout": list(self.readout)}

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["mlp"], d["readout"] = list(self.mlp), list(self.readout)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        return cls(**known_fields(cls, data, "train config"))



def preset(name: str, arch: str, comm: str = DISK) -> tuple[FlockConfig, TrainConfig,
                                                             dict[str, Any]]:
    """(flock, train, render overrides) of a preset. ``paper``: N = 50, F = 24, K = 4, R = 1.5 m
    or K_NN = 10, v_init = 3, 15 + 5 trajectories of 100 steps, 4 x 1024 MLP. ``ci``: 8 agents,
    30 steps, 4 + 2 trajectories, small networks and images; trains in about a minute."""
    if name == "paper":
        flock = FlockConfig(comm=comm)
        train = TrainConfig(arch=arch)
        if is_vision(arch):
            # one window of 8 steps x 50 agents per update: the CNN pass (400 strips) is the
            # cost, and 8 steps score 5 of them (steps with a full K = 4 history) where a
            # window of K would score 1
            train = dataclasses.replace(train, window=8, batch=1, max_rows=0, updates=1000,
                                        early_frac=0.5, feature_norm=True)
        render: dict[str, Any] = {}
    elif name == "ci":
        flock = FlockConfig(n=8, steps=30, comm=comm, k_nn=min(4, 7))
        train = TrainConfig(arch=arch, features=8, taps=3, mlp=(64, 64), hidden=16,
                            n_expert=4, n_dagger=2, rounds=1, updates=150, batch=2,
                            max_rows=0, eval_seeds=3, log_every=25)
        if is_vision(arch):
            train = dataclasses.replace(train, window=train.taps)
        render = {"width": 16, "height": 12}
    else:
        raise ConfigError(f"preset {name!r}: use one of {PRESETS}")
    return flock, train, render
