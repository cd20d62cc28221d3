"""`vgai train` as a user meets it: one run per --out at a time (a pid lock, stale ones taken
over), Ctrl-C saves and exits 130 and the same command resumes to the same weights, the
summary has the centralized reference row; progress bars redraw only on a terminal."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

from vgai.cli import main
from vgai_train.progress import Progress
from vgai_train.run_lock import RunLock

ROOT = Path(__file__).resolve().parents[2]
CI = ["train", "--arch", "dagnn", "--preset", "ci"]


def test_a_second_run_on_one_out_is_refused_and_a_stale_lock_taken_over(tmp_path, capsys):
    out = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out.mkdir()
        (out / ".lock").write_text(f"{holder.pid}\n")
        assert main([*CI, "--out", str(out)]) == 2
        assert f"in use by another training run (pid {holder.pid})" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
    with RunLock(out):  # the holder is gone: its lock is stale
        assert (out / ".lock").read_text().split()[0] == str(os.getpid())
    assert not (out / ".lock").exists()


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_saves_exits_130_and_the_same_command_resumes(tmp_path, ci_run):
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "vgai", *CI, "--out", str(out)]
    log = tmp_path / "train.log"
    with open(log, "wb") as f:
        # SIGINT as a terminal delivers it: a job a shell started in the background (a CI
        # runner) inherits SIGINT ignored, and Python keeps that outside the training phases
        p = subprocess.Popen(argv, cwd=ROOT, stderr=f, stdout=subprocess.DEVNULL,
                             preexec_fn=_default_sigint)
    try:
        t_end = time.monotonic() + 300
        while "phase 0 update 25/" not in log.read_text(errors="replace"):
            assert p.poll() is None and time.monotonic() < t_end, log.read_text()[-2000:]
            time.sleep(0.2)  # poll the log until training has started
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=120) == 130
    finally:
        if p.poll() is None:
            p.kill()
    text = log.read_text()
    assert "interrupted: rerun the same command to resume" in text
    assert (out / "train_state.pt").exists() and not (out / ".lock").exists()
    assert main([*CI, "--out", str(out), "--no-eval"]) == 0
    a = torch.load(out / "model.pt", weights_only=True)
    b = torch.load(ci_run / "model.pt", weights_only=True)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_summary_has_the_centralized_reference_row(ci_run):
    rows = json.loads((ci_run / "summary.json").read_text())["eval"]
    assert list(rows)[:2] == ["centralized", "local"]
    assert rows["centralized"]["aggregate"]["normalized_mean"] == 1.0


def _progress_output(tty: bool, n: int = 100) -> str:
    buf = io.StringIO()
    buf.isatty = lambda: tty  # type: ignore[method-assign]
    old, sys.stderr = sys.stderr, buf
    try:
        for _ in Progress(range(n), "job"):
            pass
    finally:
        sys.stderr = old
    return buf.getvalue()


def test_progress_redraws_in_place_only_on_a_terminal():
    piped = _progress_output(tty=False)
    assert "\r" not in piped and 10 <= len(piped.splitlines()) <= 11
    assert "\r" in _progress_output(tty=True)
