"""The evaluation cache of the tables' cells: one file per (config, controller, weights, seeds
[, rendering]), the weights by the hash of their file, not their path (a shipped cell and the
run it was copied from share their scores)."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vgai_world.core.config import FlockConfig


def weights_hash(checkpoint: str | None) -> str | None:
    """sha256 (16 hex digits) of a checkpoint's model.pt, None for no checkpoint."""
    if checkpoint is None:
        return None
    return hashlib.sha256((Path(checkpoint) / "model.pt").read_bytes()).hexdigest()[:16]


def eval_key(flock: FlockConfig, name: str, checkpoint: str | None, seeds: Sequence[int],
             render: dict[str, Any] | None = None) -> str:
    """The cache file's stem of one controller's evaluation."""
    # a training seed's row name (``row@seedS``) is a label: its weights' hash tells it apart
    doc = {"flock": flock.to_dict(), "controller": name.split("@")[0],
           "weights": weights_hash(checkpoint),
           "seeds": list(seeds)}
    if render:  # only image tables set it, so the other tables' cached keys stay valid
        doc["render"] = dict(sorted(render.items()))
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def cached_score(cache: Path, flock: FlockConfig, name: str, checkpoint: Path,
                 seeds: Sequence[int]) -> dict[str, Any] | None:
    """The aggregate a table's evaluation cached for these weights in this config on these
    seeds (``Runner.evaluate_column``), or None: lets ``ship`` reuse a table's scores."""
    path = Path(cache) / f"{eval_key(flock, name, str(checkpoint), seeds)}.json"
    return json.loads(path.read_text())["aggregate"] if path.is_file() else None



__all__ = ["cached_score", "eval_key", "weights_hash"]
