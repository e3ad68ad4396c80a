"""``RealisticSensors``: the IMU, attitude and mocap models composed into a :class:`Measurement`.

* body rates: the gyro (or the truth when ``gyro=None``);
* attitude: ``attitude="mahony"`` (a Mahony filter on the noisy gyro and accelerometer, with a
  heading reference from a noisy orientation measurement and, with a mocap, the mocap's
  acceleration taken out of the accelerometer's reading), ``"noisy"`` (the noisy orientation
  measurement alone) or ``"truth"``;
* position and velocity: the mocap (or the truth when ``mocap=None``);
* a measurement delay of k control periods per output (``delay_steps``).

Random streams: ``reset(n, rng, …)`` = ``reset_flights(rng.spawn(n), …)``; each flight's
generator is split into 4 children, in this order and always all 4: [gyro, accelerometer,
orientation noise, mocap], so switching one part on or off leaves the others' numbers unchanged.

What the controller saw and the truth, side by side: after each :meth:`measure`, ``truth`` and
``measurement`` hold both, and :meth:`log_signals` returns them (and the IMU's internals) as a
flat ``name → (N, k) array`` dict for the recorder.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from quadadapt.sensors.attitude import MahonyFilter, NoisyOrientation
from quadadapt.sensors.base import Measurement, PlantTruth, SensorStage
from quadadapt.sensors.delay import DelayLine
from quadadapt.sensors.imu import Accelerometer, Gyro
from quadadapt.sensors.mocap import Mocap
from quadadapt.sensors.quat import attitude_error_rad, rotate_inv
from quadadapt.seeding import child_generators, flight_generators

_FIELDS = ("pos_m", "vel_m_s", "quat_wxyz", "nu_rad_s")
_ATTITUDE_SOURCES = ("mahony", "noisy", "truth")
_X = np.array([1.0, 0.0, 0.0])


class RealisticSensors(SensorStage):
    """Plant truth → a realistic measurement; every part switchable (None / "truth" = exact).

    Parameters:
        gyro: rate gyro model, or None for the true rates (default: :class:`Gyro` defaults).
        accel: accelerometer model (feeds the Mahony filter only), None for the true specific force.
        attitude: "mahony", "noisy" or "truth".
        mahony: the filter (default gains of :class:`MahonyFilter`).
        orientation: the noisy orientation measurement ("noisy", and the Mahony heading).
        mahony_heading: feed the Mahony filter world-x seen in the body from ``orientation``.
        mahony_accel_compensation: take the mocap's acceleration out of the accelerometer's
            reading (only with a mocap).
        mahony_accel_cutoff_hz: first-order low-pass (per control period) on that acceleration,
            the raw second difference of the mocap frames being very noisy (σ ≈ √6·σ_p/T²,
            12 m/s² at 0.5 mm and 100 Hz); None for none. Default 5 Hz: on a 1 m/s circle
            (1 m/s², 1 rad/s) with all defaults the attitude error measured RMS 0.35°, max 0.9°,
            against 0.51°/0.89° at 2 Hz, 1.78°/4.2° unfiltered and 5.0°/6.4° uncompensated.
        mocap: position/velocity model, or None for the truth.
        delay_steps: per output field (pos_m, vel_m_s, quat_wxyz, nu_rad_s) a delay in control
            periods; missing fields 0.
    """

    identity = False

    def __init__(
        self,
        *,
        gyro: Gyro | None = None,
        accel: Accelerometer | None = None,
        attitude: str = "mahony",
        mahony: MahonyFilter | None = None,
        orientation: NoisyOrientation | None = None,
        mahony_heading: bool = True,
        mahony_accel_compensation: bool = True,
        mahony_accel_cutoff_hz: float | None = 5.0,
        mocap: Mocap | None = None,
        delay_steps: Mapping[str, int] | None = None,
    ) -> None:
        if attitude not in _ATTITUDE_SOURCES:
            raise ValueError(f"attitude must be one of {_ATTITUDE_SOURCES}, got {attitude!r}")
        delay_steps = dict(delay_steps or {})
        unknown = set(delay_steps) - set(_FIELDS)
        if unknown:
            raise ValueError(f"delay_steps: unknown fields {sorted(unknown)}; known {_FIELDS}")
        self.gyro = gyro
        self.accel = accel
        self.attitude = attitude
        self.mahony = mahony if mahony is not None else MahonyFilter()
        self.orientation = orientation if orientation is not None else NoisyOrientation()
        self.mahony_heading = bool(mahony_heading)
        self.mahony_accel_compensation = bool(mahony_accel_compensation)
        self.mahony_accel_cutoff_hz = mahony_accel_cutoff_hz
        self.mocap = mocap
        self.delay_steps = {f: int(delay_steps.get(f, 0)) for f in _FIELDS}

    @classmethod
    def realistic(cls, **overrides) -> "RealisticSensors":
        """All parts on with their documented defaults (BMI088-class IMU, Mahony, 100 Hz mocap)."""
        kw = dict(gyro=Gyro(), accel=Accelerometer(), mocap=Mocap())
        kw.update(overrides)
        return cls(**kw)

    def reset(self, n: int, rng: np.random.Generator, truth: PlantTruth, dt_s: float) -> None:
        self.reset_flights(flight_generators(rng, n), truth, dt_s)

    def reset_flights(self, rngs: Sequence[np.random.Generator], truth: PlantTruth,
                      dt_s: float, t_s: float = 0.0) -> None:
        """One flight per generator; ``t_s`` is the time of the first :meth:`measure` call."""
        self.dt_s = float(dt_s)
        g_gyro, g_accel, g_orient, g_mocap = child_generators(rngs, 4)
        if self.gyro is not None:
            self.gyro.reset_flights(g_gyro, dt_s)
        if self.accel is not None:
            self.accel.reset_flights(g_accel, dt_s)
        self.orientation.reset_flights(g_orient)
        if self.mocap is not None:
            self.mocap.reset_flights(g_mocap, t_s, truth.pos_m, truth.vel_m_s)
        # The stack is aligned at rest before the flight: the filter starts at the true attitude.
        self.mahony.reset(truth.quat_wxyz)
        self._acc_w = np.zeros_like(np.asarray(truth.pos_m, dtype=float))
        fc = self.mahony_accel_cutoff_hz
        self._acc_alpha = 1.0 if fc is None else 1.0 - np.exp(-2.0 * np.pi * fc * self.dt_s)
        self._delays = {f: DelayLine(self.delay_steps[f]) for f in _FIELDS}
        for f in _FIELDS:
            self._delays[f].reset(getattr(truth, f))
        self.truth = truth
        self.measurement = Measurement(*(np.array(getattr(truth, f), dtype=float) for f in _FIELDS))
        self.gyro_rad_s = np.array(truth.nu_rad_s, dtype=float)
        self.accel_b_m_s2 = np.array(truth.specific_force_b_m_s2, dtype=float)

    def measure(self, t_s: float, truth: PlantTruth) -> Measurement:
        gyro = truth.nu_rad_s if self.gyro is None else self.gyro.measure(truth.nu_rad_s)
        accel = (truth.specific_force_b_m_s2 if self.accel is None
                 else self.accel.measure(truth.specific_force_b_m_s2))
        if self.mocap is None:
            pos, vel = truth.pos_m, truth.vel_m_s
        else:
            pos, vel = self.mocap.measure(t_s, truth.pos_m)
        if self.attitude == "truth":
            quat = truth.quat_wxyz
        elif self.attitude == "noisy":
            quat = self.orientation.measure(truth.quat_wxyz)
        else:
            heading = None
            if self.mahony_heading:
                heading = rotate_inv(self.orientation.measure(truth.quat_wxyz),
                                     np.broadcast_to(_X, truth.pos_m.shape))
            acc_w = None
            if self.mahony_accel_compensation and self.mocap is not None:
                self._acc_w = self._acc_w + self._acc_alpha * (self.mocap.accel_m_s2 - self._acc_w)
                acc_w = self._acc_w
            quat = self.mahony.update(gyro, accel, self.dt_s, accel_w_m_s2=acc_w, heading_b=heading)
        raw = {"pos_m": pos, "vel_m_s": vel, "quat_wxyz": quat, "nu_rad_s": gyro}
        self.truth = truth
        self.gyro_rad_s = gyro
        self.accel_b_m_s2 = accel
        self.measurement = Measurement(*(self._delays[f].push(raw[f]) for f in _FIELDS))
        return self.measurement

    def log_signals(self) -> dict[str, np.ndarray]:
        """The last update's truth and measurement side by side, plus the IMU's internals."""
        out: dict[str, np.ndarray] = {}
        for f in _FIELDS:
            out[f"true_{f}"] = np.asarray(getattr(self.truth, f))
            out[f"meas_{f}"] = np.asarray(getattr(self.measurement, f))
        out["gyro_rad_s"] = np.asarray(self.gyro_rad_s)
        out["accel_b_m_s2"] = np.asarray(self.accel_b_m_s2)
        out["true_specific_force_b_m_s2"] = np.asarray(self.truth.specific_force_b_m_s2)
        if self.gyro is not None:
            out["gyro_bias_rad_s"] = self.gyro.bias.copy()
        if self.accel is not None:
            out["accel_bias_b_m_s2"] = self.accel.bias.copy()
        if self.attitude == "mahony":
            out["mahony_gyro_bias_rad_s"] = self.mahony.gyro_bias_rad_s.copy()
        out["attitude_error_rad"] = attitude_error_rad(
            np.asarray(self.measurement.quat_wxyz), np.asarray(self.truth.quat_wxyz))[:, None]
        return out
