"""The log input stage: a recorded flight log → body rates and rotor torque on a uniform control
period, ready to be handed to the estimators as in flight (results/identify_log.py does that).

Pipeline (body frame x forward, y left, z up; SI units):

1. **Read** (:func:`read_log`): a Crazyflie micro-SD log (:mod:`.cfusdlog`), or a columnar
   table (CSV, or Parquet when pyarrow is installed) with ``time_s``, ``p``, ``q``, ``r`` (rad/s)
   and one rotor group: ``u1..u4`` (normalised commands, 0..1), ``f1..f4`` (thrusts, N) or
   ``w1..w4`` (rotor speeds, rad/s). A :class:`FlightLog` holds what was read.
2. **Motor model** (:func:`rotor_thrust`), on the log's own clock (every record, gaps included, the
   last command held across a gap): commands pass a first-order lag T·u̇_f = u − u_f (exact for a
   command held between records) and the vehicle's thrust curve f = c0 + c1·u_f + c2·u_f²;
   thrusts are taken as produced (no lag); speeds give f = k_f·ω² (no lag: measured speeds are
   already after the motor). The lag starts settled on the first command, so a segment that
   starts later in the log has a warmed-up motor state.
3. **Torque**: τ = M·f with the rows of the mixer M built from the vehicle's params.yaml:
   τx = Σ y_i·f_i, τy = −Σ x_i·f_i, τz = Σ s_i·κ·f_i (rotor positions (x_i, y_i), yaw signs s_i,
   torque-to-thrust ratio κ).
4. **Segment and gaps** (:func:`prepare`): the records inside ``[t0, t1]`` are split into
   *pieces* wherever two records are more than ``max_gap_periods`` nominal periods apart (the
   nominal period is the median record spacing; default 3, so a single lost record is bridged,
   log15's 5–7 ms holes are not). Nothing is interpolated across a split.
5. **Resample** each piece onto a uniform grid t_k = t_start + k·dt (dt the nominal period):
   rates and modelled torque linearly between the two records around t_k, the raw command's
   torque as held (zero-order hold, the last record at or before t_k).

The estimator signals per grid sample (:class:`Piece`): ``nu_rad_s`` (gyro), ``tau_nm`` (modelled
torque at t_k), ``tau_hold_nm`` (the mean of the modelled torque over [t_k, t_k+1] by the
trapezoid rule: what the regression holds over the coming period, so the online estimators and
the offline fit integrate the same torque), ``tau_cmd_nm`` (the torque of the raw commands through
the thrust curve, no lag: for an estimator that models the lag itself, ``torque: lagged``).

This module imports only numpy, yaml and quadadapt's low layers (no estimators, no MuJoCo).
"""

from __future__ import annotations

import csv
import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadadapt.assets import model_dir
from quadadapt.errors import QuadadaptError

from .cfusdlog import MAGIC, LogFormatError, read_usdlog

ROTOR_GROUPS = {"command": ("u1", "u2", "u3", "u4"), "thrust": ("f1", "f2", "f3", "f4"),
                "speed": ("w1", "w2", "w3", "w4")}
RATE_COLUMNS = ("p", "q", "r")
TIME_COLUMN = "time_s"
MAX_TABLE_BYTES = 2**30  # a columnar log larger than 1 GiB is refused before it is read
MAX_RECORDS = 50_000_000  # ~14 h at 1 kHz
MIN_RATE_HZ = 100.0  # the estimators' 50 ms windows need several samples, and the motor lag (tens of ms) resolved
MAX_RATE_RAD_S = 100.0  # above any MEMS gyro's range (2000 deg/s = 35 rad/s): a larger rate is a unit or a glitch
COMMAND_SLACK = 0.05  # normalised commands are 0..1; a little outside is rounding or a trim, more is another unit
MOTOR_CMD_FULL_SCALE = 65535  # the Crazyflie's 16-bit motor command: u = cmd / 65535
DEFAULT_MAX_GAP_PERIODS = 3.0
SEGMENT_TOLERANCE_S = 0.05  # a segment's ends may lie this far outside the log's first/last record
MIN_PIECE_SAMPLES = 3  # a piece shorter than this carries no increment worth feeding


