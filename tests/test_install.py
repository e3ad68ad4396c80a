"""A plain (non-editable) install carries the model and the shipped scenarios: build the wheel,
unpack it into a folder of its own, and fly ``identify`` by name from outside the repository."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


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
