"""A run folder: everything one flight leaves behind, its layout declared once here.

``summary.json`` (strict JSON), ``flight.npz`` (the log as named numpy columns, no pickle),
``recording.rrd`` (when logging.rerun is on), ``scenario.yaml`` (the scenario with every default
resolved) and ``model.xml`` (the compiled true vehicle at the end of the flight, after its events).

Writing is atomic: a run is flown and written into a hidden temporary folder beside the target
(``.NAME.partial-PID``) and renamed into place when complete, replacing any earlier run there.
A folder is therefore one complete run, or one run whose summary says ``status: interrupted``
with the time it reached, never a mix of two runs. Where the output can be written is checked
before the flight starts: only an empty folder or a run folder that holds nothing but a run's
own files (the rule of :mod:`quadadapt.results.outputs`) is ever replaced; anything else is
refused in one line.

Reading is defensive, for every command that reads a run folder: :func:`load_summary`,
:func:`load_log` and :func:`load_model` check each file (sizes, shapes, types; a log's declared
shapes before anything is allocated, bounded by :data:`MAX_LOG_VALUES`) and raise one
:class:`RunFolderError` line naming the folder, the file and what is wrong.
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from quadadapt.errors import QuadadaptError
from quadadapt.results.outputs import building_folder, discard_folder, keep_earlier, stage_folder
from quadadapt.config import Scenario, dump_scenario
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
    with building_folder(out_dir, "run", tmp) as tmp:
        if result.interrupted:
            keep_earlier(tmp)  # a stopped rerun goes beside the earlier run, not over it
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
    return summary  # committed on leaving the block; the target is checked again there


def run_scenario(scenario: Scenario, out_dir: str | Path, progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fly a scenario and write its run folder; ``progress(t_s)`` is called about once per
    simulated second. The output location is checked before the flight."""
    tmp = prepare_output(out_dir)
    try:
        result = Flight(scenario).run(progress)
    except BaseException:
        discard_folder(tmp)
        raise
    return write_run_folder(result, out_dir, tmp)


# --------------------------------------------------------------------------- reading
#
# Every command that reads a run folder (compare, figures, view, replay, video, export) reads it
# through the three readers below. A folder or a file that cannot be used is one
# :class:`RunFolderError` line naming the folder, the file and what is wrong; nothing is
# allocated before the sizes a file declares have been checked against the bounds here.

MAX_SUMMARY_BYTES = 16 * 2**20  # a summary is a few kB; 16 MiB leaves room for many estimators and events
MAX_MODEL_BYTES = 4 * 2**20  # model.xml is about 5 kB
MAX_LOG_VALUES = 2**28
"""The most numbers a ``flight.npz`` may hold over all its columns: 2^28 (268 million; 2 GiB as
float64). A valid scenario's log is far below it: about 100 columns (with shadows and realism)
at the 1 kHz control rate for 10 minutes is 6·10^7. Declared shapes above it are refused before
anything is allocated, so reading any log costs at most about 2 GiB, whatever its file says."""
MAX_LOG_BYTES = 8 * MAX_LOG_VALUES  # the decoded bound in bytes, and the bound on the file itself
MAX_LOG_COLUMNS = 4096
MAX_LOG_TIME_S = 1e9  # 30 years: no flight is longer; frame counts and plot ranges stay finite
_MAX_CENTRAL_DIRECTORY = 2**20  # the zip's table of members: ~100 bytes a column
_MAX_HEADER = 10_000  # bytes of one .npy header (numpy's own default bound)

# Columns of the recorder (sim/recorder.py) and the realism stage: their shape after the sample axis.
LOG_SHAPES: dict[str, tuple[int, ...]] = {
    "t_s": (), "pos_m": (3,), "vel_m_s": (3,), "quat_wxyz": (4,), "euler_rad": (3,), "nu_rad_s": (3,),
    "pos_d_m": (3,), "vel_d_m_s": (3,), "acc_d_m_s2": (3,), "eta_d_rad": (3,), "eta_d_filtered_rad": (3,),
    "nu_d_rad_s": (3,), "nu_d_dot_rad_s2": (3,), "e_rad_s": (3,), "u_n": (), "tau_cmd_nm": (3,),
    "wrench_achieved": (4,), "thrust_cmd_n": (4,), "rotor_thrust_n": (4,), "w1_hat": (3,), "w2_hat_kg_m2": (3,),
    "saturated": (), "adapting": (), "lyapunov_v": (), "nu_meas_rad_s": (3,), "pos_meas_m": (3,),
    "attitude_error_rad": (), "gyro_bias_rad_s": (3,), "wind_m_s": (3,), "true_inertia_kg_m2": (3,),
}


