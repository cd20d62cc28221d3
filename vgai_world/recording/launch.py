"""Start ``vgai record`` as a child process next to a run (what ``vgai swarm --record`` does).

    with RecorderProcess(run, "tcp/127.0.0.1:7447", Path("recordings/r1/run.mcap"),
                         config=cfg.to_dict(), log=out / "recorder.log") as rec:
        ...  # start the world with --wait-recorder true, then the agents; wait for the world
    print(rec.report_text)

On leaving the block the recorder is given ``finish_timeout`` seconds to stop by itself (it does
after the world's ``end`` message); otherwise it gets SIGTERM, which finishes the file, and only
then SIGKILL. ``wait_ready`` blocks until it is subscribed (its ready file exists).
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from vgai_world.runtime.command_line import vgai_command
from vgai_world.runtime.processes import stop_all

log = logging.getLogger(__name__)


def recorder_argv(run: str, connect: str, out: Path, config: dict[str, Any] | None = None,
                  ready_file: Path | None = None, timeout: float | None = None,
                  verbose: bool | None = None, credentials: Path | None = None,
                  connect_timeout: float | None = None) -> list[str]:
    """The ``python -m vgai record`` command line (``vgai_command``); ``credentials``: the
    recorder's file for an access-controlled router; ``connect_timeout``: how long to wait
    for a router that is still starting."""
    return vgai_command("record", run=run, connect=connect, out=out,
                        config=None if config is None else json.dumps(config),
                        ready_file=ready_file, timeout=timeout, verbose=verbose,
                        credentials=credentials, connect_timeout=connect_timeout)


class RecorderProcess:
    """A ``vgai record`` child process; a context manager that never leaves it running."""

    def __init__(self, run: str, connect: str, out: Path, config: dict[str, Any] | None = None,
                 log: Path | None = None, finish_timeout: float = 30.0,
                 timeout: float | None = None) -> None:
        self.out, self.log_path, self.finish_timeout = Path(out), log, finish_timeout
        self._tmp = tempfile.TemporaryDirectory(prefix="vgai-rec-")
        self.ready_file = Path(self._tmp.name) / "ready"
        self.argv = recorder_argv(run, connect, self.out, config, self.ready_file, timeout)
        self.proc: subprocess.Popen | None = None
        self.returncode: int | None = None

    def __enter__(self) -> RecorderProcess:
        logf = open(self.log_path, "wb") if self.log_path else subprocess.DEVNULL
        try:
            self.proc = subprocess.Popen(self.argv,
                                         stdout=logf, stderr=subprocess.STDOUT,
                                         env=dict(os.environ, OMP_NUM_THREADS="1"))
        finally:
            if self.log_path:
                logf.close()  # type: ignore[union-attr]
        return self

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Until the recorder is subscribed; RuntimeError if it died, TimeoutError if slow."""
        assert self.proc is not None
        t_end = time.monotonic() + timeout
        while not self.ready_file.exists():
            if self.proc.poll() is not None:
                raise RuntimeError(f"vgai record exited with {self.proc.returncode} before it was "
                                   f"ready; see {self.log_path or 'its output'}")
            if time.monotonic() > t_end:
                raise TimeoutError(f"vgai record not subscribed within {timeout:g} s")
            time.sleep(0.05)  # poll the ready file until the deadline

    def __exit__(self, *exc: object) -> None:
        p = self.proc
        if p is None:
            return
        # SIGTERM makes the recorder finish its file (self.out) before it exits
        (self.returncode,) = stop_all([p], grace=30, wait_first=self.finish_timeout)
        self._tmp.cleanup()

    @property
    def report_text(self) -> str:
        """The recorder's closing lines (its received-vs-reported table), if it logged to a file."""
        if not self.log_path or not Path(self.log_path).exists():
            return ""
        lines = Path(self.log_path).read_text(errors="replace").splitlines()
        start = next((k for k, s in enumerate(lines) if s.startswith("recorded ")), len(lines))
        return "\n".join(lines[start:])


__all__ = ["RecorderProcess", "recorder_argv"]
