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
"""

from __future__ import annotations

from itertools import combinations
from typing import Any

import numpy as np

Component = Any  # float or (N,) array


def sigma_modification(rate: Component, theta: Component, theta_nominal: Component, sigma_1_s: float) -> Component:
    """σ-modification: rate − σ·(θ − θ*). sigma_1_s ≥ 0 (1/s); θ* the nominal value."""
    if sigma_1_s < 0:
        raise ValueError("sigma_1_s must be ≥ 0")
    return rate - sigma_1_s * (theta - theta_nominal)


def e_modification(
    rate: Component, theta: Component, theta_nominal: Component, error_norm: Component, gain: float
) -> Component:
    """e-modification: rate − gain·|e|·(θ − θ*); error_norm = |e| (same units the gain inverts)."""
    if gain < 0:
        raise ValueError("gain must be ≥ 0")
    return rate - gain * np.abs(error_norm) * (theta - theta_nominal)


def dead_zone(error: Component, width: float) -> Component:
    """Continuous dead-zone: 0 inside |e| ≤ width, e ∓ width outside (same kind as the input)."""
    if width < 0:
        raise ValueError("width must be ≥ 0")
    out = np.sign(error) * np.maximum(np.abs(error) - width, 0.0)
    return float(out) if isinstance(error, (float, int)) else out


def dead_zone_gate(error_norm: Component, width: float) -> Component:
    """Switched dead-zone: 1.0 where |e| > width (adapt), 0.0 inside (freeze); multiply the rate."""
    if width < 0:
        raise ValueError("width must be ≥ 0")
    out = (np.abs(error_norm) > width).astype(float)
    return float(out) if isinstance(error_norm, (float, int)) else out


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
    indices (S, 3), mask (S, 3) and Aᵀ(AAᵀ)⁻¹ (S, 3, 3) (zero columns for the padding)."""
    idx_all, mask_all, pinv_all = [], [], []
    for k in (1, 2, 3):
        for idx in combinations(range(9), k):
            a = _NORMALS[list(idx)]
            gram = a @ a.T
            if abs(np.linalg.det(gram)) < 1e-9:
                continue
            pinv = np.zeros((3, 3))
            pinv[:, :k] = a.T @ np.linalg.inv(gram)
            idx_all.append(list(idx) + [0] * (3 - k))
            mask_all.append([True] * k + [False] * (3 - k))
            pinv_all.append(pinv)
    return np.array(idx_all), np.array(mask_all), np.array(pinv_all)


_SET_IDX, _SET_MASK, _SET_PINV = _active_sets()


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
    Returns the same kind as given (floats or arrays). Points already inside are returned as is.

    Method: the nearest point of a convex polytope lies in the relative interior of one face, so it
    is the projection onto that face's affine hull; enumerate every active set of ≤ 3 constraints,
    keep the feasible candidates and take the nearest (exact, vectorised over the candidates)."""
    scalar = all(isinstance(v, (float, int)) for v in (ix, iy, iz))
    x = np.stack(np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (ix, iy, iz))), axis=-1)
    x = np.atleast_2d(x)
    n = x.shape[0]
    lo = _per_axis(lower_kg_m2, n)
    hi = _per_axis(upper_kg_m2, n)
    if np.any(lo <= 0):
        raise ValueError("lower_kg_m2 must be positive (inertia is positive)")
    if np.any(hi < lo):
        raise ValueError("upper_kg_m2 must be ≥ lower_kg_m2")
    m = float(triangle_margin_kg_m2)
    c = np.concatenate([lo, -hi, np.full((n, 3), m)], axis=1)  # (n, 9): normals·I ≥ c
    tol = 1e-12 * max(1.0, float(np.max(np.abs(x[np.isfinite(x)]), initial=1.0)))

    def feasible(y: np.ndarray) -> np.ndarray:
        return np.all(y @ _NORMALS.T >= c - tol, axis=1)

    inside = feasible(x)
    if np.all(inside):  # the common case in an adaptive loop: nothing to do, and cheap
        return (float(x[0, 0]), float(x[0, 1]), float(x[0, 2])) if scalar else (x[:, 0], x[:, 1], x[:, 2])
    # All candidates at once: y_s = x − (A_s·x − c_s)·(A_s^T(A_sA_s^T)⁻¹)^T for every active set s.
    finite = np.isfinite(c)
    slack = x @ _NORMALS.T - np.where(finite, c, 0.0)  # (n, 9)
    resid = np.where(_SET_MASK[None], slack[:, _SET_IDX], 0.0)  # (n, S, 3)
    cand = x[:, None, :] - np.einsum("nsk,sjk->nsj", resid, _SET_PINV)  # (n, S, 3)
    usable = np.all(finite[:, _SET_IDX] | ~_SET_MASK[None], axis=2)  # an infinite bound is never active
    ok = usable & np.all(cand @ _NORMALS.T >= c[:, None, :] - tol, axis=2)
    dist = np.where(ok, np.sum((cand - x[:, None, :]) ** 2, axis=2), np.inf)
    pick = np.argmin(dist, axis=1)
    rows = np.arange(n)
    # A non-finite point (a flight whose estimate is lost, which its guard reports) stays as it
    # is: it says nothing about the bounds, and the other flights of a batch go on.
    keep = inside | ~np.isfinite(x).all(axis=1)
    best = np.where(keep[:, None], x, cand[rows, pick])
    best_d = np.where(keep, 0.0, dist[rows, pick])
    if np.any(~np.isfinite(best_d)):
        raise ValueError("the consistent-inertia set is empty for these bounds")
    if scalar:
        return float(best[0, 0]), float(best[0, 1]), float(best[0, 2])
    return best[:, 0], best[:, 1], best[:, 2]


def _per_axis(bound: Any, n: int) -> np.ndarray:
    """A scalar, three per-axis values or three (N,) arrays → (n, 3)."""
    if np.ndim(bound) == 0:
        return np.full((n, 3), float(bound))
    parts = [np.broadcast_to(np.asarray(b, dtype=float), (n,)) for b in bound]
    if len(parts) != 3:
        raise ValueError("per-axis bounds need three values")
    return np.stack(parts, axis=1)


def is_consistent_inertia(ix: Component, iy: Component, iz: Component, tol_kg_m2: float = 1e-12) -> Component:
    """True where (Ix, Iy, Iz) is positive and satisfies the three triangle inequalities."""
    ix, iy, iz = (np.asarray(v, dtype=float) for v in (ix, iy, iz))
    ok = (ix > 0) & (iy > 0) & (iz > 0)
    ok &= (ix + iy >= iz - tol_kg_m2) & (iy + iz >= ix - tol_kg_m2) & (iz + ix >= iy - tol_kg_m2)
    return bool(ok) if ok.ndim == 0 else ok
