"""The locks install what pyproject.toml declares, with the CPU build of torch and no CUDA."""

from __future__ import annotations

import re

import pytest

from tests.helpers import ROOT

tomllib = pytest.importorskip("tomllib")  # Python 3.11+; the locks are made with 3.11

PIN = re.compile(r"^([A-Za-z0-9_.-]+)==(\S+)$")


def pins(lock: str) -> dict[str, str]:
    lines = (ROOT / lock).read_text().splitlines()
    found = (PIN.match(line) for line in lines)
    return {m[1].lower().replace("_", "-"): m[2] for m in found if m}


def declared(requirements: list[str]) -> set[str]:
    return {re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0].lower() for r in requirements}


def test_locks_pin_every_declared_dependency():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime, dev = pins("requirements.lock"), pins("requirements-dev.lock")
    assert declared(project["dependencies"]) <= set(runtime)
    assert declared(project["optional-dependencies"]["dev"]) <= set(dev)
    assert {name: dev[name] for name in runtime} == runtime  # dev = runtime + test tools


def test_the_dev_lock_installs_the_cluster_extra():
    """CI's install (requirements-dev.lock) holds Dask distributed, so the cluster tests run."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    dev = pins("requirements-dev.lock")
    assert declared(project["optional-dependencies"]["cluster"]) <= set(dev)
    assert "distributed" in dev


def test_locks_take_the_cpu_build_of_torch():
    for lock in ("requirements.lock", "requirements-dev.lock"):
        assert pins(lock)["torch"] == "2.13.0+cpu", lock
        assert not [name for name in pins(lock) if name.startswith(("nvidia-", "triton"))], lock
