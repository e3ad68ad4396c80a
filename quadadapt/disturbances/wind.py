"""Wind models: constant wind, Dryden turbulence, discrete "1 − cosine" gusts, and their sum.

World frame, z up, m/s. Pure numpy; randomness only from the generators handed to ``reset``
(``reset(n, rng, dt_s)`` = ``reset_flights(rng.spawn(n), dt_s)``, flight i drawing only from
its own generator; see :mod:`quadadapt.seeding`). Flights start at t = 0 unless
``reset_flights(..., t0_s=...)`` says otherwise.

Dryden turbulence (MIL-F-8785C §3.7.2.2 / MIL-HDBK-1797 Appendix, "Dryden form").
Spatial one-sided PSDs over the spatial frequency Ω (rad/m), ∫₀^∞ Φ dΩ = σ²::

    Φ_u(Ω) = σ_u² · (2 L_u/π) / (1 + (L_u Ω)²)
    Φ_v(Ω) = σ_v² · (L_v/π) · (1 + 3 (L_v Ω)²) / (1 + (L_v Ω)²)²      (Φ_w likewise with w)

Taylor's frozen-field hypothesis turns them into time series at airspeed V: ω = Ω·V,
Φ(ω) = Φ(Ω)/V. Shaping filters driven by unit white noise (two-sided PSD 1)::

    H_u(s) = σ_u √(2T_u) / (1 + T_u s)                 T = L/V
    H_v(s) = σ_v √T_v (1 + √3 T_v s) / (1 + T_v s)²    (H_w likewise)

These are discretised *exactly* for a white-noise input at the sample period h (the discrete
state transition e^{A h} and the process-noise covariance Q = ∫₀^h e^{Aτ}BBᵀe^{Aᵀτ} dτ, in
closed form), and each filter starts in its stationary distribution, so every sample has
variance σ² and the sampled process has exactly the autocovariance of the continuous one.
The one-sided PSD over f in Hz of the result is :func:`dryden_psd_hz`.

Low altitude (h < 1000 ft, MIL-F-8785C convention), h in feet, W₂₀ the wind speed at 20 ft
(6.1 m)::

    L_w = h,   L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    σ_w = 0.1 W₂₀,   σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4

MIL-HDBK-1797 writes the lateral/vertical forms with 2L_v, 2L_w in place of L_v, L_w and halves
those scales (L_u = 2L_v, L_w = h/2): the same spectra. The altitude is clamped to
[10 ft, 1000 ft], the range of the low-altitude model (our choice below 10 ft). The turbulence
axes: u along the mean wind (horizontal, at ``direction_rad`` from world x, counter-clockwise
about z), v horizontal to its left, w vertical (up; the processes are zero-mean and symmetric,
so the sign convention does not matter). The airspeed V defaults to W₂₀ (a hovering vehicle's
airspeed is the mean wind); pass ``airspeed_m_s`` for a flying one. The field is frozen in time
at the vehicle (the position argument is not used): right when the vehicle's own speed is small
against V.

Discrete gust (MIL-F-8785C §3.7.3 / MIL-HDBK-1797, the "1 − cosine" gust), x the distance into
the gust, d_m the gust length, V_m its amplitude::

    v(x) = 0 (x < 0),   (V_m/2)(1 − cos(π x/d_m)) (0 ≤ x ≤ d_m),   V_m (x > d_m)

"hold" keeps V_m after d_m (the standard's shape); "pulse" continues the cosine down to zero at
2 d_m (a gust that passes). In time, x = V·(t − t_start), i.e. the rise time is d_m/V.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from quadadapt.disturbances.base import Wind
from quadadapt.seeding import BlockNormal, child_generators, flight_generators

FT_M = 0.3048
_EPS = 1e-9
_SQRT3 = math.sqrt(3.0)


# ---------------------------------------------------------------------------- Dryden, analytic

def low_altitude_parameters(wind_speed_6m_m_s: float, altitude_m: float) -> dict[str, float]:
    """σ_u, σ_v, σ_w (m/s) and L_u, L_v, L_w (m) of the MIL-F-8785C low-altitude Dryden model."""
    h_ft = min(max(altitude_m / FT_M, 10.0), 1000.0)
    base = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * wind_speed_6m_m_s
    sigma_uv = sigma_w / base**0.4
    length_uv = h_ft / base**1.2 * FT_M
    return {"sigma_u_m_s": sigma_uv, "sigma_v_m_s": sigma_uv, "sigma_w_m_s": sigma_w,
            "length_u_m": length_uv, "length_v_m": length_uv, "length_w_m": h_ft * FT_M}


def dryden_psd_hz(f_hz: np.ndarray, sigma_m_s: float, length_m: float, airspeed_m_s: float,
                  longitudinal: bool) -> np.ndarray:
    """One-sided temporal PSD over f (Hz) of a Dryden component, (m/s)²/Hz; ∫₀^∞ df = σ²."""
    x = 2.0 * math.pi * np.asarray(f_hz, dtype=float) * length_m / airspeed_m_s  # L·Ω
    scale = sigma_m_s**2 * length_m / airspeed_m_s
    if longitudinal:
        return 4.0 * scale / (1.0 + x**2)
    return 2.0 * scale * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2


# ------------------------------------------------------------------ Dryden, exact discretisation

def _moments(c: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """∫₀^h τ^k e^{−cτ} dτ for k = 0, 1, 2; series for small c·h (the closed forms cancel)."""
    x = c * h
    e = np.exp(-x)
    i0 = -np.expm1(-x) / c
    i1 = (1.0 - e * (1.0 + x)) / c**2
    i2 = (2.0 - e * (x * x + 2.0 * x + 2.0)) / c**3
    small = x < 0.5
    if np.any(small):
        s0 = np.zeros_like(x)
        s1 = np.zeros_like(x)
        s2 = np.zeros_like(x)
        term = np.ones_like(x)  # (−x)^k / k!
        for k in range(25):
            s0 += term / (k + 1)
            s1 += term / (k + 2)
            s2 += term / (k + 3)
            term = term * (-x) / (k + 1)
        i0 = np.where(small, s0 * h, i0)
        i1 = np.where(small, s1 * h**2, i1)
        i2 = np.where(small, s2 * h**3, i2)
    return i0, i1, i2


class _FirstOrder:
    """Exact AR(1) of H(s) = σ√(2T)/(1+Ts): y ← φy + σ√(1−φ²)·n."""

    def __init__(self, sigma: np.ndarray, tau_s: np.ndarray, h: float, first: np.ndarray) -> None:
        self.phi = np.exp(-h / tau_s)
        self.q = sigma * np.sqrt(-np.expm1(-2.0 * h / tau_s))
        self.y = sigma * first  # stationary start

    def step(self, n: np.ndarray) -> np.ndarray:
        self.y = self.phi * self.y + self.q * n
        return self.y


class _SecondOrder:
    """Exact discretisation of H(s) = σ√T(1+√3Ts)/(1+Ts)² in the states y2 = n/(1+Ts),
    y1 = y2/(1+Ts); output σ√T·((1−√3)y1 + √3 y2)."""

    def __init__(self, sigma: np.ndarray, tau_s: np.ndarray, h: float, first: np.ndarray) -> None:
        t = tau_s
        e = np.exp(-h / t)
        self.a11, self.a12, self.a22 = e, e * h / t, e
        i0, i1, i2 = _moments(2.0 / t, h)
        q11, q12, q22 = i2 / t**4, i1 / t**3, i0 / t**2
        self.l11 = np.sqrt(q11)
        self.l21 = q12 / self.l11
        self.l22 = np.sqrt(np.maximum(q22 - self.l21**2, 0.0))
        self.k = sigma * np.sqrt(t)
        # Stationary covariance P = [[1, 1], [1, 2]]/(4T): Cholesky [[1, 0], [1, 1]]/√(4T).
        s = 1.0 / np.sqrt(4.0 * t)
        self.y1 = s * first[:, 0]
        self.y2 = s * (first[:, 0] + first[:, 1])

    def output(self) -> np.ndarray:
        return self.k * ((1.0 - _SQRT3) * self.y1 + _SQRT3 * self.y2)

    def step(self, n: np.ndarray) -> np.ndarray:
        w1 = self.l11 * n[:, 0]
        w2 = self.l21 * n[:, 0] + self.l22 * n[:, 1]
        self.y1, self.y2 = self.a11 * self.y1 + self.a12 * self.y2 + w1, self.a22 * self.y2 + w2
        return self.output()


# --------------------------------------------------------------------------------- the models

def _per_flight(x: float | Sequence[float] | np.ndarray, n: int) -> np.ndarray:
    return np.array(np.broadcast_to(np.asarray(x, dtype=float), (n,)), dtype=float)


class _Sampled(Wind):
    """A wind that is a function of time only (the frozen field at the vehicle)."""

    def reset(self, n: int, rng: np.random.Generator, dt_s: float) -> None:
        self.reset_flights(flight_generators(rng, n), dt_s)

    def reset_flights(self, rngs: Sequence[np.random.Generator], dt_s: float, t0_s: float = 0.0) -> None:
        self.n = len(rngs)
        self.dt_s = float(dt_s)
        self.t0_s = float(t0_s)

    def velocity_m_s(self, t_s: float, pos_m: np.ndarray) -> np.ndarray:
        return self.at(t_s)

    def at(self, t_s: float) -> np.ndarray:
        raise NotImplementedError


class ConstantWind(_Sampled):
    """A constant wind velocity, (3,) or per flight (N, 3), m/s, world frame."""

    def __init__(self, *, velocity_m_s: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)) -> None:
        self.velocity = np.asarray(velocity_m_s, dtype=float)
        self.calm = not np.any(self.velocity)

    def at(self, t_s: float) -> np.ndarray:
        return np.array(np.broadcast_to(self.velocity, (self.n, 3)))


class DrydenTurbulence(_Sampled):
    """Dryden turbulence (see the module docstring), sampled every ``dt_s`` and held between.

    Give either ``wind_speed_6m_m_s`` and ``altitude_m`` (the low-altitude intensities and
    scales), or the σ's and L's directly (a given value overrides the low-altitude one).
    Every parameter may be a scalar or per flight (N,).

    Parameters:
        wind_speed_6m_m_s: W₂₀, the mean wind speed at 6.1 m (20 ft).
        altitude_m: the flight altitude above ground.
        airspeed_m_s: V for the spatial → temporal conversion (default W₂₀).
        direction_rad: heading of the mean wind (the u axis) from world x, about z.
        sigma_u_m_s, sigma_v_m_s, sigma_w_m_s: intensities.
        length_u_m, length_v_m, length_w_m: scale lengths (MIL-F-8785C convention).
    """

    def __init__(
        self,
        *,
        wind_speed_6m_m_s: float | None = None,
        altitude_m: float | None = None,
        airspeed_m_s: float | Sequence[float] | None = None,
        direction_rad: float | Sequence[float] = 0.0,
        sigma_u_m_s: float | Sequence[float] | None = None,
        sigma_v_m_s: float | Sequence[float] | None = None,
        sigma_w_m_s: float | Sequence[float] | None = None,
        length_u_m: float | Sequence[float] | None = None,
        length_v_m: float | Sequence[float] | None = None,
        length_w_m: float | Sequence[float] | None = None,
    ) -> None:
        p: dict = {}
        if wind_speed_6m_m_s is not None:
            if altitude_m is None:
                raise ValueError("wind_speed_6m_m_s needs altitude_m")
            p = low_altitude_parameters(wind_speed_6m_m_s, altitude_m)
        given = dict(sigma_u_m_s=sigma_u_m_s, sigma_v_m_s=sigma_v_m_s, sigma_w_m_s=sigma_w_m_s,
                     length_u_m=length_u_m, length_v_m=length_v_m, length_w_m=length_w_m)
        p.update({k: v for k, v in given.items() if v is not None})
        missing = sorted(set(given) - set(p))
        if missing:
            raise ValueError(f"Dryden turbulence needs {missing} (or wind_speed_6m_m_s and altitude_m)")
        if airspeed_m_s is None:
            if wind_speed_6m_m_s is None:
                raise ValueError("airspeed_m_s is required when wind_speed_6m_m_s is not given")
            airspeed_m_s = wind_speed_6m_m_s
        self.params = p
        self.airspeed_m_s = airspeed_m_s
        self.direction_rad = direction_rad
        self.calm = not any(np.any(np.asarray(p[k]) != 0.0) for k in ("sigma_u_m_s", "sigma_v_m_s", "sigma_w_m_s"))

    def reset_flights(self, rngs: Sequence[np.random.Generator], dt_s: float, t0_s: float = 0.0) -> None:
        super().reset_flights(rngs, dt_s, t0_s)
        n, h = self.n, self.dt_s
        v = _per_flight(self.airspeed_m_s, n)
        if np.any(v <= 0.0):
            raise ValueError("the Dryden model needs a positive airspeed (Taylor's hypothesis)")
        f = {k: _per_flight(x, n) for k, x in self.params.items()}
        # One stream of 5 normals per sample and flight: [u, v1, v2, w1, w2]; the stationary
        # initial state takes the first draw of the same stream.
        self._noise = BlockNormal(rngs, 5, 1024)
        first = self._noise()
        self._u = _FirstOrder(f["sigma_u_m_s"], f["length_u_m"] / v, h, first[:, 0])
        self._v = _SecondOrder(f["sigma_v_m_s"], f["length_v_m"] / v, h, first[:, 1:3])
        self._w = _SecondOrder(f["sigma_w_m_s"], f["length_w_m"] / v, h, first[:, 3:5])
        psi = _per_flight(self.direction_rad, n)
        c, s = np.cos(psi), np.sin(psi)
        zero, one = np.zeros(n), np.ones(n)
        # Columns u, v, w of the turbulence axes in the world frame, (N, 3, 3).
        self._axes = np.stack([np.stack([c, s, zero], -1), np.stack([-s, c, zero], -1),
                               np.stack([zero, zero, one], -1)], axis=-1)
        self._k = 0
        self._uvw = np.stack([self._u.y, self._v.output(), self._w.output()], axis=-1)

    def at(self, t_s: float) -> np.ndarray:
        k = int(math.floor((t_s - self.t0_s) / self.dt_s + 1e-6))
        if k < self._k:
            raise ValueError(f"the turbulence runs forwards only: sample {k} after {self._k}")
        while self._k < k:
            n = self._noise()
            self._uvw = np.stack([self._u.step(n[:, 0]), self._v.step(n[:, 1:3]),
                                  self._w.step(n[:, 3:5])], axis=-1)
            self._k += 1
        return self.turbulence_frame_to_world(self._uvw)

    def turbulence_frame_to_world(self, uvw: np.ndarray) -> np.ndarray:
        return np.einsum("nij,nj->ni", self._axes, uvw)

    @property
    def uvw_m_s(self) -> np.ndarray:
        """(N, 3) the current sample in the turbulence axes (u, v, w)."""
        return self._uvw


class DiscreteGust(_Sampled):
    """A "1 − cosine" gust (see the module docstring). Give the rise as ``rise_s``, or as the
    gust length ``length_m`` (d_m) and ``airspeed_m_s``. start, amplitude and rise may be per
    flight (N,); direction (3,) or (N, 3) (normalised here).

    Parameters:
        start_s: time the gust front reaches the vehicle.
        amplitude_m_s: V_m.
        direction: the gust's direction, world frame.
        rise_s: time to reach V_m (d_m/V).
        length_m, airspeed_m_s: d_m and V, the alternative to ``rise_s``.
        shape: "hold" (the standard's: stays at V_m) or "pulse" (back to zero at 2·rise).
    """

    def __init__(
        self,
        *,
        start_s: float | Sequence[float],
        amplitude_m_s: float | Sequence[float],
        direction: Sequence[float] | np.ndarray = (1.0, 0.0, 0.0),
        rise_s: float | Sequence[float] | None = None,
        length_m: float | Sequence[float] | None = None,
        airspeed_m_s: float | Sequence[float] | None = None,
        shape: str = "hold",
    ) -> None:
        if shape not in ("hold", "pulse"):
            raise ValueError(f"shape must be 'hold' or 'pulse', got {shape!r}")
        if rise_s is None:
            if length_m is None or airspeed_m_s is None:
                raise ValueError("give rise_s, or length_m and airspeed_m_s")
            rise_s = np.asarray(length_m, dtype=float) / np.asarray(airspeed_m_s, dtype=float)
        if np.any(np.asarray(rise_s) <= 0.0):
            raise ValueError("the gust's rise must be positive")
        d = np.asarray(direction, dtype=float)
        self.direction = d / np.linalg.norm(d, axis=-1, keepdims=True)
        self.start_s = start_s
        self.amplitude_m_s = amplitude_m_s
        self.rise_s = rise_s
        self.shape = shape
        self.calm = not np.any(np.asarray(amplitude_m_s) != 0.0)

    def reset_flights(self, rngs: Sequence[np.random.Generator], dt_s: float, t0_s: float = 0.0) -> None:
        super().reset_flights(rngs, dt_s, t0_s)
        self._start = _per_flight(self.start_s, self.n)
        self._amp = _per_flight(self.amplitude_m_s, self.n)
        self._rise = _per_flight(self.rise_s, self.n)
        self._dir = np.array(np.broadcast_to(self.direction, (self.n, 3)))

    def magnitude_m_s(self, t_s: float) -> np.ndarray:
        """(N,) the gust speed along its direction."""
        x = (t_s - self._start) / self._rise  # distance into the gust in units of d_m
        end = 1.0 if self.shape == "hold" else 2.0
        inside = 0.5 * self._amp * (1.0 - np.cos(np.pi * np.clip(x, 0.0, end)))
        out = np.where(x < 0.0, 0.0, inside)
        return out if self.shape == "hold" else np.where(x > 2.0, 0.0, out)

    def at(self, t_s: float) -> np.ndarray:
        return self.magnitude_m_s(t_s)[:, None] * self._dir


class WindField(_Sampled):
    """The sum of wind components (e.g. constant + Dryden + gusts). Each flight's generator is
    split into one child per component, in the order given (see the module docstring)."""

    def __init__(self, components: Sequence[Wind]) -> None:
        self.components = list(components)
        self.calm = all(c.calm for c in self.components)

    def reset_flights(self, rngs: Sequence[np.random.Generator], dt_s: float, t0_s: float = 0.0) -> None:
        super().reset_flights(rngs, dt_s, t0_s)
        slots = child_generators(rngs, max(len(self.components), 1))
        for c, g in zip(self.components, slots):
            if isinstance(c, _Sampled):
                c.reset_flights(g, dt_s, t0_s)
            else:
                # A plain Wind: one generator for its N flights (its own spawning rule applies).
                c.reset(self.n, g[0], dt_s)

    def velocity_m_s(self, t_s: float, pos_m: np.ndarray) -> np.ndarray:
        total = np.zeros((self.n, 3))
        for c in self.components:
            total = total + c.velocity_m_s(t_s, pos_m)
        return total
