"""Run every fault and attack test of issue 12 and print the table (fault, outcome, data lost).

    PYTHONPATH=. python -m bench faults          # ~7 min on 2 busy cores
    PYTHONPATH=. python -m bench faults -k end   # the rows whose test id contains "end"

Each row is one pytest selection (a test file and a ``-k`` expression); "ok" means every test
it selects passed. The attack rows run with access control (a router process, ``acl``; the
world's router, ``world``) and without (``open``): the outcome column says what each shows;
docs/RUNTIME.md, "Trust model", has the same table.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ROBUST, HOSTILE = "tests/robust/test_robust.py", "tests/robust/test_hostile.py"
ROWS = [
    (ROBUST, "dead_host", "agent host SIGKILL mid-run", "run finishes, absent counted",
     "its actions"),
    (ROBUST, "world_is_killed", "world SIGKILL mid-run", "recorder finishes file, exits",
     "rest of run"),
    (ROBUST, "stray_liveliness", "stray id token", "not present, stray logged", "none"),
    (ROBUST, "second_host", "duplicate host / world / other N", "refused, exit 2", "none"),
    (ROBUST, "check_fails", "swarm --check divergence", "FAIL, exit 1", "none"),
    (ROBUST, "flipped_byte", "flipped byte in chunk 1", "other chunks read", "that chunk"),
    (ROBUST, "agent_rejects", "forged future/duplicate/bad inputs", "rejected, counted", "none"),
    (ROBUST, "policy_exception", "policy raises", "policy_error, not late", "that action"),
    (ROBUST, "connecting_to_nothing", "--connect to nothing", "one line, exit 2, ~3 s", "none"),
    (ROBUST, "user_errors", "bad flags and paths", "one line, exit 2", "none"),
    (ROBUST, "damaged_checkpoints", "damaged checkpoint", "one line, exit 2", "none"),
    (HOSTILE, "outsiders", "no/wrong credentials, 0644 file", "refused at connect", "none"),
    (HOSTILE, "recorder_puts_nothing", "recorder puts action/obs/end", "acl: none arrives",
     "none"),
    (HOSTILE, "action_as_another", "(a) action as another agent", "acl refused; open dup",
     "none"),
    (HOSTILE, "outbox_as_another", "(b) outbox as another (2-el, relay)", "acl refused; open dup",
     "none"),
    (HOSTILE, "straight_to_an_agent", "(c) obs/inbox past the radio", "acl refused; open dup",
     "none"),
    (HOSTILE, "recurrent_agent", "(d) future step to a GRNN", "acl refused; open rejected",
     "none"),
    (HOSTILE, "fake_world_end", "(e) fake world/end", "acl refused; open rejected", "none"),
    (HOSTILE, "own_bad_outbox", "host's own 2-element outbox", "only its messages dropped",
     "its messages"),
    (HOSTILE, "win_without", "forged next step, no ACL", "believed: trajectory off",
     "integrity"),
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-k", default=None, help="only rows whose selection contains this")
    args = ap.parse_args(argv)
    print(f"{'fault':<36} {'outcome':<30} {'data lost':<12} result")
    bad = 0
    for path, key, fault, outcome, lost in ROWS:
        if args.k and args.k not in key:
            continue
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            str(ROOT / path), "-k", key], cwd=ROOT, capture_output=True,
                           text=True)
        ok = r.returncode == 0
        bad += not ok
        print(f"{fault:<36} {outcome:<30} {lost:<12} {'ok' if ok else 'FAILED'}", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
