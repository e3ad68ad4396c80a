"""Analytic reference trajectories: position, velocity and acceleration in the world frame (m,
m/s, m/s²), and a desired yaw ψd (rad, continuous, not wrapped) with its rate (rad/s).

Every trajectory is a pure function of time, so its derivatives are exact, and a sample is the
same wherever and however often it is taken.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from quadadapt.jit import kernel


@dataclass(frozen=True)
class Reference:
    """One sample of the reference at time t (world frame)."""

    pos_m: np.ndarray
    vel_m_s: np.ndarray
    acc_m_s2: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float


@dataclass(frozen=True)
class YawProfile:
    """ψd(t). ``constant``: value_rad. ``sine``: value_rad + amplitude_rad·sin(2πt/period_s).
    ``rate``: value_rad + rate_rad_s·t."""

    type: str = "constant"
    value_rad: float = 0.0
    amplitude_rad: float = 0.0
    period_s: float = 1.0
    rate_rad_s: float = 0.0

    def __call__(self, t: float) -> tuple[float, float]:
        """(ψd, ψ̇d) at ``t`` s: the reference kernel's yaw columns (:func:`reference_rows`)."""
        ref = Trajectory(yaw=self)(t)
        return ref.yaw_rad, ref.yaw_rate_rad_s


@dataclass(frozen=True)
class Trajectory:
    """A reference path.

    type ``hover``: stay at ``center_m``.
    ``step``: ``center_m`` until ``step_time_s``, then ``center_m + step_m`` (a true step).
    ``circle``: radius_m about center_m in the horizontal plane, one turn per period_s.
    ``helix``: circle plus ``climb_rate_m_s`` upward.
    ``lissajous``: ``center_m + amplitude_m ⊙ sin(2π·frequency_hz·t + phase_rad)`` per axis;
    ``figure8``: ``center_m + (Ax·sin ωt, Ay·sin 2ωt, Az·sin ωt)``, ω = 2π/period_s.
    """

    type: str = "hover"
    center_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    step_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    step_time_s: float = 1.0
    radius_m: float = 1.0
    period_s: float = 5.0
    climb_rate_m_s: float = 0.0
    amplitude_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequency_hz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phase_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: YawProfile = YawProfile()

    def __call__(self, t: float) -> Reference:
        row = self.sample_rows(np.array([float(t)]), yaw_rate=True)[0]
        return Reference(row[1:4], row[4:7], row[7:10], float(row[10]), float(row[11]))

    def sample_rows(self, times_s: np.ndarray, yaw_rate: bool = False) -> np.ndarray:
        """Rows ``(t, pos (3), vel (3), acc (3), yaw)`` for many times at once (both control paths
        sample a block of control periods ahead), and the yaw rate as a twelfth column with
        ``yaw_rate``: :func:`reference_rows` on this trajectory's parameters, the one source of
        every sample (a single one, :meth:`__call__`, included)."""
        t = np.ascontiguousarray(times_s, dtype=float)
        out = np.empty((len(t), 12))
        reference_rows(self._parameters, t, out)
        return out if yaw_rate else out[:, :11]

    @functools.cached_property
    def _parameters(self) -> np.ndarray:
        # Once per trajectory, on the instance (cached_property writes its __dict__, which a frozen
        # dataclass allows): no hashing of the fields, which may be lists or arrays.
        return _parameters(self)


# The trajectory's parameters as one row for the kernel (_parameters); the type codes.
TYPES = ("hover", "step", "circle", "helix", "lissajous", "figure8")
YAW_TYPES = ("constant", "sine", "rate")
(P_TYPE, P_YAW_TYPE, P_CENTER, P_STEP, P_STEP_T, P_RADIUS, P_PERIOD, P_CLIMB, P_AMP, P_FREQ, P_PHASE, P_YAW_VALUE,
 P_YAW_AMP, P_YAW_PERIOD, P_YAW_RATE, P_WIDTH) = (0, 1, 2, 5, 8, 9, 10, 11, 12, 15, 18, 21, 22, 23, 24, 25)
T_HOVER, T_STEP, T_CIRCLE, T_HELIX, T_LISSAJOUS, T_FIGURE8 = range(6)
Y_CONSTANT, Y_SINE, Y_RATE = range(3)