class RunFolderError(QuadadaptError):
    """A run folder, or a file in it, cannot be read: one line naming the folder and the file."""


def _shape_of(name: str) -> tuple[int, ...] | None:
    if name in LOG_SHAPES:
        return LOG_SHAPES[name]
    return (3,) if name.startswith("est_") and name.endswith("_kg_m2") else None


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _first_line(exc: BaseException, limit: int = 160) -> str:
    """An exception's message as one line of at most ``limit`` characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _member(run_dir: str | Path, name: str, what: str, limit: int, missing: str | None = None) -> Path:
    """The path of file ``name`` of the run folder, checked: the folder is a folder, the file a
    regular file of at most ``limit`` bytes."""
    folder = Path(run_dir)
    try:
        if not folder.exists():
            raise RunFolderError(f"{folder}: no such folder")
        if not folder.is_dir():
            raise RunFolderError(f"{folder}: is a file, not a run folder")
        path = folder / name
        if not path.exists():
            raise RunFolderError(missing or f"{folder}: no {name} ({what})")
        if not path.is_file():
            raise RunFolderError(f"{path}: is not a regular file")
        size = path.stat().st_size
    except OSError as exc:
        raise RunFolderError(f"{folder / name}: cannot be read: {_oserror(exc)}") from None
    if size > limit:
        raise RunFolderError(f"{path}: {size} bytes, more than a run folder's {name} can hold ({limit} bytes)")
    return path


# -- summary.json

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _three(ok) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, list) and len(v) == 3 and all(ok(x) for x in v)


SUMMARY_KINDS: dict[str, Callable[[Any], bool]] = {
    "text": lambda v: isinstance(v, str),
    "true or false": lambda v: isinstance(v, bool),
    "a whole number": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "a number or null": lambda v: v is None or _is_number(v),
    "three finite numbers": _three(lambda x: _is_number(x) and math.isfinite(x)),
    "three positive numbers": _three(lambda x: _is_number(x) and math.isfinite(x) and x > 0),
    "three numbers or nulls": _three(lambda x: x is None or _is_number(x)),
    "a list of texts": lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
    "an object": lambda v: isinstance(v, dict),
}

# What the readers use of a summary (results/summary.py writes it), with the kind each must be;
# an optional field is checked only where it is present.
SUMMARY_FIELDS: dict[str, tuple[str, bool]] = {
    "scenario": ("text", True), "status": ("text", True), "variant": ("text", True),
    "seed": ("a whole number", False), "expectations_passed": ("true or false", False),
    "sim_time_s": ("a number or null", True), "diverged_at_s": ("a number or null", False),
    "inertia_true_kg_m2": ("three positive numbers", True), "w1_true": ("three finite numbers", True),
    "inertia_initial_estimate_kg_m2": ("three numbers or nulls", True),
    "inertia_final_estimate_kg_m2": ("three numbers or nulls", True),
    "inertia_error_pct": ("three numbers or nulls", True),
    "offline_inertia_kg_m2": ("three numbers or nulls", True),
    "offline_inertia_error_pct": ("three numbers or nulls", True),
    "time_within_5pct_s": ("three numbers or nulls", True), "time_within_2pct_s": ("three numbers or nulls", True),
    "w1_final_estimate": ("three numbers or nulls", True),
    "w1_implied_by_inertia_estimate": ("three numbers or nulls", True),
    "position_rmse_m": ("a number or null", True), "rate_error_rms_rad_s": ("a number or null", True),
    "rotor_thrust_limit_n": ("a number or null", False),
    "excitation": ("an object", True), "excitation.not_excited": ("a list of texts", True),
    "excitation.predicted_std_pct": ("three numbers or nulls", True),
    "warnings": ("a list of texts", False), "estimators": ("an object", False),
}


def load_summary(run_dir: str | Path, fields: Iterable[str] = ()) -> dict[str, Any]:
    """The run folder's ``summary.json`` as a dict, with each of ``fields`` (names of
    :data:`SUMMARY_FIELDS`, ``a.b`` for a nested one) checked to be of its kind. Raises
    :class:`RunFolderError` (one line) otherwise."""
    path = _member(run_dir, SUMMARY, "a run folder has one", MAX_SUMMARY_BYTES,
                   missing=f"{run_dir}: not a run folder (no {SUMMARY})")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise RunFolderError(f"{path}: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise RunFolderError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise RunFolderError(f"{path}: not a summary (nested too deeply)") from None
    except OSError as exc:
        raise RunFolderError(f"{path}: cannot be read: {_oserror(exc)}") from None
    if not isinstance(data, dict):
        raise RunFolderError(f"{path}: not a quadadapt run summary: expected a JSON object, got {type(data).__name__}")
    for field in fields:
        kind, required = SUMMARY_FIELDS[field]
        value: Any = data
        for part in field.split("."):
            value = value.get(part, _ABSENT) if isinstance(value, dict) else _ABSENT
        if value is _ABSENT:
            if required:
                raise RunFolderError(f"{path}: not a quadadapt run summary: no field {field!r}")
            continue
        if not SUMMARY_KINDS[kind](value):
            raise RunFolderError(f"{path}: not a quadadapt run summary: {field!r} should be {kind}, got {_short(value)}")
    return data


_ABSENT = object()


# -- flight.npz

def _zip_directory_size(f, size: int) -> int:
    """The size the zip's end records give its central directory (both the classic record and,
    when present, the zip64 one, which zipfile prefers); read before zipfile loads that table."""
    tail_len = min(size, 22 + 65535)
    f.seek(size - tail_len)
    tail = f.read(tail_len)
    i = tail.rfind(b"PK\x05\x06")
    if i < 0 or len(tail) < i + 22:
        raise ValueError("not a zip archive (no end record)")
    cd_size = struct.unpack("<4s4H2LH", tail[i:i + 22])[5]
    if i >= 20 and tail[i - 20:i - 16] == b"PK\x06\x07":
        offset = struct.unpack("<4sLQL", tail[i - 20:i])[2]
        if offset + 56 > size:
            raise ValueError("a zip64 end record points outside the file")
        f.seek(offset)
        record = f.read(56)
        if len(record) < 56 or record[:4] != b"PK\x06\x06":
            raise ValueError("a broken zip64 end record")
        cd_size = max(cd_size, struct.unpack("<4sQ2H2L4Q", record)[8])
    return cd_size


def _npy_header(f) -> tuple[tuple[int, ...], np.dtype, int]:
    """(shape, dtype, header bytes) of the .npy stream ``f``, reading only its header."""
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(f, max_header_size=_MAX_HEADER)
    elif version in ((2, 0), (3, 0)):
        shape, _, dtype = np.lib.format.read_array_header_2_0(f, max_header_size=_MAX_HEADER)
    else:
        raise ValueError(f"unsupported .npy format version {version}")
    return tuple(shape), dtype, f.tell()


def _check_column(name: str, shape: tuple[int, ...], dtype: np.dtype) -> int:
    """The number of values of a column, after checking its kind and shape."""
    if dtype.hasobject:
        raise ValueError(f"column {name!r} holds Python objects (a pickled array); a log holds numbers only")
    if dtype.kind not in "biuf" or dtype.fields is not None or dtype.shape != ():
        raise ValueError(f"column {name!r} is of type {dtype.str}, not numbers")
    if any(d < 0 for d in shape):
        raise ValueError(f"column {name!r} declares a negative shape {shape}")
    if not 1 <= len(shape) <= 2:
        raise ValueError(f"column {name!r} has {len(shape)} dimensions (a log column has 1 or 2)")
    expected = _shape_of(name)
    if expected is not None and shape[1:] != expected:
        want = f"(samples, {expected[0]})" if expected else "(samples,)"
        raise ValueError(f"column {name!r} has shape {shape}, expected {want}")
    return math.prod(shape)


def load_log(run_dir: str | Path, require: Iterable[str] = ("t_s",), columns: Iterable[str] | None = None,
             min_samples: int = 0) -> dict[str, np.ndarray]:
    """The run folder's ``flight.npz`` as named columns (all of them, or only ``columns``).

    Checked before anything is allocated, from the .npy headers inside the zip: every member is
    a numeric array (no pickle, no objects), its declared shape matches the member's byte size,
    and the whole log declares at most :data:`MAX_LOG_VALUES` numbers. Then: every column has
    one row per sample of ``t_s``, known columns have their width, the columns of ``require``
    are there, ``t_s`` is finite and never decreases, and there are at least ``min_samples``
    samples. Raises :class:`RunFolderError` (one line) otherwise."""
    path = _member(run_dir, LOG, "a sweep flight keeps only its summary; fly it with --full-logs", MAX_LOG_BYTES + 2**20)
    require = list(dict.fromkeys(["t_s", *require]))
    wanted = None if columns is None else {"t_s", *require, *columns}
    try:
        with open(path, "rb") as raw:
            size = os.fstat(raw.fileno()).st_size
            if _zip_directory_size(raw, size) > _MAX_CENTRAL_DIRECTORY:
                raise ValueError(f"its table of members is larger than {_MAX_CENTRAL_DIRECTORY} bytes")
            raw.seek(0)
            with zipfile.ZipFile(raw) as zf:
                infos = zf.infolist()
                if len(infos) > MAX_LOG_COLUMNS:
                    raise ValueError(f"{len(infos)} members, more than a log's {MAX_LOG_COLUMNS} columns")
                shapes: dict[str, tuple[int, ...]] = {}
                total = 0
                for info in infos:
                    name = info.filename
                    if not name.endswith(".npy") or "/" in name or name[:-4] in shapes:
                        raise ValueError(f"member {name[:80]!r} is not a log column")
                    key = name[:-4]
                    with zf.open(info) as f:
                        shape, dtype, header = _npy_header(f)
                    count = _check_column(key, shape, dtype)
                    if header + count * dtype.itemsize != info.file_size:
                        raise ValueError(f"column {key!r} declares shape {shape} ({count * dtype.itemsize} bytes) "
                                         f"but its member holds {info.file_size - header} bytes")
                    total += count
                    if total > MAX_LOG_VALUES:
                        raise ValueError(f"its columns declare more than {MAX_LOG_VALUES} values, the most a flight "
                                         f"log can hold")
                    shapes[key] = shape
                missing = [c for c in require if c not in shapes]
                if missing:
                    raise ValueError(f"no column {', '.join(map(repr, missing))}")
                n = shapes["t_s"][0] if len(shapes["t_s"]) == 1 else -1
                if n < 0:
                    raise ValueError(f"column 't_s' has shape {shapes['t_s']}, expected (samples,)")
                uneven = [k for k, s in shapes.items() if s[0] != n]
                if uneven:
                    raise ValueError(f"column {uneven[0]!r} has {shapes[uneven[0]][0]} rows but 't_s' has {n} samples")
                if n < min_samples:
                    raise ValueError(f"the log holds {n} sample(s); this needs at least {min_samples}")
                log = {}
                for key in shapes:
                    if wanted is None or key in wanted:
                        with zf.open(key + ".npy") as f:
                            log[key] = np.lib.format.read_array(f, allow_pickle=False, max_header_size=_MAX_HEADER)
    except MemoryError:
        raise RunFolderError(f"{path}: not enough memory to read it") from None
    except OSError as exc:
        raise RunFolderError(f"{path}: cannot be read: {_oserror(exc)}") from None
    except (ValueError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, zlib.error,
            struct.error, RuntimeError) as exc:  # what zipfile, zlib and numpy raise on a broken file
        raise RunFolderError(f"{path}: not a readable flight log: {_first_line(exc)}") from None
    t = log["t_s"]
    if not np.all(np.abs(t) <= MAX_LOG_TIME_S) or np.any(np.diff(t) < 0):
        raise RunFolderError(f"{path}: not a readable flight log: 't_s' is not finite, increasing and within "
                             f"±{MAX_LOG_TIME_S:g} s")
    return log


# -- model.xml

# MJCF elements that read other files or expand into arbitrarily many elements or bytes when
# compiled; the vehicle model quadadapt writes uses none of them.
_MODEL_REFUSED = frozenset({"include", "replicate", "composite", "flexcomp", "flex", "mesh", "hfield", "skin", "texture",
                            "plugin", "extension", "instance", "model", "attach"})
_MAX_SIZE_ATTRIBUTE = 10_000  # <size nkey=..., nuser_geom=...>: per-element arrays allocated at compile
_MAX_MEMORY_BYTES = 2**30  # <size memory=...>: the arena MuJoCo allocates for MjData
_MEMORY_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40, "P": 2**50, "E": 2**60}


def _check_mjcf(root, path: Path) -> None:
    if root.tag != "mujoco":
        raise RunFolderError(f"{path}: not a MuJoCo model (its root element is <{root.tag[:40]}>, not <mujoco>)")
    for elem in root.iter():
        if elem.tag in _MODEL_REFUSED or "file" in elem.attrib:
            raise RunFolderError(f"{path}: not a quadadapt vehicle model: <{elem.tag[:40]}> "
                                 f"{'reads another file' if 'file' in elem.attrib else 'is not something quadadapt writes'}")
        if elem.tag == "size":
            for key, text in elem.attrib.items():
                number = re.fullmatch(r"\s*([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)\s*([KMGTPE]?)\s*", text, re.IGNORECASE)
                if number is None:
                    continue  # MuJoCo itself reports the malformed value
                try:
                    value = float(number[1]) * _MEMORY_UNITS[number[2].upper()]
                except ValueError:
                    continue
                bound = _MAX_MEMORY_BYTES if key == "memory" else _MAX_SIZE_ATTRIBUTE
                if not value <= bound:
                    raise RunFolderError(f"{path}: <size {key}={text[:20]!r}> is larger than {bound}")


def load_model(run_dir: str | Path):
    """The run folder's ``model.xml`` as a parsed and checked :class:`mujoco.MjSpec` (it compiles,
    and its first joint is the vehicle's free joint). Raises :class:`RunFolderError` (one line)
    for a missing, oversized, malformed or foreign model, or one that would read other files."""
    import xml.etree.ElementTree as ET

    import mujoco

    path = _member(run_dir, MODEL, "written by quadadapt run", MAX_MODEL_BYTES)
    try:
        text = path.read_bytes().decode("utf-8")
        root = ET.fromstring(text)
    except OSError as exc:
        raise RunFolderError(f"{path}: cannot be read: {_oserror(exc)}") from None
    except UnicodeDecodeError:
        raise RunFolderError(f"{path}: not UTF-8 text") from None
    except (ET.ParseError, ValueError, RecursionError) as exc:
        raise RunFolderError(f"{path}: not XML ({_first_line(exc)})") from None
    _check_mjcf(root, path)
    try:
        spec = mujoco.MjSpec.from_string(text)
        model = spec.compile()
    except Exception as exc:  # noqa: BLE001 - MuJoCo raises ValueError or its own error types
        raise RunFolderError(f"{path}: MuJoCo cannot load it: {_first_line(exc)}") from None
    if model.njnt < 1 or model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or model.jnt_qposadr[0] != 0:
        raise RunFolderError(f"{path}: not a quadadapt vehicle model (its first joint is not the vehicle's free joint)")
    return spec


def load_text(run_dir: str | Path, name: str, limit: int = MAX_SUMMARY_BYTES) -> str | None:
    """A small text file of the run folder (like ``scenario.yaml``), undecodable bytes replaced;
    None where the folder does not have it."""
    path = Path(run_dir) / name
    if not path.is_file():
        return None
    path = _member(run_dir, name, "", limit)
    try:
        return path.read_bytes().decode("utf-8", errors="replace")
    except OSError as exc:
        raise RunFolderError(f"{path}: cannot be read: {_oserror(exc)}") from None
