"""A run folder: everything one flight leaves behind.

``summary.json``, ``flight.npz`` (the log as named numpy columns, no pickle), ``recording.rrd``
(when logging.rerun is on), ``scenario.yaml`` (the scenario with every default resolved) and
``model.xml`` (the compiled true vehicle).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from quadadapt.scenario import Scenario, dump_scenario
from quadadapt.sim.flight import Flight, FlightResult
from quadadapt.results.summary import build_summary

SUMMARY, LOG, RECORDING, SCENARIO, MODEL = "summary.json", "flight.npz", "recording.rrd", "scenario.yaml", "model.xml"


def write_run_folder(result: FlightResult, out_dir: str | Path) -> dict[str, Any]:
    """Write a finished (or diverged) flight to ``out_dir``; returns its summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / SCENARIO).write_text(dump_scenario(result.scenario))
    (out / MODEL).write_text(result.vehicle.to_xml())
    np.savez_compressed(out / LOG, **result.log)
    summary = build_summary(result)
    files = {"log": LOG, "scenario": SCENARIO, "model": MODEL}
    if result.scenario.logging.rerun:
        from quadadapt.results.recording import write_recording  # rerun is imported only when a recording is made

        write_recording(result, out / RECORDING)
        files["recording"] = RECORDING
    summary["files"] = files
    (out / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def run_scenario(scenario: Scenario, out_dir: str | Path, progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fly a scenario and write its run folder; ``progress(t_s)`` is called about once per
    simulated second."""
    return write_run_folder(Flight(scenario).run(progress), out_dir)


def load_log(run_dir: str | Path) -> dict[str, np.ndarray]:
    with np.load(Path(run_dir) / LOG, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}
