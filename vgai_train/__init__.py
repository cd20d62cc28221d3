"""vgai_train: imitation learning (DAgger), checkpoints and evaluation (driven by the vgai app)."""
