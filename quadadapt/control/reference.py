"""Analytic reference trajectories: position, velocity and acceleration in the world frame (m,
m/s, m/s²), and a desired yaw ψd (rad, continuous, not wrapped) with its rate (rad/s).

Every trajectory is a pure function of time, so its derivatives are exact, and a sample is the
same wherever and however often it is taken.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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
        if self.type == "constant":
            return self.value_rad, 0.0
        if self.type == "sine":
            w = 2.0 * math.pi / self.period_s
            return self.value_rad + self.amplitude_rad * math.sin(w * t), self.amplitude_rad * w * math.cos(w * t)
        if self.type == "rate":
            return self.value_rad + self.rate_rad_s * t, self.rate_rad_s
        raise ValueError(f"trajectory.yaw.type: unknown {self.type!r}")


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
        c = np.asarray(self.center_m, dtype=float)
        zero = np.zeros(3)
        if self.type == "hover":
            pos, vel, acc = c, zero, zero
        elif self.type == "step":
            pos, vel, acc = (c + np.asarray(self.step_m) if t >= self.step_time_s else c), zero, zero
        elif self.type in ("circle", "helix"):
            w = 2.0 * math.pi / self.period_s
            r = self.radius_m
            cw, sw = math.cos(w * t), math.sin(w * t)
            climb = self.climb_rate_m_s if self.type == "helix" else 0.0
            pos = c + np.array([r * cw, r * sw, climb * t])
            vel = np.array([-r * w * sw, r * w * cw, climb])
            acc = np.array([-r * w * w * cw, -r * w * w * sw, 0.0])
        elif self.type in ("lissajous", "figure8"):
            amp = np.asarray(self.amplitude_m, dtype=float)
            if self.type == "figure8":
                w = 2.0 * math.pi / self.period_s * np.array([1.0, 2.0, 1.0])
                arg = w * t
            else:
                w = 2.0 * math.pi * np.asarray(self.frequency_hz, dtype=float)
                arg = w * t + np.asarray(self.phase_rad, dtype=float)
            pos = c + amp * np.sin(arg)
            vel = amp * w * np.cos(arg)
            acc = -amp * w * w * np.sin(arg)
        else:
            raise ValueError(f"trajectory.type: unknown {self.type!r}")
        yaw, yaw_rate = self.yaw(t)
        return Reference(pos, vel, acc, yaw, yaw_rate)

    def sample_rows(self, times_s: np.ndarray) -> np.ndarray:
        """Rows ``(t, pos (3), vel (3), acc (3), yaw)`` for many times at once (the compiled path
        samples a block of control periods ahead). The same operations as :meth:`__call__`, element
        by element (math where it uses math, numpy where it uses numpy), so every row equals the
        sample ``self(t)`` bit for bit (tested)."""
        t = np.asarray(times_s, dtype=float)
        n = len(t)
        out = np.zeros((n, 11))
        out[:, 0] = t
        c = np.asarray(self.center_m, dtype=float)
        if self.type == "hover":
            out[:, 1:4] = c
        elif self.type == "step":
            out[:, 1:4] = c
            after = t >= self.step_time_s
            out[after, 1:4] = c + np.asarray(self.step_m)
        elif self.type in ("circle", "helix"):
            w = 2.0 * math.pi / self.period_s
            r = self.radius_m
            climb = self.climb_rate_m_s if self.type == "helix" else 0.0
            cw = np.array([math.cos(w * x) for x in t.tolist()])
            sw = np.array([math.sin(w * x) for x in t.tolist()])
            out[:, 1] = c[0] + r * cw
            out[:, 2] = c[1] + r * sw
            out[:, 3] = c[2] + climb * t
            out[:, 4] = -r * w * sw
            out[:, 5] = r * w * cw
            out[:, 6] = climb
            out[:, 7] = -r * w * w * cw
            out[:, 8] = -r * w * w * sw
        elif self.type in ("lissajous", "figure8"):
            amp = np.asarray(self.amplitude_m, dtype=float)
            if self.type == "figure8":
                w = 2.0 * math.pi / self.period_s * np.array([1.0, 2.0, 1.0])
                arg = w * t[:, None]
            else:
                w = 2.0 * math.pi * np.asarray(self.frequency_hz, dtype=float)
                arg = w * t[:, None] + np.asarray(self.phase_rad, dtype=float)
            out[:, 1:4] = c + amp * np.sin(arg)
            out[:, 4:7] = amp * w * np.cos(arg)
            out[:, 7:10] = -amp * w * w * np.sin(arg)
        else:
            raise ValueError(f"trajectory.type: unknown {self.type!r}")
        yaw = self.yaw
        if yaw.type == "constant":
            out[:, 10] = yaw.value_rad
        elif yaw.type == "rate":
            out[:, 10] = yaw.value_rad + yaw.rate_rad_s * t
        elif yaw.type == "sine":  # math.sin per element, as YawProfile does
            w, sin, v, a = 2.0 * math.pi / yaw.period_s, math.sin, yaw.value_rad, yaw.amplitude_rad
            out[:, 10] = [v + a * sin(w * x) for x in t.tolist()]
        else:
            out[:, 10] = [yaw(x)[0] for x in t.tolist()]
        return out
