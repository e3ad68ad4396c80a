"""Motion-capture-like position (and velocity) measurement. Pure numpy.

The cameras capture at their own rate ``rate_hz`` (capture times t0 + j/rate); a capture is the
true position plus white Gaussian noise (σ = ``noise_std_m`` per axis, independent per capture),
and it reaches the controller ``latency_s`` after its capture; between arrivals the controller
holds the last one (sample and hold). Captures and arrivals happen at the control updates that
call :meth:`Mocap.measure`: with a capture period and a latency that are whole multiples of the
control period (the intended use) the timing is exact; otherwise each event takes effect at the
first control update at or after its time.

``accel_m_s2`` holds the raw second difference of the captures (for consumers that filter it).

Velocity, as a real stack gets it: the difference of successive captures over their capture
times (the stack timestamps a frame with its capture time), then optionally a first-order
low-pass at ``velocity_cutoff_hz`` (exact discretisation, α = 1 − exp(−2π·f_c·T)); None gives
the raw difference (σ_v = √2·σ/T: 0.07 m/s at 0.5 mm and 100 Hz).

Defaults and sources: 100 Hz (a common streaming rate in aerial-robotics labs; Vicon and
OptiTrack cameras run at 100–360 Hz), σ = 0.5 mm (vendors state sub-millimetre precision;
Merriaux et al., "A Study of Vicon System Positioning Performance", Sensors 17(7):1591, 2017,
measured sub-millimetre static errors and errors of the order of a millimetre on moving
targets), 10 ms latency (camera exposure and processing of a few ms plus network and radio
link; an assumption, not a vendor figure), velocity low-pass at 10 Hz (an assumption).

At reset the held output is a noisy capture of the initial position and the initial true
velocity (the stack has been running before the flight starts), and the first in-flight
capture is taken at t0.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Sequence

import numpy as np

from quadadapt.seeding import BlockNormal, flight_generators

_EPS_S = 1e-9


class Mocap:
    """Sample-and-hold noisy position with latency, and velocity by differencing (+ low-pass).

    Parameters:
        rate_hz: capture rate.
        noise_std_m: σ of the position noise per axis.
        latency_s: capture-to-controller latency.
        velocity_cutoff_hz: low-pass cut-off of the differenced velocity, or None for none.
    """

    def __init__(
        self,
        *,
        rate_hz: float = 100.0,
        noise_std_m: float = 0.5e-3,
        latency_s: float = 0.010,
        velocity_cutoff_hz: float | None = 10.0,
    ) -> None:
        if rate_hz <= 0.0 or latency_s < 0.0 or noise_std_m < 0.0:
            raise ValueError("rate_hz > 0, latency_s ≥ 0 and noise_std_m ≥ 0 are required")
        self.rate_hz = float(rate_hz)
        self.noise_std_m = float(noise_std_m)
        self.latency_s = float(latency_s)
        self.velocity_cutoff_hz = None if velocity_cutoff_hz is None else float(velocity_cutoff_hz)

    def reset(self, n: int, rng: np.random.Generator, t_s: float, pos_m: np.ndarray,
              vel_m_s: np.ndarray) -> None:
        self.reset_flights(flight_generators(rng, n), t_s, pos_m, vel_m_s)

    def reset_flights(self, rngs: Sequence[np.random.Generator], t_s: float, pos_m: np.ndarray,
                      vel_m_s: np.ndarray) -> None:
        self._noise = BlockNormal(rngs, 3, 1024)
        self._t0 = float(t_s)
        self._j = 0  # index of the next capture
        self._pending: deque[tuple[float, float, np.ndarray]] = deque()  # (arrival, capture t, pos)
        self.pos_m = np.array(pos_m, dtype=float) + self.noise_std_m * self._noise()
        self.vel_m_s = np.array(vel_m_s, dtype=float)
        # A virtual capture one period earlier on the initial velocity, so the first difference
        # is the velocity, not a jump.
        self._last_capture_t = self._t0 - 1.0 / self.rate_hz
        self._last_capture_pos = self.pos_m - self.vel_m_s / self.rate_hz
        self._last_v_raw = self.vel_m_s.copy()
        self.accel_m_s2 = np.zeros_like(self.vel_m_s)
        self.captured = False  # did the last call capture a frame (for logging)
        self.arrived = False   # did a frame arrive at the last call

    def measure(self, t_s: float, pos_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Held (position, velocity), (N, 3) each, at control time ``t_s`` given the true position."""
        period = 1.0 / self.rate_hz
        self.captured = False
        next_t = self._t0 + self._j * period
        if t_s >= next_t - _EPS_S:
            sample = np.array(pos_m, dtype=float) + self.noise_std_m * self._noise()
            self._pending.append((next_t + self.latency_s, next_t, sample))
            self.captured = True
            # More than one capture time since the last call (mocap faster than the loop): the
            # frame above stands for the latest; skip to the next capture time in the future.
            self._j = max(self._j + 1, int(math.floor((t_s - self._t0) / period + 1e-9)) + 1)
        self.arrived = False
        while self._pending and self._pending[0][0] <= t_s + _EPS_S:
            _, t_cap, p = self._pending.popleft()
            self._arrive(t_cap, p)
            self.arrived = True
        return self.pos_m, self.vel_m_s

    def _arrive(self, t_cap: float, p: np.ndarray) -> None:
        dt = t_cap - self._last_capture_t
        v_raw = (p - self._last_capture_pos) / dt
        # Raw second difference (noisy: σ ≈ √6·σ_p/T²); for a consumer that filters it hard,
        # e.g. the Mahony filter's acceleration compensation.
        self.accel_m_s2 = (v_raw - self._last_v_raw) / dt
        self._last_v_raw = v_raw
        if self.velocity_cutoff_hz is None:
            self.vel_m_s = v_raw
        else:
            alpha = 1.0 - math.exp(-2.0 * math.pi * self.velocity_cutoff_hz * dt)
            self.vel_m_s = self.vel_m_s + alpha * (v_raw - self.vel_m_s)
        self.pos_m = p
        self._last_capture_t = t_cap
        self._last_capture_pos = p
