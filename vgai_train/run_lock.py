"""One training run per output directory at a time: ``DIR/.lock`` holds the running pid.

    with RunLock(out):
        train_run(out, ...)

A second ``vgai train`` on the same ``--out`` is refused with a ConfigError naming the pid that
holds it; a lock left by a process that is gone (killed, crashed) is taken over.
"""

from __future__ import annotations

import os
from pathlib import Path

from vgai_world.core.config import ConfigError


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (signal 0 probes without sending anything)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunLock:
    """A context manager holding ``out``/.lock (created atomically) for this process."""

    def __init__(self, out: Path) -> None:
        self.path = Path(out) / ".lock"

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = self._holder()
                if pid is not None and pid != os.getpid() and pid_alive(pid):
                    raise ConfigError(f"{self.path.parent} is in use by another training run "
                                      f"(pid {pid}); wait for it, stop it, or pass another "
                                      f"--out") from None
                self.path.unlink(missing_ok=True)  # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n")
            return self
        raise ConfigError(f"{self.path}: could not take the lock; remove it if no run is going")

    def __exit__(self, *exc: object) -> None:
        if self._holder() == os.getpid():
            self.path.unlink(missing_ok=True)

    def _holder(self) -> int | None:
        try:
            return int(self.path.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return None


__all__ = ["RunLock", "pid_alive"]
