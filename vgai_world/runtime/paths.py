"""Output paths checked before a run starts, and old outputs kept instead of overwritten.

Every command that writes files calls ``check_out_dir`` / ``check_out_file`` on its paths
before it starts any process or waits for anyone, so a typo costs a one-line error (exit 2)
instead of a finished run whose results cannot be saved. ``keep_old`` renames an existing file
to ``<stem>.<YYYYmmdd-HHMMSS>[.k]<suffix>`` beside it, as the recorder always did.
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path

from vgai_world.core.config import ConfigError

log = logging.getLogger(__name__)


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_out_dir(path: Path | str, flag: str) -> Path:
    """``path`` is, or can be created as, a writable directory; ConfigError (naming ``flag``)
    otherwise. Creates nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{flag} {path}: exists and is not a directory; give a directory path")
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ConfigError(f"{flag} {path}: {base} is a file, so the directory cannot be created")
    try:  # a real probe: os.access says yes to root even on read-only or virtual file systems
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as e:
        raise ConfigError(f"{flag} {path}: cannot write in {base} ({e.strerror}); choose a "
                          f"directory you can write to") from None
    return path


def check_out_file(path: Path | str, flag: str) -> Path:
    """``path`` is, or can be created as, a writable file (its directory checked like
    ``check_out_dir``); ConfigError otherwise. Creates nothing."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a directory; give a file path, e.g. "
                          f"{path / 'run.mcap'}")
    check_out_dir(path.parent if str(path.parent) else Path("."), flag)
    return path


def keep_old(path: Path | str) -> Path | None:
    """If ``path`` exists, rename it to a timestamped name beside it (never overwrite a result);
    returns the new name, or None if there was nothing to keep."""
    path = Path(path)
    if not path.exists():
        return None
    stamp, k = time.strftime("%Y%m%d-%H%M%S"), 0
    while (old := path.with_name(
            f"{path.stem}.{stamp}{f'.{k}' if k else ''}{path.suffix}")).exists():
        k += 1
    path.rename(old)
    log.warning("%s existed; kept it as %s", path, old)
    return old


__all__ = ["check_out_dir", "check_out_file", "keep_old"]
