"""vgai_train: imitation learning (DAgger), evaluation and the vgai command line."""
