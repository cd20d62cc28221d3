"""Run every fault and attack test of issue 12 and print the table (fault, outcome, data lost).

    PYTHONPATH=. python bench/faults.py          # ~3 min on 2 busy cores
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROWS = [
    ("dead_host", "agent host SIGKILL mid-run", "run finishes, absent counted", "its actions"),
    ("stray_liveliness", "stray id token", "not present, stray logged", "none"),
    ("second_host", "duplicate host / world / other N", "refused, exit 2", "none"),
    ("check_fails", "swarm --check divergence", "FAIL, exit 1", "none"),
    ("flipped_byte", "flipped byte in chunk 1", "other chunks read", "that chunk"),
    ("agent_rejects", "forged future/duplicate/bad inputs", "rejected, counted", "none"),
    ("user_errors", "bad flags and paths", "one line, exit 2", "none"),
    ("damaged_checkpoints", "damaged checkpoint", "one line, exit 2", "none"),
]


def main() -> int:
    print(f"{'fault':<36} {'outcome':<30} {'data lost':<12} result")
    bad = 0
    for key, fault, outcome, lost in ROWS:
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            str(ROOT / "tests/robust/test_robust.py"), "-k", key],
                           cwd=ROOT, capture_output=True, text=True)
        ok = r.returncode == 0
        bad += not ok
        print(f"{fault:<36} {outcome:<30} {lost:<12} {'ok' if ok else 'FAILED'}", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
