"""A plain (non-editable) install carries the model, the shipped scenarios, sweeps and suites:
build the wheel, unpack it into a folder of its own, and from outside the repository fly
``identify``, the ``small`` sweep and ``bench`` by name, and run the README's Python block."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


# Slow (about 90 s, most of it numba compiling every kernel again: its cache is keyed by the
# source files' paths, and the unpacked wheel's are new), so out of the default run; `pytest -m
# slow` runs it, and the README's fresh-clone commands exercise the editable install every time.
@pytest.mark.slow
def test_wheel_runs_a_shipped_scenario_by_name_from_outside_the_repository(tmp_path):
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(wheels)], check=True, cwd=tmp_path, capture_output=True)
    (wheel,) = wheels.glob("quadadapt-*.whl")
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    names = zipfile.ZipFile(wheel).namelist()
    assert "quadadapt/models/quadrotor/quadrotor.xml" in names and "quadadapt/scenarios/identify.yaml" in names
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "quadadapt", *args], cwd=elsewhere, env=env, capture_output=True,
                              text=True, timeout=300)

    where = subprocess.run([sys.executable, "-c", "import quadadapt; print(quadadapt.__file__)"], cwd=elsewhere, env=env,
                           capture_output=True, text=True, check=True).stdout
    assert where.startswith(str(site)), where
    listed = cli("scenarios")
    assert listed.returncode == 0 and "identify" in listed.stdout
    flown = cli("run", "identify", "--out", "run")
    assert flown.returncode == 0, flown.stderr
    summary = json.loads((elsewhere / "run" / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert (elsewhere / "run" / "recording.rrd").is_file()
    assert "small" in listed.stdout and "quadadapt sweep NAME" in listed.stdout

    swept = cli("sweep", "small", "--out", "sweep")
    assert swept.returncode == 0, swept.stderr
    assert (elsewhere / "sweep" / "results.csv").read_text().count("\n") == 7  # a header and six flights

    benched = cli("bench", "identify", "--duration", "0.5", "--rounds", "1", "--json", "out/bench.json")
    assert benched.returncode == 0, benched.stderr
    report = json.loads((elsewhere / "out" / "bench.json").read_text())
    assert [r["scenario"] for r in report["results"]] == ["identify"]

    # The README's Python block, against the installed package (its checker from tests/, which
    # comes after the unpacked wheel on the path).
    block = ("import sys; sys.path.append(sys.argv[1])\n"
             "from test_readme import PYTHON_BLOCKS, check, with_checks\n"
             "assert PYTHON_BLOCKS\n"
             "for b in PYTHON_BLOCKS:\n"
             "    exec(compile(with_checks(b), 'README.md', 'exec'), {'check': check})\n"
             "import quadadapt; assert quadadapt.__file__.startswith(sys.argv[2]), quadadapt.__file__\n")
    readme = subprocess.run([sys.executable, "-c", block, str(REPO / "tests"), str(site)], cwd=elsewhere, env=env,
                            capture_output=True, text=True, timeout=300)
    assert readme.returncode == 0, readme.stderr