class LogInputError(QuadadaptError):
    """A log, a vehicle or a segment that the log input stage cannot use; one line naming the
    argument (``LOG``, ``--vehicle``, ``--segment``, ``--motor-tau-s``)."""


# ---------------------------------------------------------------------------- the vehicle
@dataclass(frozen=True)
class LogVehicle:
    """What the log input stage needs of a vehicle, from ``models/<name>/params.yaml``.

    positions_m: (4, 3) rotor positions in body axes (m). yaw_signs: (4,) sign of each rotor's
    reaction torque about +z. torque_to_thrust_m: κ (N·m per N). thrust_curve_n: (c0, c1, c2),
    f(u) = c0 + c1·u + c2·u² (N) for the normalised command u. motor_time_constant_s: the
    first-order lag on the command (s). thrust_coefficient_n_s2: k_f in f = k_f·ω² (None: rotor
    speeds cannot be used). references: label → (Ix, Iy, Iz) kg·m² (None where not given),
    with ``sources`` saying where each comes from. usd: how the uSD log's columns map.
    """

    name: str
    mass_kg: float
    positions_m: np.ndarray = field(repr=False)
    yaw_signs: np.ndarray = field(repr=False)
    torque_to_thrust_m: float
    thrust_curve_n: tuple[float, float, float]
    max_thrust_n: float | None
    motor_time_constant_s: float
    thrust_coefficient_n_s2: float | None
    references: dict[str, tuple[float | None, float | None, float | None]] = field(repr=False)
    sources: dict[str, str] = field(repr=False)
    usd: dict = field(repr=False)

    @property
    def mixer_rows(self) -> np.ndarray:
        """M (3, 4): body torque (τx, τy, τz) N·m = M @ rotor thrusts (N)."""
        x, y = self.positions_m[:, 0], self.positions_m[:, 1]
        return np.stack([y, -x, self.yaw_signs * self.torque_to_thrust_m])

    def thrust_from_command(self, u: np.ndarray) -> np.ndarray:
        """Thrust curve f(u) (N), u clipped to [0, 1] (the curve's fitted range ends there)."""
        c0, c1, c2 = self.thrust_curve_n
        u = np.clip(u, 0.0, 1.0)
        return c0 + c1 * u + c2 * u * u


def vehicles() -> tuple[str, ...]:
    """Names of the model folders with a params.yaml (the vehicles identify-log knows)."""
    root = model_dir().parent
    return tuple(sorted(p.parent.name for p in root.glob("*/params.yaml")))


def _value(node, key: str, flag: str):
    try:
        item = node[key]
    except (KeyError, TypeError):
        raise LogInputError(f"{flag}: params.yaml has no {key!r}") from None
    return item["value"] if isinstance(item, dict) and "value" in item else item


