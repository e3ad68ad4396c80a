"""``quadadapt export RUN --format csv|parquet``: the flight log as a table.

One row per logged sample, one column per scalar: a (samples, 3) column ``pos_m`` becomes
``pos_m_x``, ``pos_m_y``, ``pos_m_z`` (quaternions ``_w _x _y _z``, rotor columns ``_1`` … ``_4``,
the achieved wrench ``_thrust _tau_p _tau_q _tau_r``). CSV needs nothing more; Parquet needs
pyarrow (the ``parquet`` extra).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from quadadapt.errors import QuadadaptError
from quadadapt.results.outputs import atomic_path, check_file_target, check_own_file
from quadadapt.results.run_folder import load_log

SUFFIXES = {
    "quat_wxyz": ("w", "x", "y", "z"),
    "wrench_achieved": ("thrust", "tau_p", "tau_q", "tau_r"),
    "rotor_thrust_n": ("1", "2", "3", "4"),
    "thrust_cmd_n": ("1", "2", "3", "4"),
    "nu_rad_s": ("p", "q", "r"),
    "nu_d_rad_s": ("p", "q", "r"),
    "nu_d_dot_rad_s2": ("p", "q", "r"),
    "e_rad_s": ("p", "q", "r"),
    "tau_cmd_nm": ("p", "q", "r"),
    "euler_rad": ("phi", "theta", "psi"),
    "eta_d_rad": ("phi", "theta", "psi"),
    "eta_d_filtered_rad": ("phi", "theta", "psi"),
    "w2_hat_kg_m2": ("Ix", "Iy", "Iz"),
}


def flat_columns(log: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The log as named one-dimensional columns, ``t_s`` first."""
    out: dict[str, np.ndarray] = {}
    for key in ["t_s"] + [k for k in log if k != "t_s"]:
        v = np.asarray(log[key])
        if v.ndim == 1:
            out[key] = v
            continue
        v = v.reshape(len(v), int(np.prod(v.shape[1:])))  # also a log of 0 samples (a run stopped at t = 0)
        names = SUFFIXES.get(key, ("x", "y", "z") if v.shape[1] == 3 else tuple(str(i + 1) for i in range(v.shape[1])))
        if len(names) != v.shape[1]:
            names = tuple(str(i + 1) for i in range(v.shape[1]))
        for i, n in enumerate(names):
            out[f"{key}_{n}"] = v[:, i]
    return out


CSV_CHUNK_ROWS = 4096  # rows converted at a time: a CSV is written without a second copy of the log


def export_log(run_dir: str | Path, fmt: str = "csv", out: str | Path | None = None, with_shape: bool = False):
    """Write the run's log as ``flight.csv`` or ``flight.parquet`` (in the run folder unless
    ``out`` is given); returns the path (and the number of rows and columns with ``with_shape``).
    The target is checked first (:func:`outputs.check_file_target`: the format's suffix, not a
    folder) and written atomically: it is the old file or the complete new one."""
    if fmt not in ("csv", "parquet"):
        raise QuadadaptError(f"export: unknown format {fmt!r} (csv or parquet)")
    run = Path(run_dir)
    path = check_file_target(out if out else run / f"flight.{fmt}", (f".{fmt}",), "--out" if out else "export")
    if not out:  # the default target, inside the run folder: never over a file that is not ours
        check_own_file(path, "export")
    if fmt == "parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise QuadadaptError("export: parquet needs pyarrow; pip install 'quadadapt[parquet]' (or use --format csv)") from None
    columns = flat_columns(load_log(run))
    names = list(columns)
    rows = len(columns["t_s"])
    with atomic_path(path) as tmp:
        if fmt == "parquet":
            pq.write_table(pa.table({k: pa.array(v) for k, v in columns.items()}), tmp)
        else:
            with open(tmp, "w", newline="") as f:
                writer = csv.writer(f)
                writer.writerow(names)
                for start in range(0, rows, CSV_CHUNK_ROWS):
                    block = np.column_stack([columns[n][start:start + CSV_CHUNK_ROWS].astype(float) for n in names])
                    writer.writerows([repr(float(x)) for x in row] for row in block)
    return (path, rows, len(names)) if with_shape else path
