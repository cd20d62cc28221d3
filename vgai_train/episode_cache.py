"""A shared store of expert episodes: runs that imitate the same expert rollouts render them once.

Round 0 of a run (``data.generate_round`` with no learner) rolls out the centralized expert, and
such an episode is a pure function of its seed and the configs: every training seed of a recipe
uses the same ``data_seed`` (0), so its 15 or 60 expert episodes are the same files in every run
of that column, GRNN or DAGNN, whatever the model. Rendering them is most of a vision run's data
time (60 episodes at 36 x 64: ~12 min of one core). DAgger rounds depend on the learner's
weights and are never shared.

Opt-in: set ``VGAI_EPISODE_CACHE=DIR``. Layout: ``DIR/<key>/ep{seed:06d}.npz``, the files
hard-linked with the runs' own ``data/round0/`` (a copy where the two are on different file
systems), so the store costs no extra disk while a run that shares it lives, and a deleted run
loses nothing. The key (``cache_key``) hashes what an expert episode depends on: the flock
config, the resolved render fields (None: no images), whether images are kept, and the bytes of
the code that rolls it out and draws it (``vgai_world/core``, ``vgai_world/render``,
``vgai_train/data.py``), mujoco's and numpy's versions and ``MUJOCO_GL``; so a change to the
dynamics, the expert or the renderer starts a new key instead of serving stale episodes.

``python -m vgai_train.episode_cache adopt RUN...`` files the expert episodes of finished runs
(from their ``config.json``) under their key.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import logging
import os
import shutil
import sys
from importlib.metadata import version
from pathlib import Path
from typing import Any

from vgai_world.core.config import FlockConfig

log = logging.getLogger(__name__)

ENV = "VGAI_EPISODE_CACHE"
_ROOT = Path(__file__).resolve().parents[1]
_CODE = ("vgai_world/core", "vgai_world/render", "vgai_train/data.py")


@functools.cache
def _code_digest() -> str:
    h = hashlib.sha256()
    for rel in _CODE:
        base = _ROOT / rel
        files = [base] if base.is_file() else sorted(p for p in base.rglob("*") if p.is_file()
                                                      and "__pycache__" not in p.parts)
        for f in files:
            h.update(str(f.relative_to(_ROOT)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def cache_key(cfg: FlockConfig, render: dict[str, Any] | None, keep_images: bool) -> str:
    """The store's folder name for expert episodes rolled out under these configs (module
    docstring)."""
    import vgai_world.render  # noqa: F401  (defaults MUJOCO_GL as a rendering run does)

    what = {"flock": cfg.to_dict(), "render": render if keep_images else None,
            "keep_images": keep_images, "code": _code_digest(), "mujoco": version("mujoco"),
            "numpy": version("numpy"), "gl": os.environ["MUJOCO_GL"] if keep_images else None}
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:20]


def cache_root() -> Path | None:
    """The store (``VGAI_EPISODE_CACHE``), or None when it is not set."""
    value = os.environ.get(ENV, "")
    return Path(value) if value else None


def _link(src: Path, dst: Path) -> None:
    """``dst`` becomes ``src``'s file: a hard link, else a copy; atomic, like the episode
    writes (a reader never sees half a file)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f"{dst.stem}.{os.getpid()}.tmp.npz")  # data.py's cleanup pattern
    tmp.unlink(missing_ok=True)
    try:
        os.link(src, tmp)
    except OSError:
        shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def fetch(root: Path, key: str, seeds: list[int], paths: list[Path]) -> int:
    """Link each missing ``paths[i]`` that the store holds for ``seeds[i]``; how many."""
    got = 0
    for seed, path in zip(seeds, paths, strict=True):
        src = root / key / f"ep{seed:06d}.npz"
        if not path.exists() and src.is_file():
            _link(src, path)
            got += 1
    return got


def store(root: Path, key: str, seeds: list[int], paths: list[Path]) -> int:
    """File each existing ``paths[i]`` the store lacks under ``seeds[i]``; how many."""
    put = 0
    for seed, path in zip(seeds, paths, strict=True):
        dst = root / key / f"ep{seed:06d}.npz"
        if path.is_file() and not dst.exists():
            _link(path, dst)
            put += 1
    return put


def adopt(run: Path, root: Path) -> int:
    """File a run's expert episodes (the files in ``RUN/data/round0``) under the key of its
    ``config.json``; how many were new."""
    from vgai_train.config import is_vision

    conf_path = Path(run) / "config.json"
    if not conf_path.is_file():
        raise FileNotFoundError(f"{run}: no config.json; adopt takes vgai train output folders")
    conf = json.loads(conf_path.read_text())
    key = cache_key(FlockConfig.from_dict(conf["flock"]), conf.get("render"),
                    is_vision(conf["train"]["arch"]))
    paths = sorted((Path(run) / "data" / "round0").glob("ep[0-9]*[0-9].npz"))
    return store(root, key, [int(p.stem[2:]) for p in paths], paths)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vgai_train.episode_cache",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("command", choices=["adopt"])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--root", type=Path, default=None, help=f"the store (default: ${ENV})")
    args = ap.parse_args(argv)
    root = args.root or cache_root()
    if root is None:
        ap.error(f"no store: pass --root DIR or set {ENV}")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for run in args.runs:
        log.info("%s: %d expert episodes filed in %s", run, adopt(run, root), root)
    return 0


if __name__ == "__main__":
    sys.exit(main())
