"""Every bad input is one line on stderr and exit status 2 before any work starts (issue 32).

Each case runs the real command line in a subprocess. "Before work starts" is checked where
the work would be long: an evaluation that would run and only then fail to save, or a run
whose records would take more memory than the machine has, is refused in seconds.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def vgai(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("argv, why", [
    # 1e12 steps: an integer in scientific notation, refused by the memory estimate
    (["eval", "--controller", "local", "--steps", "1e12"], "GiB of per-step states"),
    (["eval", "--controller", "local", "--n", "1e8"], "needs ~"),
    (["swarm", "--n", "1e8"], "needs ~"),
    (["eval", "--controller", "local", "--n", "2.5"], "--n: '2.5': use a whole number"),
    (["eval", "--controller", "local", "--link-model", "pathloss.exponent=nan"],
     "pathloss.exponent='nan': use a number"),
    (["eval", "--controller", "local", "--link-model", "delay.enabled=no"],
     "delay.enabled='no': use true or false"),
    (["eval", "--controller", "local", "--link-model", "delay.enabled=1"],
     "delay.enabled=1: use true or false"),
    (["eval", "--controller", "local", "--seeds", "0:200", "--save", "/proc/nope"],
     "--save /proc/nope: cannot write in"),
    (["record", "--run", "r", "--out", "/proc/nope/run.mcap"], "--out /proc/nope"),
    (["record", "--run", "r", "--flush-every", "0"], "--flush-every: '0': use a number > 0"),
    (["record", "--run", "r", "--chunk-size", "-1"], "--chunk-size: '-1'"),
    (["swarm", "--atol", "-1"], "--atol: '-1': use a finite number >= 0"),
    (["replay", "x.mcap", "--atol", "nan"], "--atol: 'nan': use a finite number >= 0"),
    (["eval", "--controller", "local", "--loss", "nan"], "loss=nan"),
    (["swarm", "--deadline", "inf"], "deadline=inf"),
    (["eval", "--no-such-flag"], "unrecognized arguments: --no-such-flag"),
])
def test_bad_input_is_one_line_exit_2_before_work(argv, why):
    t0 = time.monotonic()
    out = vgai(*argv)
    took = time.monotonic() - t0
    lines = out.stderr.splitlines()
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert len(lines) == 1 and why in lines[0], out.stderr[-3000:]
    assert "Traceback" not in out.stderr and out.stdout == "", out.stdout[-1000:]
    assert took < 60, f"{argv}: refused only after {took:.0f} s (work ran first)"