def load_vehicle(name: str, flag: str = "--vehicle") -> LogVehicle:
    """The vehicle ``name`` (a folder of models/ with a params.yaml), or a LogInputError naming
    ``flag`` and the known vehicles."""
    import yaml

    known = vehicles()
    if name not in known:
        close = difflib.get_close_matches(name, known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise LogInputError(f"{flag} {name}: unknown vehicle{hint}; known: {', '.join(known) or 'none'}")
    path = model_dir().parent / name / "params.yaml"
    try:
        p = yaml.safe_load(path.read_text(encoding="utf-8"))
        rotors = p["rotors"]
        inertia = p.get("inertia_kg_m2", {})
        refs, sources = {}, {}
        for label, node in inertia.items():
            if isinstance(node, dict) and "value" in node:
                refs[label] = tuple(None if v is None else float(v) for v in node["value"])
                sources[label] = str(node.get("source", ""))
        k_f = rotors.get("thrust_coefficient_n_s2")
        max_thrust = _value(rotors, "max_thrust_n", flag) if "max_thrust_n" in rotors else None
        return LogVehicle(
            name=name, mass_kg=float(_value(p, "mass_kg", flag)),
            positions_m=np.array(_value(rotors, "positions_m", flag), dtype=float).reshape(4, 3),
            yaw_signs=np.array(_value(rotors, "yaw_signs", flag), dtype=float).reshape(4),
            torque_to_thrust_m=float(_value(rotors, "torque_to_thrust_m", flag)),
            thrust_curve_n=tuple(float(c) for c in _value(rotors, "thrust_curve_n", flag)),
            max_thrust_n=None if max_thrust is None else float(max_thrust),
            motor_time_constant_s=float(_value(rotors, "motor_time_constant_s", flag)),
            thrust_coefficient_n_s2=None if k_f is None else float(k_f["value"] if isinstance(k_f, dict) else k_f),
            references=refs, sources=sources, usd=dict(p.get("log", {})),
        )
    except LogInputError:
        raise
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise LogInputError(f"{flag} {name}: cannot read {path}: {type(exc).__name__}: {exc}".splitlines()[0]) from None


# ---------------------------------------------------------------------------- what a log holds
@dataclass(frozen=True)
class FlightLog:
    """A recorded flight as read: ``time_s`` (n,) s, strictly increasing; ``gyro_rad_s`` (n, 3)
    body rates p, q, r; ``rotor`` (n, 4) in the unit of ``rotor_kind``: ``"command"`` (normalised
    0..1), ``"thrust"`` (N) or ``"speed"`` (rad/s). ``source`` names the file (for messages)."""

    source: str
    time_s: np.ndarray = field(repr=False)
    gyro_rad_s: np.ndarray = field(repr=False)
    rotor: np.ndarray = field(repr=False)
    rotor_kind: str = "command"

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s)
        n = t.shape[0] if t.ndim == 1 else -1
        if n < 0 or np.shape(self.gyro_rad_s) != (n, 3) or np.shape(self.rotor) != (n, 4):
            raise LogInputError(f"LOG {self.source}: time (n,), rates (n, 3) and rotors (n, 4) must agree; got "
                                f"{np.shape(self.time_s)}, {np.shape(self.gyro_rad_s)}, {np.shape(self.rotor)}")
        if self.rotor_kind not in ROTOR_GROUPS:
            raise LogInputError(f"LOG {self.source}: rotor_kind {self.rotor_kind!r} is not one of {sorted(ROTOR_GROUPS)}")
        if n < 2:
            raise LogInputError(f"LOG {self.source}: {n} record(s); a log needs at least 2")
        for what, a in (("time_s", t), ("body rates", self.gyro_rad_s), ("rotor columns", self.rotor)):
            bad = np.flatnonzero(~np.isfinite(np.asarray(a, dtype=float)).reshape(n, -1).all(axis=1))
            if bad.size:
                raise LogInputError(f"LOG {self.source}: {what} not finite at record {int(bad[0])}")
        dt = np.diff(t)
        if np.any(dt <= 0):
            k = int(np.flatnonzero(dt <= 0)[0])
            raise LogInputError(f"LOG {self.source}: time does not increase at record {k + 1} "
                                f"({t[k]:.6f} s then {t[k + 1]:.6f} s)")
        rate_hz = 1.0 / float(np.median(dt))
        if not rate_hz >= MIN_RATE_HZ:
            raise LogInputError(f"LOG {self.source}: logged at {rate_hz:.3g} Hz; the estimators need at least "
                                f"{MIN_RATE_HZ:g} Hz (their 50 ms windows need several samples each)")
        big = np.flatnonzero(np.abs(np.asarray(self.gyro_rad_s, dtype=float)).max(axis=1) > MAX_RATE_RAD_S)
        if big.size:
            k = int(big[0])
            raise LogInputError(f"LOG {self.source}: body rate of {np.abs(self.gyro_rad_s[k]).max():.3g} rad/s at record "
                                f"{k}, more than any gyro measures ({MAX_RATE_RAD_S:g} rad/s): rates go in rad/s")
        rotor = np.asarray(self.rotor, dtype=float)
        low, high = (-COMMAND_SLACK, 1.0 + COMMAND_SLACK) if self.rotor_kind == "command" else (0.0, math.inf)
        bad = np.flatnonzero(((rotor < low) | (rotor > high)).any(axis=1))
        if bad.size:
            k = int(bad[0])
            where = "outside 0..1 (normalised commands)" if self.rotor_kind == "command" else "negative"
            raise LogInputError(f"LOG {self.source}: rotor {self.rotor_kind} {_vals(rotor[k])} at record {k} is {where}")

    def __len__(self) -> int:
        return int(np.asarray(self.time_s).shape[0])


