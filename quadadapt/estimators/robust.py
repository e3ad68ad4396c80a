"""Robust modifications of adaptive laws, as pure functions (floats or (N,) arrays, component-wise).

The paper's law (and any gradient law here) is dθ/dt = g(t), with g its adaptation signal. Under
unmodelled torques, noise or lost excitation a pure integrator drifts (parameter drift, Ioannou &
Sun 1996, §8.3). The classic fixes, each returning a modified rate or a projected value:

- σ-modification (leakage; Ioannou & Kokotović 1983; Ioannou & Sun 1996, §8.4.1):
      dθ/dt = g − σ·(θ − θ*)                      θ* a nominal value, σ ≥ 0 (1/s)
- e-modification (Narendra & Annaswamy 1987):
      dθ/dt = g − ν_e·|e|·(θ − θ*)                leakage scaled by the tracking-error norm, so it
                                                  vanishes when tracking is perfect
- dead-zone (Peterson & Narendra 1982; Ioannou & Sun 1996, §8.4.4): adapt only on errors
  larger than the noise/disturbance level d₀:
      e_dz = e − d₀·sat(e/d₀)     (continuous version: no chattering at the edge)
  or switched: g·1[|e| > d₀].
- projection onto physically consistent inertia (Ioannou & Sun 1996, §4.11.3, projection onto a
  convex set): the Euclidean projection of (Ix, Iy, Iz) onto
      {lower ≤ I ≤ upper,  Ix + Iy ≥ Iz + m,  Iy + Iz ≥ Ix + m,  Iz + Ix ≥ Iy + m}
  (the triangle inequalities every rigid body's principal moments satisfy; m ≥ 0 a margin),
  a convex polytope. Applied after each discrete update, projection never increases the distance
  to a truth inside the set, so it keeps the Lyapunov argument (Ioannou & Sun, Thm 4.11.1).

Stage form (:mod:`quadadapt.jit`): each formula is written once, as a kernel (scalars, or one
flight's row), and the paper's law and composite adaptation call these kernels inside their own
update kernels. The public functions below are Python wrappers over the same kernels: they check
their arguments (one-line errors) and convert floats / (N,) arrays.
"""

from __future__ import annotations

import math
from itertools import combinations
from typing import Any

import numpy as np

from quadadapt.jit import kernel, stack_zeros

Component = Any  # float or (N,) array


# ---------------------------------------------------------------------------- scalar kernels
@kernel
def sigma_rate(rate: float, theta: float, theta_nominal: float, sigma_1_s: float) -> float:
    """σ-modification of one rate: rate − σ·(θ − θ*)."""
    return rate - sigma_1_s * (theta - theta_nominal)


@kernel
def e_mod_rate(rate: float, theta: float, theta_nominal: float, error_norm: float, gain: float) -> float:
    """e-modification of one rate: rate − gain·|e|·(θ − θ*)."""
    return rate - gain * abs(error_norm) * (theta - theta_nominal)


@kernel
def dead_zone_value(error: float, width: float) -> float:
    """Continuous dead-zone of one value: 0 inside |e| ≤ width, e ∓ width outside."""
    mag = abs(error) - width
    if mag < 0.0:  # (a NaN stays NaN)
        mag = 0.0
    if error > 0.0:
        return mag
    if error < 0.0:
        return -mag
    return error * mag  # ±0 (or NaN), as np.sign(e)·(...)


@kernel
def dead_zone_gate_value(error_norm: float, width: float) -> float:
    """Switched dead-zone of one norm: 1.0 where |e| > width (adapt), 0.0 inside (freeze)."""
    return 1.0 if abs(error_norm) > width else 0.0


def _elementwise(fn, *args: Component) -> Component:
    """Apply a scalar kernel elementwise; floats in, a float out."""
    if all(np.ndim(a) == 0 for a in args):
        return float(fn(*(float(a) for a in args)))
    parts = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args))
    out = np.empty(parts[0].shape)
    flat = [p.ravel() for p in parts]
    res = out.ravel()
    for k in range(res.shape[0]):
        res[k] = fn(*(p[k] for p in flat))
    return out


def sigma_modification(rate: Component, theta: Component, theta_nominal: Component, sigma_1_s: float) -> Component:
    """σ-modification: rate − σ·(θ − θ*). sigma_1_s ≥ 0 (1/s); θ* the nominal value."""
    if sigma_1_s < 0:
        raise ValueError("sigma_1_s must be ≥ 0")
    return _elementwise(sigma_rate, rate, theta, theta_nominal, sigma_1_s)


