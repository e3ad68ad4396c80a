"""Shared fixtures. The shipped scenarios are flown once per test session and their run folders
shared, since several tests read them."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from quadadapt.cli import main

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"


@pytest.fixture(scope="session")
def shipped_runs(tmp_path_factory):
    """name → (exit code, stdout, run folder) for every shipped scenario, flown lazily."""
    root = tmp_path_factory.mktemp("runs")
    cache: dict[str, tuple[int, str, Path]] = {}

    def get(name: str):
        if name not in cache:
            out = root / name
            printed = io.StringIO()
            with contextlib.redirect_stdout(printed):
                code = main(["run", str(SCENARIO_DIR / f"{name}.yaml"), "--out", str(out)])
            cache[name] = (code, printed.getvalue(), out)
        return cache[name]

    return get


@pytest.fixture(scope="session", autouse=True)
def _no_mujoco_log_file():
    """Tests that fly through the library (not cli.main, which does the same) keep MuJoCo's
    warnings out of MUJOCO_LOG.TXT in the working folder; a flight's warnings are in its MjData."""
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    yield
    mujoco.set_mju_user_warning(previous)


# Property-based tests explore new examples on a developer's machine; in CI (CI=true) they draw
# the same examples every run, so a submission's verdict does not depend on the draw.
from hypothesis import settings as _hypothesis_settings  # noqa: E402

_hypothesis_settings.register_profile("ci", derandomize=True)
if __import__("os").environ.get("CI") == "true":
    _hypothesis_settings.load_profile("ci")
