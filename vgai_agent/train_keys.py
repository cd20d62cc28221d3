"""The keys a checkpoint's ``train`` section may have: the checkpoint format an agent reads.

``vgai train`` writes the section from ``vgai_train.config.TrainConfig``; the agent layer
cannot import the trainer, so the format is spelled out here and a test keeps the two equal
(tests/agent/test_architectures.py). ``vgai_agent.learned.load_checkpoint`` refuses a section
with any other key (a newer or edited checkpoint), in every process alike.
"""

from __future__ import annotations

TRAIN_KEYS = frozenset({
    "arch", "cnn", "features", "taps", "mlp", "frames", "feature_norm", "init_cnn", "aux_state",
    "init_gnn", "init_policy", "center", "hidden", "c_taps", "readout", "n_expert", "n_dagger",
    "rounds", "beta", "updates", "dagger_updates", "batch", "window", "early_frac", "max_rows",
    "tbptt", "lr", "lr_schedule", "warmup", "augment", "augment_p", "augment_noise", "adam_beta1",
    "adam_beta2", "seed", "data_seed", "precision", "threads", "eval_seeds", "log_every"})

__all__ = ["TRAIN_KEYS"]
