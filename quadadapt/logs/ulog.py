"""PX4 ULog input: body rates and motor commands from a ULog, read with ``pyulog``.

Topics (PX4's uORB messages):

- ``vehicle_angular_velocity``: ``timestamp`` (µs) and ``xyz[0..2]``, the body rates (rad/s) in
  PX4's body frame FRD (x forward, y right, z down). quadadapt's body frame is FLU (x forward,
  y left, z up), so p = x, q = −y, r = −z.
- ``actuator_motors``: ``timestamp`` (µs) and ``control[0..3]``, the normalised motor commands
  (0..1; NaN while disarmed). They become the log's rotor commands u1..u4 in that order, held
  between their records, so the vehicle's ``params.yaml`` must list its rotors in PX4's order
  (quad X: front right, rear left, front left, rear right) with a thrust curve in that command.

The log's clock is the rate topic's timestamps (the faster one), from the first motor record on,
records where a motor command is not finite (disarmed) left out. Rate: the estimators' 50 ms
windows need at least 5 samples and the regression's trapezoid rule wants the period well below
the motor's time constant, so a rate topic below ``MIN_RATE_HZ`` (100 Hz) is refused; PX4 logs
``vehicle_angular_velocity`` at its full rate only with a high-rate logging profile
(``SDLOG_PROFILE`` with "high rate" set); the default profile's ~50 Hz is too slow.

:func:`write_ulog` writes the same two topics (a minimal ULog, version 1): the tests' oracle and a
way to bring other data to this reader. Format: docs.px4.io, "ULog File Format".
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from .replay import MIN_RATE_HZ, FlightLog, LogInputError

RATE_TOPIC = "vehicle_angular_velocity"
MOTOR_TOPIC = "actuator_motors"
MAGIC = b"ULog\x01\x12\x35"


def read_ulog(path: str | Path) -> FlightLog:
    """The rates and motor commands of a ULog as a :class:`FlightLog` (module docstring); every
    problem is one :class:`LogInputError` line naming ``LOG``."""
    try:
        from pyulog import ULog
    except ImportError:
        raise LogInputError(f"LOG {path}: a PX4 ULog; reading it needs pyulog (pip install 'quadadapt[ulog]')") from None
    try:
        ulog = ULog(str(path), message_name_filter_list=[RATE_TOPIC, MOTOR_TOPIC])
    except Exception as exc:  # noqa: BLE001 - pyulog raises what its parser meets
        raise LogInputError(f"LOG {path}: not a readable ULog: {type(exc).__name__}: {exc}") from None
    topics = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    for topic in (RATE_TOPIC, MOTOR_TOPIC):
        if topic not in topics:
            raise LogInputError(f"LOG {path}: the ULog has no {topic} topic (needed: {RATE_TOPIC}, {MOTOR_TOPIC})")
    rate, motor = topics[RATE_TOPIC], topics[MOTOR_TOPIC]
    try:
        t = np.asarray(rate["timestamp"], dtype=np.float64) * 1e-6
        frd = np.stack([np.asarray(rate[f"xyz[{i}]"], dtype=np.float64) for i in range(3)], axis=1)
        t_m = np.asarray(motor["timestamp"], dtype=np.float64) * 1e-6
        u_m = np.stack([np.asarray(motor[f"control[{i}]"], dtype=np.float64) for i in range(4)], axis=1)
    except KeyError as exc:
        raise LogInputError(f"LOG {path}: the ULog's topics lack the field {exc.args[0]!r}") from None
    if len(t) < 2 or len(t_m) < 1:
        raise LogInputError(f"LOG {path}: {len(t)} {RATE_TOPIC} and {len(t_m)} {MOTOR_TOPIC} records; too few")
    rate_hz = 1.0 / float(np.median(np.diff(t)))
    if not rate_hz >= MIN_RATE_HZ:
        raise LogInputError(f"LOG {path}: {RATE_TOPIC} is logged at {rate_hz:.3g} Hz; the estimators need at least "
                            f"{MIN_RATE_HZ:g} Hz (log it with a high-rate SDLOG_PROFILE)")
    nu = frd * np.array([1.0, -1.0, -1.0])  # FRD → FLU
    after = t >= t_m[0]
    idx = np.clip(np.searchsorted(t_m, t[after], side="right") - 1, 0, len(t_m) - 1)
    u = u_m[idx]
    t, nu = t[after], nu[after]
    armed = np.isfinite(u).all(axis=1)
    if np.count_nonzero(armed) < 2:
        raise LogInputError(f"LOG {path}: fewer than 2 records with every motor command finite (disarmed log?)")
    return FlightLog(str(path), t[armed], nu[armed], u[armed], "command")


def _message(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def write_ulog(path: str | Path, time_s: np.ndarray, rates_flu_rad_s: np.ndarray, motor_time_s: np.ndarray,
               controls: np.ndarray) -> None:
    """A minimal ULog (version 1) with ``vehicle_angular_velocity`` at ``time_s`` (n,) s (rates
    (n, 3) in quadadapt's FLU frame, written as PX4's FRD) and ``actuator_motors`` at
    ``motor_time_s`` (m,) s (controls (m, 4), 0..1; the other eight entries NaN)."""
    rate_fmt = f"{RATE_TOPIC}:uint64_t timestamp;uint64_t timestamp_sample;float[3] xyz;float[3] xyz_derivative;"
    motor_fmt = f"{MOTOR_TOPIC}:uint64_t timestamp;uint64_t timestamp_sample;uint16_t reversible_flags;float[12] control;"
    out = bytearray(MAGIC + b"\x01" + struct.pack("<Q", 0))
    out += _message(b"B", bytes(8) + bytes(8) + bytes(24))  # compat/incompat flags, no appended data
    out += _message(b"F", rate_fmt.encode())
    out += _message(b"F", motor_fmt.encode())
    out += _message(b"A", struct.pack("<BH", 0, 0) + RATE_TOPIC.encode())
    out += _message(b"A", struct.pack("<BH", 0, 1) + MOTOR_TOPIC.encode())
    frd = np.asarray(rates_flu_rad_s, dtype=np.float64) * np.array([1.0, -1.0, -1.0])
    records = [(float(t), 0, i) for i, t in enumerate(time_s)] + [(float(t), 1, i) for i, t in enumerate(motor_time_s)]
    records.sort(key=lambda r: (r[0], r[1]))
    for t, topic, i in records:
        stamp = int(round(t * 1e6))
        if topic == 0:
            body = struct.pack("<QQ3f3f", stamp, stamp, *frd[i], 0.0, 0.0, 0.0)
        else:
            control = [float(c) for c in controls[i]] + [float("nan")] * 8
            body = struct.pack("<QQH12f", stamp, stamp, 0, *control)
        out += _message(b"D", struct.pack("<H", topic) + body)
    Path(path).write_bytes(bytes(out))
