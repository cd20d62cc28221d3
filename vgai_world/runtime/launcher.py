"""A whole run's processes on this machine, started, watched and collected: the world (the
router), a recorder and a live viewer if asked, and the agent hosts (``vgai swarm``).

The caller builds the command lines (``SwarmCommands``: ``vgai_command`` and friends); here
they are started in the order the run needs (the world first, as the router; the recorder and
the viewer subscribed before any agent, so before step 0), the world is waited for while dead
hosts are noted (or stop the run with ``fail_fast``), and afterwards the rest is given time to
exit by itself before ``stop_all`` ends whatever is left, pass or fail.
"""

from __future__ import annotations

import logging
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from vgai_world.runtime.processes import stop_all

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SwarmCommands:
    """The command lines of one run's processes."""

    world: list[str]
    hosts: list[list[str]]
    """One command line per agent host."""
    labels: list[str]
    """Per host, how logs name it (its agents, ``a:b``)."""
    record: list[str] | None = None
    record_to: Path | None = None
    """The recorder's output file (logged when it starts)."""
    viz: list[str] | None = None


def launch(cmds: SwarmCommands, out: Path, limit: float, fail_fast: bool = False
           ) -> tuple[int, list[dict]]:
    """Start world, recorder, live viewer and hosts, wait for the world (up to ``limit``
    seconds); (exit status, dead hosts). The recorder writes ``out/recorder.log``, the viewer
    ``out/viz.ready`` once it is subscribed."""
    procs: list[subprocess.Popen] = []
    dead: list[dict] = []
    t_start = time.monotonic()
    try:
        world = subprocess.Popen(cmds.world, stdout=subprocess.DEVNULL)
        procs.append(world)
        recorder = viz = None
        rec_log = out / "recorder.log"
        if cmds.record is not None:
            # its report table and any error go to a file, shown after the run (or when it
            # fails), keeping --json's stdout a single document
            with open(rec_log, "wb") as f:
                recorder = subprocess.Popen(cmds.record, stdout=f, stderr=subprocess.STDOUT)
            log.info("recording to %s", cmds.record_to)
        if cmds.viz is not None:  # subscribed before the agents start, so before step 0
            viz = subprocess.Popen(cmds.viz, stdout=sys.stderr)
            procs.append(viz)
            if not _wait_ready(viz, out / "viz.ready", "the live viewer"):
                return 1, dead
        hostp = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL) for cmd in cmds.hosts]
        labels = {p.pid: label for p, label in zip(hostp, cmds.labels, strict=True)}
        procs += hostp + ([recorder] if recorder is not None else [])
        rc = _supervise(world, hostp, labels, recorder, rec_log, dead, t_start, limit,
                        fail_fast)
        if rc != 0:
            return rc, dead
        _wait_children(recorder, rec_log, viz, hostp, labels)
        return 0, dead
    finally:
        stop_all(procs)


def _wait_ready(proc: subprocess.Popen, ready: Path, what: str, log_file: Path | None = None
                ) -> bool:
    """Wait (up to 60 s) for ``proc``'s ready file; False, logged, if it exits or is slow."""
    t_ready = time.monotonic() + 60
    while not ready.exists() and proc.poll() is None and time.monotonic() < t_ready:
        time.sleep(0.05)  # poll the ready file until its deadline
    if not ready.exists():
        log.error("%s did not start (status %s): %s", what, proc.poll(),
                  _last_line(log_file) if log_file is not None else "see its output above")
        return False
    return True


def _supervise(world: subprocess.Popen, hostp: list[subprocess.Popen], labels: dict[int, str],
               recorder: subprocess.Popen | None, rec_log: Path, dead: list[dict],
               t_start: float, limit: float, fail_fast: bool) -> int:
    """Wait for the world to finish; the world's exit status, or 1 if the recorder fails, an
    agent host dies under ``fail_fast``, or it takes over ``limit`` seconds. Without
    ``fail_fast`` a dead host is noted in ``dead`` and the run goes on (the world gives its
    agents the fallback)."""
    t_end = time.monotonic() + limit
    while True:
        try:
            rc = world.wait(timeout=0.2)
            break
        except subprocess.TimeoutExpired:
            pass
        for p in hostp:
            if p.poll() not in (None, 0) and all(d["pid"] != p.pid for d in dead):
                dead.append({"ids": labels[p.pid], "status": p.returncode, "pid": p.pid,
                             "at_s": time.monotonic() - t_start})
                if fail_fast:
                    log.error("agent host %s exited with status %s; stopping the run "
                              "(--fail-fast)", labels[p.pid], p.returncode)
                    return 1
                log.error("agent host %s exited with status %s; the world gives its agents "
                          "the fallback (counted absent) and the run goes on", labels[p.pid],
                          p.returncode)
        if recorder is not None and recorder.poll() not in (None, 0):
            log.error("the recorder failed (status %d): %s", recorder.returncode,
                      _last_line(rec_log))
            return 1
        if time.monotonic() > t_end:
            log.error("the world did not finish within %.0f s; stopping the run", limit)
            return 1
    if rc != 0:
        log.error("the world process exited with status %d", rc)
    return rc


def _wait_children(recorder: subprocess.Popen | None, rec_log: Path,
                   viz: subprocess.Popen | None, hostp: list[subprocess.Popen],
                   labels: dict[int, str]) -> None:
    """After the world: let the recorder, the live viewer and the agent hosts exit by themselves
    (the caller's stop_all ends whatever is left); the recorder's report goes to stderr."""
    if recorder is not None:
        try:
            if recorder.wait(timeout=30) != 0:
                log.warning("the recorder exited with status %d: %s", recorder.returncode,
                            _last_line(rec_log))
        except subprocess.TimeoutExpired:
            log.warning("the recorder is still running 30 s after the run; stopping it")
            stop_all([recorder], grace=10)
        sys.stderr.write(rec_log.read_text(errors="replace"))
    if viz is not None:
        try:
            viz.wait(timeout=30)
        except subprocess.TimeoutExpired:
            log.warning("the live viewer is still running 30 s after the run; stopping it")
    for p in hostp:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            log.warning("agent host %s did not exit after the run; terminating it",
                        labels[p.pid])


def _last_line(path: Path) -> str:
    """The last non-empty line of a child's log: its one-line error, if it printed one."""
    try:
        lines = [s for s in path.read_text(errors="replace").splitlines() if s.strip()]
    except OSError:
        return f"(no {path})"
    return lines[-1] if lines else "(no output)"