def e_modification(
    rate: Component, theta: Component, theta_nominal: Component, error_norm: Component, gain: float
) -> Component:
    """e-modification: rate − gain·|e|·(θ − θ*); error_norm = |e| (same units the gain inverts)."""
    if gain < 0:
        raise ValueError("gain must be ≥ 0")
    return _elementwise(e_mod_rate, rate, theta, theta_nominal, error_norm, gain)


def dead_zone(error: Component, width: float) -> Component:
    """Continuous dead-zone: 0 inside |e| ≤ width, e ∓ width outside (same kind as the input)."""
    if width < 0:
        raise ValueError("width must be ≥ 0")
    return _elementwise(dead_zone_value, error, width)


def dead_zone_gate(error_norm: Component, width: float) -> Component:
    """Switched dead-zone: 1.0 where |e| > width (adapt), 0.0 inside (freeze); multiply the rate."""
    if width < 0:
        raise ValueError("width must be ≥ 0")
    return _elementwise(dead_zone_gate_value, error_norm, width)


# ------------------------------------------------------------ projection onto consistent inertia
# Constraint normals of the consistent-inertia polytope, n·I ≥ c:
#   rows 0–2: I_i ≥ lower_i; rows 3–5: −I_i ≥ −upper_i; rows 6–8: triangle inequalities.
_NORMALS = np.array(
    [
        [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0],
        [-1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0],
        [1.0, 1.0, -1.0], [-1.0, 1.0, 1.0], [1.0, -1.0, 1.0],
    ]
)


def _active_sets() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every set of ≤ 3 constraints with independent normals, stacked and padded to 3:
    indices (S, 3) int64, sizes (S,) int64 and Aᵀ(AAᵀ)⁻¹ (S, 3, 3) (zero columns for the padding)."""
    idx_all, size_all, pinv_all = [], [], []
    for k in (1, 2, 3):
        for idx in combinations(range(9), k):
            a = _NORMALS[list(idx)]
            gram = a @ a.T
            if abs(np.linalg.det(gram)) < 1e-9:
                continue
            pinv = np.zeros((3, 3))
            pinv[:, :k] = a.T @ np.linalg.inv(gram)
            idx_all.append(list(idx) + [0] * (3 - k))
            size_all.append(k)
            pinv_all.append(pinv)
    return np.array(idx_all, dtype=np.int64), np.array(size_all, dtype=np.int64), np.array(pinv_all)


# Module-level constants: numba freezes them into the compiled kernels.
_SET_IDX, _SET_SIZE, _SET_PINV = _active_sets()
N_SETS = _SET_IDX.shape[0]


@kernel
def _normal_dot(k: int, x0: float, x1: float, x2: float) -> float:
    """n_k·x for constraint k (the terms in index order)."""
    return _NORMALS[k, 0] * x0 + _NORMALS[k, 1] * x1 + _NORMALS[k, 2] * x2


@kernel
def project_consistent(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float, paired: bool) -> bool:
    """Project one point ``x`` (3,) (kg·m², principal axes) in place onto the consistent-inertia
    polytope {lo ≤ x ≤ hi, triangle inequalities with ``margin``}; lo/hi (3,), hi may be +inf.

    The nearest point of a convex polytope lies in the relative interior of one face, so it is
    the projection onto that face's affine hull: every active set of ≤ 3 constraints gives a
    candidate, the nearest feasible one wins (exact). A point inside (within 1e-12 relative) or
    non-finite (a lost estimate, reported by its guard) is left as it is. ``paired``: True when
    the caller projects one flight, False for a batch (the order of one 3-term sum; see below).
    Returns False (and writes NaN) only when the set is empty for these bounds."""
    x0, x1, x2 = x[0], x[1], x[2]
    if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(x2)):
        return True
    c = stack_zeros(9)
    for j in range(3):
        c[j] = lo[j]
        c[3 + j] = -hi[j]
        c[6 + j] = margin
    big = 1.0
    for v in (abs(x0), abs(x1), abs(x2)):
        if v > big:
            big = v
    tol = 1e-12 * big
    inside = True
    for k in range(9):
        if not _normal_dot(k, x0, x1, x2) >= c[k] - tol:
            inside = False
            break
    if inside:
        return True
    slack = stack_zeros(9)
    for k in range(9):
        slack[k] = _normal_dot(k, x0, x1, x2) - (c[k] if math.isfinite(c[k]) else 0.0)
    best_d = math.inf
    b0, b1, b2 = x0, x1, x2
    for s in range(N_SETS):
        size = _SET_SIZE[s]
        usable = True
        for t in range(size):
            if not math.isfinite(c[_SET_IDX[s, t]]):  # an infinite bound is never active
                usable = False
        if not usable:
            continue
        r0 = slack[_SET_IDX[s, 0]]
        r1 = slack[_SET_IDX[s, 1]] if size > 1 else 0.0
        r2 = slack[_SET_IDX[s, 2]] if size > 2 else 0.0
        cand = stack_zeros(3)
        for j in range(3):
            t0, t1, t2 = r0 * _SET_PINV[s, j, 0], r1 * _SET_PINV[s, j, 1], r2 * _SET_PINV[s, j, 2]
            # The summation order of the vectorised einsum this replaced (it followed the memory
            # layout numpy gave it: paired for one point, left to right for several), so that
            # every projected point is the same to the bit as before.
            cand[j] = x[j] - (((t0 + t2) + t1) if paired else ((t0 + t1) + t2))
        ok = True
        for k in range(9):
            if not _normal_dot(k, cand[0], cand[1], cand[2]) >= c[k] - tol:
                ok = False
                break
        if not ok:
            continue
        d = (cand[0] - x0) ** 2 + (cand[1] - x1) ** 2 + (cand[2] - x2) ** 2
        if d < best_d:
            best_d, b0, b1, b2 = d, cand[0], cand[1], cand[2]
    if best_d == math.inf:
        x[0] = x[1] = x[2] = math.nan
        return False
    x[0], x[1], x[2] = b0, b1, b2
    return True


@kernel
def project_inertia_rows(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float) -> bool:
    """:func:`project_consistent` for N points: x, lo, hi (N, 3), x in place. False if the set
    is empty for some flight's bounds (its row is NaN)."""
    ok = True
    for i in range(x.shape[0]):
        if not project_consistent(x[i], lo[i], hi[i], margin, x.shape[0] == 1):
            ok = False
    return ok


