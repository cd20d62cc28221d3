"""The parent's end of a ``SwarmRenderer``'s drawing process: ``DrawWorker`` starts ``python -m
vgai_world.render.draw_worker`` (the process's own end, and the protocol between them), sends
it the chunks of a pass and copies their strips back out of shared memory."""

from __future__ import annotations

import dataclasses
import os
import socket
import subprocess
import sys
import tempfile
from multiprocessing.connection import Connection

import numpy as np

from vgai_world.render.render_config import RenderConfig


class DrawWorker:
    """A drawing process with a renderer of its own (``python -m vgai_world.render.draw_worker``:
    its own MuJoCo, GL context and llvmpipe, so nothing of it is shared with another drawing
    thread; two threads' ``mjr_render`` calls on two contexts of one process crashed twice in
    ~100 evaluation episodes). A plain child process, not ``multiprocessing``'s spawn, which
    would import the caller's ``__main__`` again. It draws the chunks it is sent into a
    memory-mapped copy of a pass's output (in /dev/shm); ``wait`` copies its rows out and
    returns None, or the error that stopped it (a worker that died is one)."""

    def __init__(self, n: int, rc: RenderConfig, shape: tuple[int, ...]) -> None:
        shm = "/dev/shm" if os.path.isdir("/dev/shm") else None  # memory, not disk, if it can
        fd, self._path = tempfile.mkstemp(prefix="vgai-render-", suffix=".u8", dir=shm)
        os.close(fd)
        self.frame = np.memmap(self._path, np.uint8, mode="w+", shape=shape)
        mine, theirs = socket.socketpair()
        # its drawing thread rasterizes too (llvmpipe's own raster threads would oversubscribe
        # the cores the parent's are on)
        env = dict(os.environ, LP_NUM_THREADS="0")
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "vgai_world.render.draw_worker", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, env=env)
        theirs.close()
        self._conn = Connection(mine.detach())
        self._conn.send((n, dataclasses.asdict(rc), self._path, shape))
        self._rows: tuple[int, int] | None = None
        self.dead = False

    def submit(self, p: np.ndarray, agents: list[int], base: int, rows: tuple[int, int]) -> None:
        """Draw ``agents`` at row blocks from ``base``; their strips go to the pass's rows
        ``rows`` (start, stop)."""
        self._rows = rows
        try:
            self._conn.send((p, agents, base, rows))
        except OSError:  # it died since the last pass: wait() says so
            self.dead = True

    def wait(self, out: np.ndarray) -> BaseException | None:
        """The submitted chunk into ``out`` (the pass's whole output), or why not."""
        try:
            if self.dead:
                raise EOFError
            error = self._conn.recv()
        except (EOFError, OSError):
            self.dead = True
            try:
                status = self._proc.wait(timeout=5)
            except Exception:  # noqa: BLE001 - still running: say so
                status = "running"
            return RuntimeError(f"a drawing process died (exit status {status})")
        if error is None:
            a, b = self._rows
            np.copyto(out[a:b], self.frame[a:b])
            return None
        return RuntimeError(str(error))

    def close(self) -> None:
        if self._proc.poll() is None:
            try:
                self._conn.send(None)
            except OSError:
                pass
            try:
                self._proc.wait(timeout=10)
            except Exception:  # noqa: BLE001 - it does not stop: stop it
                self._proc.kill()
                self._proc.wait()
        self._conn.close()
        self.frame = None
        try:
            os.unlink(self._path)
        except OSError:
            pass
