"""scripts/setup.sh, run for real by bash with stand-ins for what it drives (the venv's python,
dpkg-query, apt-get, sudo), each logging how it was called: torch comes first, alone, from
$TORCH_INDEX (PyTorch's CPU index by default) with a short timeout and no retries, and when
that fails from pip's configured index; then vgai[dev] at the versions of constraints.txt;
missing Mesa packages are installed with apt-get, present ones are not."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TORCH = next(ln for ln in (ROOT / "constraints.txt").read_text().splitlines()
             if ln.startswith("torch=="))


def _stub(path: Path, body: str) -> None:
    path.write_text("#!/usr/bin/env bash\n" + body)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)


def _run(tmp: Path, *, index_fails: bool, missing: str = "", torch_index: str | None = None
         ) -> tuple[subprocess.CompletedProcess, list[list[str]], list[list[str]]]:
    """setup.sh in a copy of the repository's files; returns (result, pip calls, apt calls)."""
    repo, bin_ = tmp / "repo", tmp / "bin"
    (repo / "scripts").mkdir(parents=True)
    (repo / ".venv" / "bin").mkdir(parents=True)
    bin_.mkdir()
    shutil.copy(ROOT / "scripts" / "setup.sh", repo / "scripts")
    shutil.copy(ROOT / "constraints.txt", repo)
    calls, apt = tmp / "pip.log", tmp / "apt.log"
    # The venv's python: `python -m pip ...` logged; an install from an --index-url fails when
    # the index is to be unreachable (as pip does, exit 1).
    _stub(repo / ".venv" / "bin" / "python",
          f'echo "$*" >> {calls}\n'
          f'if [ "{int(index_fails)}" = 1 ] && [[ " $* " == *" --index-url "* ]]; then\n'
          '  echo "ERROR: Could not find a version that satisfies the requirement" >&2; exit 1\n'
          'fi\n')
    _stub(bin_ / "dpkg-query",
          f'case " {missing} " in *" ${{@: -1}} "*) exit 1;; esac\n'
          'echo "install ok installed"\n')
    _stub(bin_ / "apt-get", f'echo "$*" >> {apt}\n')
    _stub(bin_ / "sudo", '"$@"\n')
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "TORCH_INDEX"))}
    env["PATH"] = f"{bin_}{os.pathsep}{env['PATH']}"
    if torch_index is not None:
        env["TORCH_INDEX"] = torch_index
    r = subprocess.run(["bash", "scripts/setup.sh"], cwd=repo, env=env, capture_output=True,
                       text=True, timeout=60)
    read = lambda p: [ln.split() for ln in p.read_text().splitlines()] if p.exists() else []  # noqa: E731
    return r, read(calls), read(apt)


def _torch_calls(pip: list[list[str]]) -> list[list[str]]:
    return [c for c in pip if TORCH in c]


@pytest.mark.parametrize("index", [None, "http://127.0.0.1:9/mirror/cpu"])
def test_cpu_index_reachable_no_fallback(tmp_path, index):
    r, pip, apt = _run(tmp_path, index_fails=False, torch_index=index)
    assert r.returncode == 0, r.stderr
    (first,) = _torch_calls(pip)
    want = index or "https://download.pytorch.org/whl/cpu"
    assert first[first.index("--index-url") + 1] == want
    assert {"--no-deps", "--timeout", "--retries"} <= set(first)
    assert first[first.index("--timeout") + 1] == "10"
    assert first[first.index("--retries") + 1] == "0"
    assert "using pip's configured index" not in r.stdout
    assert " ".join(pip[-1]).endswith("-c constraints.txt -e .[dev]")  # vgai last, pinned
    assert pip.index(first) == len(pip) - 2  # torch alone, just before
    assert apt == []  # every Mesa package present: no apt-get


def test_unreachable_cpu_index_falls_back_to_the_configured_index(tmp_path):
    r, pip, _ = _run(tmp_path, index_fails=True, torch_index="http://127.0.0.1:9/none")
    assert r.returncode == 0, r.stderr
    first, fallback = _torch_calls(pip)
    assert "--index-url" in first and "--index-url" not in fallback
    assert "--no-deps" in fallback
    assert (f"setup: http://127.0.0.1:9/none unreachable or without {TORCH}; using pip's "
            "configured index") in r.stdout
    assert " ".join(pip[-1]).endswith("-c constraints.txt -e .[dev]")


def test_missing_mesa_packages_are_installed(tmp_path):
    r, _, apt = _run(tmp_path, index_fails=False, missing="libosmesa6 libegl1")
    assert r.returncode == 0, r.stderr
    assert "update" in apt[0]
    (install,) = [c for c in apt if "install" in c]
    assert install[-2:] == ["libegl1", "libosmesa6"]
    assert "setup: installing system packages: libegl1 libosmesa6" in r.stdout