def project_inertia(
    ix: Component,
    iy: Component,
    iz: Component,
    lower_kg_m2: Any = 1e-6,
    upper_kg_m2: Any = np.inf,
    triangle_margin_kg_m2: float = 0.0,
) -> tuple[Component, Component, Component]:
    """Euclidean projection of (Ix, Iy, Iz) onto physically consistent principal inertia.

    lower_kg_m2 / upper_kg_m2: box bounds, a scalar or three per-axis values (each may be an (N,)
    array); lower must be positive. triangle_margin_kg_m2: require Ix + Iy ≥ Iz + margin (cyclic).
    Returns the same kind as given (floats or arrays). Points already inside are returned as is
    (:func:`project_consistent`, the kernel, says how)."""
    scalar = all(isinstance(v, (float, int)) for v in (ix, iy, iz))
    x = np.stack(np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (ix, iy, iz))), axis=-1)
    x = np.ascontiguousarray(np.atleast_2d(x))
    n = x.shape[0]
    lo = _per_axis(lower_kg_m2, n)
    hi = _per_axis(upper_kg_m2, n)
    if np.any(lo <= 0):
        raise ValueError("lower_kg_m2 must be positive (inertia is positive)")
    if np.any(hi < lo):
        raise ValueError("upper_kg_m2 must be ≥ lower_kg_m2")
    if not project_inertia_rows(x, lo, hi, float(triangle_margin_kg_m2)):
        raise ValueError("the consistent-inertia set is empty for these bounds")
    if scalar:
        return float(x[0, 0]), float(x[0, 1]), float(x[0, 2])
    return x[:, 0], x[:, 1], x[:, 2]


def _per_axis(bound: Any, n: int) -> np.ndarray:
    """A scalar, three per-axis values (floats or (N,) arrays) → (n, 3) float64."""
    if not isinstance(bound, (tuple, list)) and np.ndim(bound) == 0:
        return np.full((n, 3), float(bound))
    parts = [np.broadcast_to(np.asarray(b, dtype=float), (n,)) for b in bound]
    if len(parts) != 3:
        raise ValueError("per-axis bounds need three values")
    return np.ascontiguousarray(np.stack(parts, axis=1))


def is_consistent_inertia(ix: Component, iy: Component, iz: Component, tol_kg_m2: float = 1e-12) -> Component:
    """True where (Ix, Iy, Iz) is positive and satisfies the three triangle inequalities."""
    ix, iy, iz = (np.asarray(v, dtype=float) for v in (ix, iy, iz))
    ok = (ix > 0) & (iy > 0) & (iz > 0)
    ok &= (ix + iy >= iz - tol_kg_m2) & (iy + iz >= ix - tol_kg_m2) & (iz + ix >= iy - tol_kg_m2)
    return bool(ok) if ok.ndim == 0 else ok