def _parameters(traj: Trajectory) -> np.ndarray:
    if traj.type not in TYPES:
        raise ValueError(f"trajectory.type: unknown {traj.type!r}")
    if traj.yaw.type not in YAW_TYPES:
        raise ValueError(f"trajectory.yaw.type: unknown {traj.yaw.type!r}")
    p = np.zeros(P_WIDTH)
    p[P_TYPE], p[P_YAW_TYPE] = TYPES.index(traj.type), YAW_TYPES.index(traj.yaw.type)
    p[P_CENTER:P_CENTER + 3], p[P_STEP:P_STEP + 3], p[P_STEP_T] = traj.center_m, traj.step_m, traj.step_time_s
    p[P_RADIUS], p[P_PERIOD], p[P_CLIMB] = traj.radius_m, traj.period_s, traj.climb_rate_m_s
    p[P_AMP:P_AMP + 3], p[P_FREQ:P_FREQ + 3], p[P_PHASE:P_PHASE + 3] = traj.amplitude_m, traj.frequency_hz, traj.phase_rad
    y = traj.yaw
    p[P_YAW_VALUE], p[P_YAW_AMP], p[P_YAW_PERIOD], p[P_YAW_RATE] = y.value_rad, y.amplitude_rad, y.period_s, y.rate_rad_s
    p.setflags(write=False)
    return p


@kernel
def reference_rows(p, times, out):
    """The reference at each of ``times`` (s) into ``out`` (n, 12): t, pos (3, m), vel (3, m/s),
    acc (3, m/s², world frame), ψd (rad), ψ̇d (rad/s), for the trajectory whose parameters are
    ``p`` (:func:`_parameters`; the formulas of :class:`Trajectory` and :class:`YawProfile`)."""
    kind, yaw_kind = int(p[P_TYPE]), int(p[P_YAW_TYPE])
    for i in range(times.shape[0]):
        t = times[i]
        out[i, 0] = t
        for a in range(3):
            out[i, 1 + a] = p[P_CENTER + a]
            out[i, 4 + a] = 0.0
            out[i, 7 + a] = 0.0
        if kind == T_STEP:
            if t >= p[P_STEP_T]:
                for a in range(3):
                    out[i, 1 + a] = p[P_CENTER + a] + p[P_STEP + a]
        elif kind == T_CIRCLE or kind == T_HELIX:
            w = 2.0 * math.pi / p[P_PERIOD]
            r = p[P_RADIUS]
            climb = p[P_CLIMB] if kind == T_HELIX else 0.0
            cw, sw = math.cos(w * t), math.sin(w * t)
            out[i, 1] = p[P_CENTER] + r * cw
            out[i, 2] = p[P_CENTER + 1] + r * sw
            out[i, 3] = p[P_CENTER + 2] + climb * t
            out[i, 4] = -r * w * sw
            out[i, 5] = r * w * cw
            out[i, 6] = climb
            out[i, 7] = -r * w * w * cw
            out[i, 8] = -r * w * w * sw
        elif kind == T_LISSAJOUS or kind == T_FIGURE8:
            for a in range(3):
                amp = p[P_AMP + a]
                if kind == T_FIGURE8:
                    w = 2.0 * math.pi / p[P_PERIOD] * (2.0 if a == 1 else 1.0)
                    arg = w * t
                else:
                    w = 2.0 * math.pi * p[P_FREQ + a]
                    arg = w * t + p[P_PHASE + a]
                s, c = math.sin(arg), math.cos(arg)
                out[i, 1 + a] = p[P_CENTER + a] + amp * s
                out[i, 4 + a] = amp * w * c
                out[i, 7 + a] = -amp * w * w * s
        if yaw_kind == Y_SINE:
            w = 2.0 * math.pi / p[P_YAW_PERIOD]
            out[i, 10] = p[P_YAW_VALUE] + p[P_YAW_AMP] * math.sin(w * t)
            out[i, 11] = p[P_YAW_AMP] * w * math.cos(w * t)
        elif yaw_kind == Y_RATE:
            out[i, 10] = p[P_YAW_VALUE] + p[P_YAW_RATE] * t
            out[i, 11] = p[P_YAW_RATE]
        else:
            out[i, 10] = p[P_YAW_VALUE]
            out[i, 11] = 0.0