def _vals(row: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in row) + ")"


def _from_usd(path: Path, vehicle: LogVehicle) -> FlightLog:
    spec = vehicle.usd
    event = spec.get("event", "fixedFrequency")
    try:
        log = read_usdlog(path)
        columns = log.columns(event)
    except KeyError:
        raise LogInputError(f"LOG {path}: no {event!r} event (the {vehicle.name} log layout, params.yaml log:)") from None
    except LogFormatError as exc:
        raise LogInputError(f"LOG {exc}") from None
    gyro_cols = spec.get("gyro", {}).get("columns", ["gyro.x", "gyro.y", "gyro.z"])
    motor_cols = spec.get("motors", {}).get("columns", ["motor.m1", "motor.m2", "motor.m3", "motor.m4"])
    missing = [c for c in (*gyro_cols, *motor_cols) if c not in columns]
    if missing:
        raise LogInputError(f"LOG {path}: event {event!r} has no {', '.join(missing)}")
    gyro = np.stack([np.asarray(columns[c], dtype=np.float64) for c in gyro_cols], axis=1)
    if spec.get("gyro", {}).get("unit", "deg/s") == "deg/s":
        gyro = np.deg2rad(gyro)
    motors = np.stack([np.asarray(columns[c], dtype=np.float64) for c in motor_cols], axis=1) / MOTOR_CMD_FULL_SCALE
    return FlightLog(str(path), np.asarray(columns["time_s"], dtype=np.float64), gyro, motors, "command")


def _table(names: list[str], data: dict[str, np.ndarray], source: str) -> FlightLog:
    """A columnar table (column name → values) → FlightLog, with the columns' rules checked."""
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise LogInputError(f"LOG {source}: column {', '.join(map(repr, twice[:3]))} appears more than once in the header")
    missing = [c for c in (TIME_COLUMN, *RATE_COLUMNS) if c not in data]
    groups = [k for k, cols in ROTOR_GROUPS.items() if all(c in data for c in cols)]
    if missing:
        raise LogInputError(f"LOG {source}: no column {', '.join(missing)} (needs time_s, p, q, r and one of "
                            f"u1..u4, f1..f4, w1..w4; columns: {', '.join(names[:12])})")
    if len(groups) != 1:
        what = "none" if not groups else " and ".join(ROTOR_GROUPS[g][0][0] + "1..4" for g in groups)
        raise LogInputError(f"LOG {source}: needs exactly one rotor group of u1..u4 (commands), f1..f4 (thrusts, N) "
                            f"or w1..w4 (speeds, rad/s); found {what}")
    kind = groups[0]
    return FlightLog(source, data[TIME_COLUMN], np.stack([data[c] for c in RATE_COLUMNS], axis=1),
                     np.stack([data[c] for c in ROTOR_GROUPS[kind]], axis=1), kind)


def _from_csv(path: Path) -> FlightLog:
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:  # -sig: the byte-order mark spreadsheets write
            reader = csv.reader(line for line in f if line.strip() and not line.lstrip().startswith("#"))
            header = next(reader, None)
            if header is None:
                raise LogInputError(f"LOG {path}: empty table (no header line)")
            names = [h.strip() for h in header]
            rows = []
            for k, row in enumerate(reader):
                if len(row) != len(names):
                    raise LogInputError(f"LOG {path}: data row {k + 1} has {len(row)} fields, the header {len(names)}")
                rows.append(row)
                if len(rows) > MAX_RECORDS:
                    raise LogInputError(f"LOG {path}: more than {MAX_RECORDS} rows")
    except UnicodeDecodeError:
        raise LogInputError(f"LOG {path}: not a text table (not UTF-8) and not a Crazyflie uSD log") from None
    try:
        values = np.array(rows, dtype=np.float64).reshape(len(rows), len(names))
    except ValueError as exc:
        raise LogInputError(f"LOG {path}: a value is not a number ({str(exc).splitlines()[0]})") from None
    return _table(names, {n: values[:, i] for i, n in enumerate(names)}, str(path))


