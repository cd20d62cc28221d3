"""A drawing process of a ``SwarmRenderer`` (``draw_process.DrawWorker``): ``python -m
vgai_world.render.draw_worker FD``, FD one end of a socket pair.

Protocol (``multiprocessing.connection`` messages on FD): first ``(n, RenderConfig fields,
frame file, frame shape)`` (the frame: a uint8 file the parent maps too, in /dev/shm); then
per chunk ``(positions, agents, base, (row0, row1))``, answered with None once the chunk's
strips are in the frame's rows row0:row1, or with the error's text; ``None`` (or the parent's
end closing) ends the process.
"""

from __future__ import annotations

import sys
from multiprocessing.connection import Connection

import numpy as np


def main(fd: int) -> int:
    from vgai_world.render.renderer import RenderConfig, SwarmRenderer

    conn = Connection(fd)
    n, rc, path, shape = conn.recv()
    frame = np.memmap(path, np.uint8, mode="r+", shape=tuple(shape))
    try:
        r = SwarmRenderer(n, RenderConfig(**rc), threads=1)
    except Exception as e:  # noqa: BLE001 - every reply reports it
        r, failed = None, f"drawing process: {type(e).__name__}: {e}"
    try:
        while True:
            try:
                job = conn.recv()
            except (EOFError, OSError):
                break
            if job is None:
                break
            if r is None:
                conn.send(failed)
                continue
            p, agents, base, (a, b) = job
            try:
                r.draw_chunk(p, agents, base, frame[a:b])
                conn.send(None)
            except Exception as e:  # noqa: BLE001 - the parent raises it
                conn.send(f"drawing process: {type(e).__name__}: {e}")
    finally:
        if r is not None:
            r.close()
        del frame
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1])))
