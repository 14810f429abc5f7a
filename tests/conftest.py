"""Shared fixtures: specs, derived models and random states."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

from modelgen.spec import load_spec
from tests.helpers import SHIPPED, SHIPPED_URDF, TEST_SPECS, spec_path

# compiled libraries of the test session go to a cache of its own, never the user's (set
# before forcectrl is used; notebooks run in kernels that inherit the environment)
# FORCECTRL_TEST_CACHE=DIR opts into a persistent one for local runs (a second run then
# compiles nothing); CI leaves it unset and starts from nothing
_KEEP = os.environ.get("FORCECTRL_TEST_CACHE")
_CACHE = _KEEP or tempfile.mkdtemp(prefix="forcectrl-test-cache-")
os.environ["FORCECTRL_CACHE"] = _CACHE
if not _KEEP:
    atexit.register(shutil.rmtree, _CACHE, True)











@pytest.fixture(scope="session")
def test_arms(tmp_path_factory):
    """Generated folders of the test arms (TEST_SPECS), made on first use, shared by the
    session."""
    from modelgen.emit import generate
    from modelgen.robot import load_robot

    made: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in made:
            out = tmp_path_factory.mktemp(name) / name
            generate(load_robot(spec_path(name)), out)
            made[name] = out
        return made[name]

    return get


@pytest.fixture(scope="session")
def specs():
    return {name: load_spec(spec_path(name)) for name in [*SHIPPED, *TEST_SPECS]
            if name not in SHIPPED_URDF}




def _missing(marker: str) -> str | None:
    """Why the tests marked ``marker`` cannot run here, or None when they can."""
    import importlib.util
    import shutil

    if marker == "needs_cc":
        return None if (shutil.which("cc") or shutil.which("gcc")) else "no C compiler (gcc)"
    if marker == "needs_arm":
        tools = ("arm-none-eabi-gcc", "qemu-system-arm")
        gone = [t for t in tools if shutil.which(t) is None]
        return (f"{', '.join(gone)} missing: apt-get install gcc-arm-none-eabi "
                f"libnewlib-arm-none-eabi qemu-system-arm") if gone else None
    if marker == "needs_mujoco":
        return None if importlib.util.find_spec("mujoco") else "the mujoco wheel is missing"
    if marker == "needs_browser":
        if os.environ.get("CI"):  # .ci/run installs chromium: missing there is a failure
            return None
        if importlib.util.find_spec("playwright") is None:
            return "playwright is missing (the test extra)"
        return None if shutil.which("chromium") else "no chromium: apt-get install chromium"
    return None


def pytest_collection_modifyitems(config, items):
    """Tests marked ``needs_cc``, ``needs_arm``, ``needs_mujoco`` or ``needs_browser`` skip,
    saying why, where the tool is missing (a browser missing under CI fails instead)."""
    for item in items:
        for name in ("needs_cc", "needs_arm", "needs_mujoco", "needs_browser"):
            if item.get_closest_marker(name) is not None:
                why = _missing(name)
                if why is not None:
                    item.add_marker(pytest.mark.skip(reason=why))
