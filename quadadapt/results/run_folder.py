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
import os
import shutil
from pathlib import Path
from typing import Any, Callable

import numpy as np

from quadadapt.errors import OutputError
from quadadapt.results.outputs import check_folder_target, mark_folder
from quadadapt.scenario import Scenario, dump_scenario
from quadadapt.sim.flight import Flight, FlightResult
from quadadapt.results.summary import build_summary

SUMMARY, LOG, RECORDING, SCENARIO, MODEL = "summary.json", "flight.npz", "recording.rrd", "scenario.yaml", "model.xml"
_SUFFIX_ROOM = 40  # the temporary and old-run names add at most this many bytes


def _oserror(exc: OSError) -> str:
    return exc.strerror or str(exc).splitlines()[0]


def prepare_output(out_dir: str | Path) -> Path:
    """Check that ``out_dir`` can become a run folder and create its temporary sibling; returns
    the temporary folder. Raises :class:`OutputError` (one line) otherwise."""
    out = Path(out_dir)
    check_folder_target(out, "run")
    name = out.resolve().name
    if not name:
        raise OutputError(f"{out}: not a usable run folder name")
    try:
        limit = os.pathconf(out.resolve().parent if out.resolve().parent.exists() else "/", "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    if len(name.encode()) + _SUFFIX_ROOM > limit:
        raise OutputError(f"{out}: the folder name is too long ({len(name.encode())} bytes; at most {limit - _SUFFIX_ROOM})")
    try:
        out.resolve().parent.mkdir(parents=True, exist_ok=True)
        tmp = out.resolve().parent / f".{name}.partial-{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        probe = tmp / ".write-test"
        probe.write_bytes(b"0")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{out}: cannot write the run folder here: {_oserror(exc)}") from None
    return tmp


def _commit(tmp: Path, out: Path) -> None:
    """Move the finished temporary folder into place, replacing an earlier run."""
    out = out.resolve()
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        if old.exists():
            shutil.rmtree(old)
        out.rename(old)
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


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
        mark_folder(tmp, "run")
        check_folder_target(out, "run")  # again: the folder may have changed during the flight
        _commit(tmp, out)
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
