"""Reproducible installs: constraints.txt pins every dependency pyproject.toml names (runtime,
[viz] and [dev]) to one exact version inside pyproject's range, and the environment the tests
run in has those versions (what scripts/setup.sh and the Dockerfile install)."""

from __future__ import annotations

import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]


def _pins() -> dict[str, str]:
    pins = {}
    for ln in (ROOT / "constraints.txt").read_text().splitlines():
        ln = ln.split("#")[0].strip()
        if ln:
            name, _, v = ln.partition("==")
            assert v and name, f"constraints.txt: {ln!r} is not an exact pin"
            pins[canonicalize_name(name)] = v
    return pins


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"]]
    for extra in project["optional-dependencies"].values():
        reqs += [Requirement(r) for r in extra if not r.startswith(project["name"] + "[")]
    return reqs


def test_every_dependency_is_pinned_inside_its_range():
    pins = _pins()
    for req in _requirements():
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is not pinned in constraints.txt"
        assert req.specifier.contains(pins[name], prereleases=True), (str(req), pins[name])


def test_the_installed_versions_are_the_pinned_ones():
    pins = _pins()
    for req in _requirements():
        try:
            got = Version(version(req.name)).public  # 2.13.0+cpu is torch 2.13.0
        except PackageNotFoundError:
            raise AssertionError(f"{req.name} is not installed (scripts/setup.sh)") from None
        assert got == pins[canonicalize_name(req.name)], (req.name, got)
