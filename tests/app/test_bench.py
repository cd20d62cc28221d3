"""bench/'s one entry point: ``python -m bench`` lists every script of perf/, studies/ and
tools/, runs one by its name (old ``bench_`` names too), and no script patches ``sys.path``."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _bench(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


def test_the_list_names_every_script_of_every_group():
    listed = _bench()
    assert listed.returncode == 0, listed.stderr
    names = set(re.findall(r"^  (\w+) ", listed.stdout, re.M))
    on_disk = {p.stem for g in ("perf", "studies", "tools") for p in (ROOT / "bench" / g).iterdir()
               if p.suffix in (".py", ".sh") and not p.name.startswith("_")}
    assert on_disk <= names and {"rollout", "radio_experiments", "check_cards", "lies"} <= names


def test_a_script_runs_as_a_module_by_its_name_and_its_old_name():
    for name in ("rollout", "bench_rollout"):
        got = _bench(name, "--help")
        assert got.returncode == 0 and "--steps" in got.stdout, got.stderr
    missing = _bench("no_such_script")
    assert missing.returncode == 2 and "no script 'no_such_script'" in missing.stderr


def test_no_bench_script_patches_sys_path():
    patched = [str(p.relative_to(ROOT)) for p in (ROOT / "bench").rglob("*.py")
               if "sys.path.insert" in p.read_text() or "sys.path.append" in p.read_text()]
    assert patched == []
