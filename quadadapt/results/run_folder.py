"""A run folder: everything one flight leaves behind, its layout declared once here.

``summary.json`` (strict JSON), ``flight.npz`` (the log as named numpy columns, no pickle),
``recording.rrd`` (when logging.rerun is on), ``scenario.yaml`` (the scenario with every default
resolved) and ``model.xml`` (the compiled true vehicle at the end of the flight, after its events).

Writing is atomic: a run is flown and written into a hidden temporary folder beside the target
(``.NAME.partial-PID``) and renamed into place when complete, replacing any earlier run there.
A folder is therefore one complete run, or one run whose summary says ``status: interrupted``
with the time it reached, never a mix of two runs. Where the output can be written is checked
before the flight starts: only an empty folder or a run folder (one that carries the marker
of :mod:`quadadapt.results.outputs`) is ever replaced; anything else is refused in one line.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Callable

import numpy as np

from quadadapt.errors import OutputError
from quadadapt.results.outputs import commit_folder, stage_folder
from quadadapt.scenario import Scenario, dump_scenario
from quadadapt.sim.flight import Flight, FlightResult
from quadadapt.results.summary import build_summary

SUMMARY, LOG, RECORDING, SCENARIO, MODEL = "summary.json", "flight.npz", "recording.rrd", "scenario.yaml", "model.xml"


def _oserror(exc: OSError) -> str:
    return exc.strerror or str(exc).splitlines()[0]


def prepare_output(out_dir: str | Path) -> Path:
    """Check that ``out_dir`` can become a run folder and create its temporary sibling; returns
    the temporary folder. Raises :class:`OutputError` (one line) otherwise."""
    return stage_folder(out_dir, "run")


def write_run_folder(result: FlightResult, out_dir: str | Path, tmp: Path | None = None) -> dict[str, Any]:
    """Write a finished, diverged or interrupted flight to ``out_dir`` (through ``tmp``, from
    :func:`prepare_output`, or a new one); returns its summary."""
    out = Path(out_dir)
    tmp = tmp if tmp is not None else prepare_output(out)
    try:
        (tmp / SCENARIO).write_text(dump_scenario(result.scenario))
        (tmp / MODEL).write_text(result.vehicle.to_xml())
        np.savez_compressed(tmp / LOG, **result.log)
        summary = build_summary(result)
        files = {"log": LOG, "scenario": SCENARIO, "model": MODEL}
        if result.scenario.logging.rerun and len(result.log["t_s"]):
            from quadadapt.results.recording import write_recording  # rerun is imported only when a recording is made

            write_recording(result, tmp / RECORDING)
            files["recording"] = RECORDING
        summary["files"] = files
        (tmp / SUMMARY).write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        commit_folder(tmp, out, "run")  # checks the target again: it may have changed during the flight
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise OutputError(f"{out}: could not write the run folder: {_oserror(exc)}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def run_scenario(scenario: Scenario, out_dir: str | Path, progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fly a scenario and write its run folder; ``progress(t_s)`` is called about once per
    simulated second. The output location is checked before the flight."""
    tmp = prepare_output(out_dir)
    try:
        result = Flight(scenario).run(progress)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return write_run_folder(result, out_dir, tmp)


def load_log(run_dir: str | Path) -> dict[str, np.ndarray]:
    with np.load(Path(run_dir) / LOG, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}
