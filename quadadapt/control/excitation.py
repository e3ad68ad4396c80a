"""A designed excitation manoeuvre: the Lissajous path and swinging heading, within the
vehicle's tilt and rotor limits, that make the inertia regression's information matrix largest
in its weakest direction over a short flight.

The family: per axis ``A_i·sin(2π f_i t + φ_i)`` about a centre, and a heading
``ψ_A·sin(2π t / T_ψ)``. For a candidate, differential flatness with the *nominal* vehicle gives
the attitude the outer loop will ask for (thrust along ``a + g·z + (kt/m)·v``, heading ψ), its
body rates ω and accelerations ω̇ (differenced on a fine grid: this is design, not estimation),
the torque ``τ = I·ω̇ + ω × I·ω`` and the rotor thrusts through the mixer. The score is the
smallest eigenvalue of the information matrix ``Σ Φᵀ Φ·dt`` of the torque regression
``Φ·(Ix, Iy, Iz)/I_nom = τ`` (rows ``[ṗ, −qr, qr]``, ``[rp, q̇, −rp]``, ``[−pq, pq, ṙ]``, scaled
by the nominal inertia so the three axes weigh alike); a candidate whose tilt exceeds the limit,
or whose rotor thrusts leave ``[low, high]·f_max``, is infeasible. A seeded random search over
the family keeps the best feasible candidate: the result is a plain ``lissajous`` trajectory
with a ``sine`` heading, so it is flown (and compiled) like any other.
Pure numpy; deterministic for a given seed.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from quadadapt.control.mixer import Mixer, rotor_layout


@dataclass(frozen=True)
class ExcitationDesign:
    """The designed coefficients, and what the design predicts for them."""

    amplitude_m: tuple[float, float, float]
    frequency_hz: tuple[float, float, float]
    phase_rad: tuple[float, float, float]
    yaw_amplitude_rad: float
    yaw_period_s: float
    min_eigenvalue: float  # of the scaled information matrix over the horizon, s
    max_tilt_deg: float
    thrust_range_n: tuple[float, float]
    candidates: int
    feasible: int


def _evaluate(amp, freq, phase, yaw_amp, yaw_period, t, mass_kg, drag_kt, g, inertia, mixer_inv, f_max, limits):
    w = 2.0 * np.pi * freq
    arg = w * t[:, None] + phase
    vel = amp * w * np.cos(arg)
    acc = -amp * w * w * np.sin(arg)
    a = acc + (drag_kt / mass_kg) * vel
    a[:, 2] += g
    norm = np.linalg.norm(a, axis=1)
    b3 = a / norm[:, None]
    tilt = np.degrees(np.arccos(np.clip(b3[:, 2], -1.0, 1.0)))
    low, high, tilt_max = limits
    if not np.max(tilt) <= tilt_max:  # infeasible already: skip the costly rest (most candidates end here)
        return False, math.nan, float(np.max(tilt)), (math.nan, math.nan)
    psi = yaw_amp * np.sin(2.0 * np.pi * t / yaw_period)
    b1c = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=1)
    b2 = np.cross(b3, b1c)
    b2 /= np.linalg.norm(b2, axis=1)[:, None]
    b1 = np.cross(b2, b3)
    rot = np.stack([b1, b2, b3], axis=2)  # body → world, columns b1 b2 b3
    dt = t[1] - t[0]
    rdot = np.gradient(rot, dt, axis=0)
    skew = np.einsum("nji,njk->nik", rot, rdot)  # Rᵀ·Ṙ = [ω]×
    omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
    omega_dot = np.gradient(omega, dt, axis=0)
    p, q, r = omega.T
    pd, qd, rd = omega_dot.T
    ix, iy, iz = inertia
    tau = np.stack([ix * pd + (iz - iy) * q * r, iy * qd + (ix - iz) * r * p, iz * rd + (iy - ix) * p * q], axis=1)
    thrust = np.concatenate([(mass_kg * norm)[:, None], tau], axis=1) @ mixer_inv.T
    feasible = bool(np.max(tilt) <= tilt_max and np.min(thrust) >= low * f_max and np.max(thrust) <= high * f_max)
    rows = np.stack([
        np.stack([pd, -q * r, q * r], axis=1),
        np.stack([r * p, qd, -r * p], axis=1),
        np.stack([-p * q, p * q, rd], axis=1),
    ], axis=1) * np.asarray(inertia)  # scaled parameters θ_i / I_nom,i
    info = np.einsum("nri,nrj->ij", rows, rows) * dt
    return feasible, float(np.linalg.eigvalsh(info)[0]), float(np.max(tilt)), (float(np.min(thrust)), float(np.max(thrust)))


# The search's cost is candidates × time samples evaluations of the flatness map above (1-3 µs
# each on one core: 1.5-3 s at this bound, measured on a loaded 2-core machine); the scenario
# refuses settings above it before anything flies (the default, 400 × 1001, is 2.5× below).
MAX_DESIGN_EVALUATIONS = 1_000_000


def time_samples(horizon_s: float) -> int:
    """The number of time samples the design evaluates each candidate on over ``horizon_s``."""
    return max(200, int(round(horizon_s * 200))) + 1


@functools.lru_cache(maxsize=32)
def design_excitation(horizon_s: float, max_tilt_deg: float, thrust_low: float, thrust_high: float, max_amplitude_m: float,
                      max_frequency_hz: float, mass_kg: float, drag_kt: float, gravity_m_s2: float,
                      inertia_kg_m2: tuple[float, float, float], arm_length_m: float, yaw_coeff_m: float,
                      f_max_n: float, candidates: int = 400, seed: int = 0) -> ExcitationDesign:
    """The best feasible candidate of a seeded random search (see the module docstring).
    ``thrust_low``/``thrust_high``: the allowed rotor thrust band as fractions of ``f_max_n``,
    leaving room for the feedback. Raises ValueError (one line, no field name) if no candidate
    is feasible or the search would exceed :data:`MAX_DESIGN_EVALUATIONS`."""
    work = candidates * time_samples(horizon_s)
    if work > MAX_DESIGN_EVALUATIONS:
        raise ValueError(f"{candidates:,} candidates on {time_samples(horizon_s):,} time samples (horizon {horizon_s:g} s) "
                         f"are {work:,} evaluations; at most {MAX_DESIGN_EVALUATIONS:,} (a few seconds of search): "
                         "lower candidates or horizon_s")
    rng = np.random.default_rng(seed)
    positions, spins = rotor_layout(arm_length_m)
    mixer_inv = Mixer(positions, spins, yaw_coeff_m).inverse
    t = np.linspace(0.0, horizon_s, time_samples(horizon_s))
    inertia = tuple(float(x) for x in inertia_kg_m2)
    limits = (thrust_low, thrust_high, max_tilt_deg)
    best, n_feasible = None, 0
    for _ in range(candidates):
        amp = rng.uniform(0.0, max_amplitude_m, 3) * np.array([1.0, 1.0, 0.4])
        freq = rng.uniform(0.15, max_frequency_hz, 3)
        phase = rng.uniform(0.0, 2.0 * math.pi, 3)
        yaw_amp = float(rng.uniform(0.0, 1.5))
        yaw_period = float(rng.uniform(1.0, 6.0))
        ok, score, tilt, band = _evaluate(amp, freq, phase, yaw_amp, yaw_period, t, mass_kg, drag_kt, gravity_m_s2, inertia,
                                          mixer_inv, f_max_n, limits)
        if not ok:
            continue
        n_feasible += 1
        if best is None or score > best[0]:
            best = (score, amp, freq, phase, yaw_amp, yaw_period, tilt, band)
    if best is None:
        raise ValueError(f"none of the {candidates:,} excitation candidates fits the tilt limit ({max_tilt_deg:g} deg) and "
                         f"the rotor thrust band ({thrust_low:g}..{thrust_high:g} x {f_max_n:.4g} N; hover needs "
                         f"{mass_kg * gravity_m_s2 / 4.0:.4g} N per rotor); raise max_tilt_deg or widen thrust_band, "
                         "or lower max_amplitude_m or max_frequency_hz")
    score, amp, freq, phase, yaw_amp, yaw_period, tilt, band = best
    return ExcitationDesign(tuple(float(x) for x in amp), tuple(float(x) for x in freq), tuple(float(x) for x in phase),
                            yaw_amp, yaw_period, score, tilt, band, candidates, n_feasible)