def _from_parquet(path: Path) -> FlightLog:
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise LogInputError(f"LOG {path}: reading Parquet needs pyarrow (pip install pyarrow), or give a CSV") from None
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow's errors are many; one line names the file
        raise LogInputError(f"LOG {path}: not a readable Parquet file ({type(exc).__name__})") from None
    names = list(table.column_names)
    data = {}
    for n in names:
        try:
            data[n] = np.asarray(table.column(n).to_numpy(zero_copy_only=False), dtype=np.float64)
        except (TypeError, ValueError):
            if n in (TIME_COLUMN, *RATE_COLUMNS, *sum(ROTOR_GROUPS.values(), ())):
                raise LogInputError(f"LOG {path}: column {n!r} is not numeric") from None
    return _table(names, data, str(path))


def read_log(path: str | Path, vehicle: LogVehicle) -> FlightLog:
    """Read a log by its content: a Crazyflie uSD log (first byte 0xBC), a Parquet file (magic
    ``PAR1``) or a CSV table. A missing, empty, foreign or malformed file is a LogInputError
    naming ``LOG``. A PX4 ULog (magic ``ULog``) is read with pyulog (:mod:`.ulog`)."""
    p = Path(path)
    if not p.exists():
        raise LogInputError(f"LOG {path}: no such file")
    if p.is_dir():
        raise LogInputError(f"LOG {path}: is a folder, not a log file")
    try:
        size = p.stat().st_size
        with p.open("rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise LogInputError(f"LOG {path}: cannot read: {exc.strerror or exc}") from None
    if size == 0:
        raise LogInputError(f"LOG {path}: empty file")
    if size > MAX_TABLE_BYTES:
        raise LogInputError(f"LOG {path}: {size} bytes, more than the {MAX_TABLE_BYTES} a log may have")
    if head[0] == MAGIC:
        return _from_usd(p, vehicle)
    if head[:4] == b"PAR1":
        return _from_parquet(p)
    if head[:4] == b"ULog":
        from .ulog import read_ulog

        return read_ulog(p)
    if b"\0" in head:
        raise LogInputError(f"LOG {path}: not a Crazyflie uSD log, a CSV or a Parquet table")
    return _from_csv(p)


# ---------------------------------------------------------------------------- the motor model
def lagged(t_s: np.ndarray, u: np.ndarray, tau_s: float) -> np.ndarray:
    """First-order lag T·u̇_f = u − u_f of a signal held between records (exact for the hold),
    starting settled (u_f(t_0) = u(t_0)); ``tau_s`` 0 returns ``u``. (n, k) → (n, k)."""
    if tau_s <= 0:
        return np.array(u, dtype=float)
    decay = np.exp(-np.diff(t_s) / tau_s)
    out = np.empty_like(u, dtype=float)
    out[0] = u[0]
    for k in range(len(decay)):  # a linear recursion: 35k records take ~50 ms
        out[k + 1] = u[k] + (out[k] - u[k]) * decay[k]
    return out


def rotor_thrust(log: FlightLog, vehicle: LogVehicle, motor_tau_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(thrust the rotors produce (n, 4) N, thrust of the raw commands without lag (n, 4) N)."""
    if log.rotor_kind == "command":
        return vehicle.thrust_from_command(lagged(log.time_s, log.rotor, motor_tau_s)), vehicle.thrust_from_command(log.rotor)
    if log.rotor_kind == "thrust":
        return log.rotor.astype(float), log.rotor.astype(float)
    if vehicle.thrust_coefficient_n_s2 is None:
        raise LogInputError(f"LOG {log.source}: rotor speeds w1..w4 need the vehicle's thrust coefficient "
                            f"(rotors.thrust_coefficient_n_s2 in models/{vehicle.name}/params.yaml), which {vehicle.name} "
                            "does not give; give commands u1..u4 or thrusts f1..f4")
    f = vehicle.thrust_coefficient_n_s2 * log.rotor.astype(float) ** 2
    return f, f


# ---------------------------------------------------------------------------- segment, gaps, grid
@dataclass(frozen=True)
class Piece:
    """A gap-free stretch of the segment on the uniform grid ``t_s`` (k,) (see the module
    docstring for each signal; torques N·m, body frame)."""

    t_s: np.ndarray = field(repr=False)
    nu_rad_s: np.ndarray = field(repr=False)
    tau_nm: np.ndarray = field(repr=False)
    tau_hold_nm: np.ndarray = field(repr=False)
    tau_cmd_nm: np.ndarray = field(repr=False)
    thrust_n: np.ndarray = field(repr=False)
    # The collective thrust (N, body z) as the torques come: held over each period (the model's,
    # averaged like tau_hold_nm) and as commanded (for an estimator that models the lag itself).
    collective_hold_n: np.ndarray = field(repr=False, default=None)
    collective_cmd_n: np.ndarray = field(repr=False, default=None)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True)
class Replay:
    """A segment of a log, ready for the estimators: its pieces on one uniform period.

    period_s: the control period (the log's median record spacing, s). gaps_s: the splits,
    (start, end) times of each hole longer than ``max_gap_periods`` periods. bridged: the
    number of shorter holes (over 1.5 periods) interpolated across. records: log records in the
    segment. log_span_s: (first, last) time of the whole log.
    """

    source: str
    vehicle: LogVehicle = field(repr=False)
    rotor_kind: str
    motor_tau_s: float
    segment_s: tuple[float, float]
    log_span_s: tuple[float, float]
    period_s: float
    max_gap_periods: float
    pieces: tuple[Piece, ...] = field(repr=False)
    gaps_s: tuple[tuple[float, float], ...]
    bridged: int
    records: int

    @property
    def samples(self) -> int:
        return sum(len(p) for p in self.pieces)

    def columns(self) -> dict[str, np.ndarray]:
        """The replayed signals as named columns over every piece (``piece``: which piece)."""
        cat = (lambda name: np.concatenate([getattr(p, name) for p in self.pieces])) if self.pieces else (
            lambda name: np.zeros((0, 4 if name == "thrust_n" else 3)))
        return {"t_s": np.concatenate([p.t_s for p in self.pieces]) if self.pieces else np.zeros(0),
                "piece": np.concatenate([np.full(len(p), i) for i, p in enumerate(self.pieces)]) if self.pieces else np.zeros(0, int),
                "nu_rad_s": cat("nu_rad_s"), "tau_nm": cat("tau_nm"), "tau_hold_nm": cat("tau_hold_nm"),
                "tau_cmd_nm": cat("tau_cmd_nm"), "rotor_thrust_n": cat("thrust_n")}


def parse_segment(text: str) -> tuple[float, float]:
    """``"T0:T1"`` (seconds of the log's clock) → (t0, t1); either side may be empty (the log's
    start or end: ``55:`` or ``:90``). A LogInputError naming --segment otherwise."""
    a, sep, b = text.partition(":")
    try:
        t0 = float(a) if a.strip() else -math.inf
        t1 = float(b) if b.strip() else math.inf
    except ValueError:
        t0 = t1 = math.nan
    if not sep or math.isnan(t0) or math.isnan(t1) or not t0 < t1 or (math.isinf(t0) and t0 > 0) or (math.isinf(t1) and t1 < 0):
        raise LogInputError(f"--segment {text}: expected T0:T1 in seconds with T0 < T1 (e.g. 55:90)")
    return t0, t1


def _grid(t: np.ndarray, period_s: float) -> np.ndarray:
    n = int(math.floor((t[-1] - t[0]) / period_s + 1e-9)) + 1
    return t[0] + period_s * np.arange(n)


def _interp(g: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(g, t, x[:, j]) for j in range(x.shape[1])], axis=1)


def _hold(g: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    idx = np.clip(np.searchsorted(t, g + 1e-12, side="right") - 1, 0, len(t) - 1)
    return x[idx]


def prepare(log: FlightLog, vehicle: LogVehicle, segment_s: tuple[float, float] = (-math.inf, math.inf),
            motor_tau_s: float | None = None, max_gap_periods: float = DEFAULT_MAX_GAP_PERIODS,
            period_s: float | None = None, segment_text: str | None = None) -> Replay:
    """The log input stage (module docstring): ``log`` → a :class:`Replay` of ``segment_s`` (s,
    the log's clock; closed) with the motor lag ``motor_tau_s`` (s; None: the vehicle's)."""
    tau = vehicle.motor_time_constant_s if motor_tau_s is None else float(motor_tau_s)
    if not (math.isfinite(tau) and 0 <= tau <= 10):
        raise LogInputError(f"--motor-tau-s {motor_tau_s}: expected a time constant from 0 to 10 s")
    t = np.asarray(log.time_s, dtype=float)
    span = (float(t[0]), float(t[-1]))
    t0, t1 = segment_s
    label = segment_text if segment_text is not None else f"{t0:g}:{t1:g}"
    tol = SEGMENT_TOLERANCE_S
    if (math.isfinite(t0) and not span[0] - tol <= t0 < span[1]) or (math.isfinite(t1) and not span[0] < t1 <= span[1] + tol):
        raise LogInputError(f"--segment {label}: outside the log, which runs from {span[0]:.3f} to {span[1]:.3f} s")
    thrust, thrust_cmd = rotor_thrust(log, vehicle, tau)
    mix = vehicle.mixer_rows
    tau_nm, tau_cmd = thrust @ mix.T, thrust_cmd @ mix.T
    inside = np.flatnonzero((t >= t0) & (t <= t1))
    if inside.size < MIN_PIECE_SAMPLES:
        raise LogInputError(f"--segment {label}: holds {inside.size} record(s) of the log; at least {MIN_PIECE_SAMPLES} needed")
    a, b = int(inside[0]), int(inside[-1]) + 1
    ts = t[a:b]
    dt = np.diff(ts)
    period = float(np.median(dt)) if period_s is None else float(period_s)
    splits = np.flatnonzero(dt > max_gap_periods * period)
    bridged = int(np.count_nonzero((dt > 1.5 * period) & (dt <= max_gap_periods * period)))
    cuts = np.concatenate([[0], splits + 1, [len(ts)]])
    gyro = np.asarray(log.gyro_rad_s, dtype=float)[a:b]
    pieces = []
    for i, j in zip(cuts[:-1], cuts[1:]):
        if j - i < MIN_PIECE_SAMPLES:
            continue
        tp = ts[i:j]
        g = _grid(tp, period)
        if len(g) < MIN_PIECE_SAMPLES:
            continue
        tau_g = _interp(g, tp, tau_nm[a + i:a + j])
        hold = tau_g.copy()
        hold[:-1] = 0.5 * (tau_g[:-1] + tau_g[1:])
        thrust_g = _interp(g, tp, thrust[a + i:a + j])
        collective = thrust_g.sum(axis=1)
        collective_hold = collective.copy()
        collective_hold[:-1] = 0.5 * (collective[:-1] + collective[1:])
        pieces.append(Piece(t_s=g, nu_rad_s=_interp(g, tp, gyro[i:j]), tau_nm=tau_g, tau_hold_nm=hold,
                            tau_cmd_nm=_hold(g, tp, tau_cmd[a + i:a + j]), thrust_n=thrust_g,
                            collective_hold_n=collective_hold,
                            collective_cmd_n=_hold(g, tp, thrust_cmd[a + i:a + j]).sum(axis=1)))
    gaps = tuple((float(ts[k]), float(ts[k + 1])) for k in splits)
    return Replay(source=log.source, vehicle=vehicle, rotor_kind=log.rotor_kind, motor_tau_s=tau,
                  segment_s=(float(ts[0]), float(ts[-1])), log_span_s=span, period_s=period,
                  max_gap_periods=float(max_gap_periods), pieces=tuple(pieces), gaps_s=gaps, bridged=bridged,
                  records=int(b - a))


def write_csv(path: str | Path, time_s: np.ndarray, rates_rad_s: np.ndarray, rotor: np.ndarray, kind: str = "command") -> None:
    """Write a log in the columnar CSV format (``time_s, p, q, r`` and the ``kind``'s rotor
    group), full float64 precision: what :func:`read_log` reads back."""
    names = [TIME_COLUMN, *RATE_COLUMNS, *ROTOR_GROUPS[kind]]
    data = np.column_stack([time_s, rates_rad_s, rotor])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
