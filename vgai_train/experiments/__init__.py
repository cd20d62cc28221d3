"""The paper's tables as data, and the runner that fills them in (``vgai experiment``).

A table (``TABLES``) is a list of columns (one swept value: K - 1, F, v_init, R, K_NN; for the
image-condition Tables VIII and IX a rendering condition, run by ``image_tables``) per
link model, and rows (controllers). Every cell is one controller under one (setting, link
model, value) configuration: ``centralized`` and ``local`` need no training; a learned cell
uses, in order,

1. a shipped checkpoint (``checkpoints/<arch>-<comm>``) whose training config is the cell's
   (the default column of the paper setting), with its card's numbers where the card was
   scored on the same seeds and config (the vision ones: re-rendering 20 episodes costs ~10
   minutes a controller here);
2. a shipped cell, ``checkpoints/experiments/<setting>/<cell key>/`` (a finished run's
   config and fp32 weights, copied there by ``--ship``; only models of at most ``SHIP_LIMIT``
   bytes ship, so the GRNN and CNN + GRNN cells are in the box and the DAGNN cells' 4 x 1024
   MLPs are reproduced by the command);
3. a finished run in ``runs/experiments/<setting>/<cell key>/`` (trained by an earlier call;
   a cell's key names its arch, link model, non-default values and update budget, so one run
   serves every table that has the cell, e.g. the default column of Tables II, IV and V);
4. otherwise it trains that run (``vgai_train.trainer.train_run``: resumable, so an
   interrupted call continues where it stopped) at ``budget`` updates per phase, if the row is
   trainable in this call (perfect-state rows by default; vision rows only with
   ``train_vision``), else the cell stays empty with the reason.

Each column is then evaluated on the held-out seeds (centralized, the normaliser, and every
row with a controller), and results are cached per (config, controller, weights, seeds) in
``runs/experiments/<setting>/eval/``, so columns shared between tables are scored once. The
weights enter the cache key by the hash of their file, not their path: a shipped cell and the
run it was copied from are the same weights and share their scores.

A new table is one ``Table(...)`` entry (``tables``; ``register_table`` from another module):
docs/LEARNING.md "Adding a paper table" says what it holds, how it runs and how its cells are
published (``scripts/splice_rows.py``).

The modules, leaves first: ``tables`` (the tables as data), ``rows`` (row names, from the
learned architectures' entries), ``cells`` (a cell and its configs), ``shipped`` (weights the
zoo holds), ``eval_cache``, ``cell_runs`` (a setting's cells: weights found or trained,
columns scored), ``columns`` (a column in the making, the per-cell strategy), ``param_cells``
and ``image_tables`` (the two strategies), ``runner`` (the one table loop) and ``report``
(Markdown, JSON).
"""

from vgai_train.experiments.cell_runs import CellRuns, TrainJob, train_task
from vgai_train.experiments.cells import (
    ARCH_TRAIN,
    Cell,
    cell_configs,
    cell_key,
    column_flock,
    combine_seeds,
    relative_path,
    vision_render,
)
from vgai_train.experiments.eval_cache import cached_score, weights_hash
from vgai_train.experiments.report import to_json, to_markdown
from vgai_train.experiments.rows import CNN_FROM, learned_rows, row_name, row_names, sees_images
from vgai_train.experiments.runner import Runner
from vgai_train.experiments.shipped import (
    CELLS_DIR,
    SHIP_LIMIT,
    card_result,
    ship_cell,
    shipped_cell,
    shipped_match,
)
from vgai_train.experiments.tables import TABLES, Table

__all__ = ["ARCH_TRAIN", "CELLS_DIR", "CNN_FROM", "SHIP_LIMIT", "TABLES", "Cell", "CellRuns",
           "Runner", "Table", "TrainJob", "cached_score", "card_result", "cell_configs",
           "cell_key", "column_flock", "combine_seeds", "learned_rows", "relative_path",
           "row_name", "row_names", "sees_images", "ship_cell", "shipped_cell",
           "shipped_match", "to_json", "to_markdown", "train_task", "vision_render",
           "weights_hash"]
