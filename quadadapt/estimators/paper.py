"""The paper's adaptation law (Theorem 3.1, (26)), corrected, as an estimator.

    dŴ1/dt = γ1 · f(ν2) ⊙ e
    dŴ2/dt = γ2 · e ⊙ (α·e + Ŵ1 ⊙ f(ν2) − N2d)

elementwise, with e = ν2 − ν2d and f = (q·r, p·r, p·q). Ŵ2 estimates diag(Ix, Iy, Iz) (it *is*
the inertia estimate) and Ŵ1 the ratios W1 = ((Iy−Iz)/Ix, (Iz−Ix)/Iy, (Ix−Iy)/Iz). The printed
paper has N2d = diag(ν2d); the Lyapunov proof only closes with N2d = diag(ν̇2d) (``law:
corrected``, the default; ``printed`` is kept so a user can see the difference). With the
Lyapunov function (28),

    V = ½|e|² + Σ (ŵ1ᵢ − w1ᵢ)²/(2γ1) + Σ (ŵ2ᵢ − Iᵢ)²/(2γ2·Iᵢ),

the corrected law gives dV/dt = −α|e|² along the ideal closed loop (tested term by term).

Choices beyond the paper (SPEC §4.3): projection onto a box (Ŵ2 within bounds, |Ŵ1| ≤ bound),
on by default; no adaptation in an update whose torque the rotors could not deliver
(``pause_on_saturation``); ``adapt=False`` freezes the estimates (the fixed baselines).
Component-wise (floats or (N,) arrays); imports neither MuJoCo, YAML nor Rerun.

Stage form (:mod:`quadadapt.jit`, :class:`~quadadapt.estimators.base.KernelEstimator`, KIND_PAPER):
the arithmetic is the kernels ``paper_reset``, ``paper_update``, ``paper_answer`` and
``paper_lyapunov`` below; :class:`PaperLaw` packs its parameters once and calls them.

    param_rows (N, P_WIDTH) float64, one row per flight (γ1, γ2, the box and the w1 bound may
        differ within a batch; the flags are per row too, 1.0 = on):
        P_GAMMA1, P_GAMMA2, P_W1_BOUND, P_INERTIA_MIN (3, kg·m²), P_INERTIA_MAX (3, kg·m²),
        P_SIGMA (1/s), P_E_MOD (s/rad), P_DEAD_ZONE (rad/s), P_CORRECTED, P_ADAPT, P_PROJECTION,
        P_PAUSE, P_CONSISTENT
    state (N, S_WIDTH) float64: S_W1 (3, Ŵ1), S_W2 (3, Ŵ2 = diag inertia, kg·m²), S_W1_STAR,
        S_W2_STAR (3 each: the starting estimates σ/e-modification leak towards), S_ADAPTING
        (1.0 while the last update adapted)

(``PaperLaw.params`` stays the :class:`PaperLawParams` record other modules read; the packed
rows are ``PaperLaw.param_rows``.) No random numbers are drawn.
Call the update kernel with the whole batch's arrays, not one flight's slice: the consistent
projection sums one 3-term product in the order the numpy code used, which depended on whether
the batch held one flight (``paired`` of :func:`.robust.project_consistent`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadadapt.estimators.base import (ANS_ADAPTING, ANS_INERTIA, ANS_W1, ANS_WIDTH, KIND_PAPER, SIG_ALPHA_E, SIG_E,
                                       SIG_NU, SIG_NU_D, SIG_NU_D_DOT, SIG_SAT, SIG_WIDTH, KernelEstimator,
                                       RateSignals, Vec3)
from quadadapt.estimators.robust import (dead_zone_gate_value, e_mod_rate, project_consistent, project_inertia_rows,
                                         sigma_rate)
from quadadapt.estimators.stage import signals_into
from quadadapt.jit import kernel, stack_zeros

LAWS = ("corrected", "printed")

# param_rows columns (see the module docstring).
P_GAMMA1, P_GAMMA2, P_W1_BOUND, P_INERTIA_MIN, P_INERTIA_MAX = 0, 1, 2, 3, 6
P_SIGMA, P_E_MOD, P_DEAD_ZONE, P_CORRECTED, P_ADAPT, P_PROJECTION, P_PAUSE, P_CONSISTENT = 9, 10, 11, 12, 13, 14, 15, 16
P_WIDTH = 17
# state columns.
S_W1, S_W2, S_W1_STAR, S_W2_STAR, S_ADAPTING = 0, 3, 6, 9, 12
S_WIDTH = 13


@dataclass(frozen=True)
class PaperLawParams:
    """γ1, γ2 (floats or (N,) arrays), the law's form, and the choices beyond the paper.

    projection: clip Ŵ2 to [inertia_min, inertia_max] (kg·m², per axis) and Ŵ1 to
    [−w1_bound, w1_bound]. pause_on_saturation: skip an update whose torque was clipped.
    """

    gamma1: Any
    gamma2: Any
    law: str = "corrected"
    adapt: bool = True
    projection: bool = True
    inertia_min_kg_m2: Vec3 = (1e-4, 1e-4, 1e-4)
    inertia_max_kg_m2: Vec3 = (1.0, 1.0, 1.0)
    w1_bound: Any = 1.0
    pause_on_saturation: bool = True
    # Robust modifications (off by default: the paper's law as printed, corrected):
    sigma_1_s: float = 0.0  # σ-modification: leakage towards the starting estimates, 1/s
    e_mod_gain: float = 0.0  # e-modification: leakage scaled by |e| (s/rad)
    dead_zone_rad_s: float = 0.0  # no adaptation while |e| is inside this band
    consistent_projection: bool = False  # project Ŵ2 onto physically consistent inertia (triangle inequalities)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"law: must be one of {LAWS}, got {self.law!r}")
        for name in ("sigma_1_s", "e_mod_gain", "dead_zone_rad_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")

    @property
    def robust(self) -> bool:
        return bool(self.sigma_1_s or self.e_mod_gain or self.dead_zone_rad_s)

    def rows(self, n: int = 1) -> np.ndarray:
        """The packed (n, P_WIDTH) float64 parameter rows (components broadcast to n flights)."""
        out = np.zeros((n, P_WIDTH))
        out[:, P_GAMMA1] = self.gamma1
        out[:, P_GAMMA2] = self.gamma2
        out[:, P_W1_BOUND] = self.w1_bound
        for j in range(3):
            out[:, P_INERTIA_MIN + j] = self.inertia_min_kg_m2[j]
            out[:, P_INERTIA_MAX + j] = self.inertia_max_kg_m2[j]
        out[:, P_SIGMA], out[:, P_E_MOD], out[:, P_DEAD_ZONE] = self.sigma_1_s, self.e_mod_gain, self.dead_zone_rad_s
        out[:, P_CORRECTED] = self.law == "corrected"
        out[:, P_ADAPT], out[:, P_PROJECTION] = bool(self.adapt), bool(self.projection)
        out[:, P_PAUSE], out[:, P_CONSISTENT] = bool(self.pause_on_saturation), bool(self.consistent_projection)
        return out

    def n_flights(self) -> int:
        """How many flights the per-flight components hold (1 if all are floats)."""
        sizes = [np.size(v) for v in (self.gamma1, self.gamma2, self.w1_bound, *self.inertia_min_kg_m2,
                                      *self.inertia_max_kg_m2)]
        return max(sizes)


# ---------------------------------------------------------------------------- kernels
@kernel
def paper_rates_row(prm: np.ndarray, e: np.ndarray, f: np.ndarray, alpha_e: np.ndarray, w1_hat: np.ndarray,
                    nu_d: np.ndarray, nu_d_dot: np.ndarray, dw1: np.ndarray, dw2: np.ndarray) -> None:
    """(dŴ1/dt, dŴ2/dt) of (26) for one flight into dw1, dw2 (3,): ``γ1·f⊙e`` and
    ``γ2·e⊙(α·e + Ŵ1⊙f − N2d)``, N2d = ν̇2d (corrected) or ν2d (printed); prm: one param row."""
    g1, g2 = prm[P_GAMMA1], prm[P_GAMMA2]
    corrected = prm[P_CORRECTED] != 0.0
    for j in range(3):
        n2d = nu_d_dot[j] if corrected else nu_d[j]
        dw1[j] = g1 * f[j] * e[j]
        dw2[j] = g2 * e[j] * (alpha_e[j] + w1_hat[j] * f[j] - n2d)


@kernel
def paper_reset(state: np.ndarray, params: np.ndarray, w1_0: np.ndarray, inertia_0: np.ndarray) -> None:
    """Start every flight at (Ŵ1(0), Ŵ2(0)) (N, 3 each), which σ/e-modification leak towards."""
    for i in range(state.shape[0]):
        for j in range(3):
            state[i, S_W1 + j] = w1_0[i, j]
            state[i, S_W2 + j] = inertia_0[i, j]
            state[i, S_W1_STAR + j] = w1_0[i, j]
            state[i, S_W2_STAR + j] = inertia_0[i, j]
        state[i, S_ADAPTING] = params[i, P_ADAPT]


@kernel
def paper_update(state: np.ndarray, params: np.ndarray, sig: np.ndarray, dt_s: float, active: np.ndarray) -> None:
    """One control period of the law for the active flights: sig (N, SIG_WIDTH) rows, dt_s s.

    A flight that does not adapt (adapt off, or saturated with pause_on_saturation) keeps its
    estimates; otherwise forward Euler on (26) (with the robust modifications where set), then
    the box and, optionally, the consistent-inertia projection."""
    dw1 = stack_zeros(3)
    dw2 = stack_zeros(3)
    f = stack_zeros(3)
    for i in range(state.shape[0]):
        if not active[i]:
            continue
        prm = params[i]
        if prm[P_ADAPT] == 0.0:
            state[i, S_ADAPTING] = 0.0
            continue
        adapting = sig[i, SIG_SAT] == 0.0 or prm[P_PAUSE] == 0.0
        state[i, S_ADAPTING] = 1.0 if adapting else 0.0
        if not adapting:
            continue
        p, q, r = sig[i, SIG_NU], sig[i, SIG_NU + 1], sig[i, SIG_NU + 2]
        f[0], f[1], f[2] = q * r, p * r, p * q
        row = state[i]
        e = sig[i, SIG_E:SIG_E + 3]
        paper_rates_row(prm, e, f, sig[i, SIG_ALPHA_E:SIG_ALPHA_E + 3], row[S_W1:S_W1 + 3],
                        sig[i, SIG_NU_D:SIG_NU_D + 3], sig[i, SIG_NU_D_DOT:SIG_NU_D_DOT + 3], dw1, dw2)
        sigma, gain, width = prm[P_SIGMA], prm[P_E_MOD], prm[P_DEAD_ZONE]
        if sigma != 0.0 or gain != 0.0 or width != 0.0:
            # Ioannou & Sun 1996, §8.4 (robust.py): leakage, then the dead-zone's gate.
            e_norm = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            gate = dead_zone_gate_value(e_norm, width)
            for j in range(3):
                for rates, off, star in ((dw1, S_W1, S_W1_STAR), (dw2, S_W2, S_W2_STAR)):
                    v = rates[j]
                    if sigma != 0.0:
                        v = sigma_rate(v, row[off + j], row[star + j], sigma)
                    if gain != 0.0:
                        v = e_mod_rate(v, row[off + j], row[star + j], e_norm, gain)
                    if width != 0.0:
                        v = v * gate
                    rates[j] = v
        for j in range(3):
            row[S_W2 + j] = row[S_W2 + j] + dt_s * dw2[j]
            row[S_W1 + j] = row[S_W1 + j] + dt_s * dw1[j]
        if prm[P_PROJECTION] != 0.0:
            b = prm[P_W1_BOUND]
            for j in range(3):
                # min(max(x, lo), hi) as two comparisons: NaN stays NaN, as np.clip gives.
                x = row[S_W1 + j]
                if -b > x:
                    x = -b
                if b < x:
                    x = b
                row[S_W1 + j] = x
                x = row[S_W2 + j]
                if prm[P_INERTIA_MIN + j] > x:
                    x = prm[P_INERTIA_MIN + j]
                if prm[P_INERTIA_MAX + j] < x:
                    x = prm[P_INERTIA_MAX + j]
                row[S_W2 + j] = x
            if prm[P_CONSISTENT] != 0.0:
                project_consistent(row[S_W2:S_W2 + 3], prm[P_INERTIA_MIN:P_INERTIA_MIN + 3],
                                   prm[P_INERTIA_MAX:P_INERTIA_MAX + 3], 0.0, state.shape[0] == 1)


@kernel
def paper_answer(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Ŵ1, Ŵ2 (the inertia estimate) and the adapting flag into out (N, ANS_WIDTH); the rest
    of the row is left as it is (NaN: the law gives no intervals, products or bias)."""
    for i in range(state.shape[0]):
        for j in range(3):
            out[i, ANS_W1 + j] = state[i, S_W1 + j]
            out[i, ANS_INERTIA + j] = state[i, S_W2 + j]
        out[i, ANS_ADAPTING] = state[i, S_ADAPTING]


@kernel
def paper_lyapunov(params: np.ndarray, e: np.ndarray, w1_used: np.ndarray, w2_used: np.ndarray,
                   true_w1: np.ndarray, true_diag: np.ndarray, out: np.ndarray) -> None:
    """The Lyapunov function (28) per flight into out (N,): e (rad/s), the estimates the law used
    and the truth (Ŵ1, diag inertia kg·m²), all (N, 3)."""
    for i in range(out.shape[0]):
        g1, g2 = params[i, P_GAMMA1], params[i, P_GAMMA2]
        v = 0.5 * (e[i, 0] * e[i, 0] + e[i, 1] * e[i, 1] + e[i, 2] * e[i, 2])
        for j in range(3):
            d1, d2 = w1_used[i, j] - true_w1[i, j], w2_used[i, j] - true_diag[i, j]
            v = v + d1 * d1 / (2 * g1) + d2 * d2 / (2 * g2 * true_diag[i, j])
        out[i] = v


def paper_rates(params: PaperLawParams, e: Vec3, f: Vec3, alpha_e: Vec3, w1_hat: Vec3, nu_d: Vec3,
                nu_d_dot: Vec3) -> tuple[Vec3, Vec3]:
    """(dŴ1/dt, dŴ2/dt) of (26), for one flight's float components (through
    :func:`paper_rates_row`): ``γ1·f⊙e`` and ``γ2·e⊙(α·e + Ŵ1⊙f − N2d)``."""
    vec = [np.array([float(c) for c in v]) for v in (e, f, alpha_e, w1_hat, nu_d, nu_d_dot)]
    dw1, dw2 = np.empty(3), np.empty(3)
    paper_rates_row(params.rows(1)[0], *vec, dw1, dw2)
    return tuple(float(x) for x in dw1), tuple(float(x) for x in dw2)


def _rows3(components: Vec3, n: int) -> np.ndarray:
    """Three components (floats or (N,) arrays, mixed as config/build.py gives them) → (n, 3)."""
    out = np.empty((n, 3))
    for j in range(3):
        out[:, j] = components[j]
    return out


class PaperLaw(KernelEstimator):
    """Theorem 3.1's gradient law, for one flight (float components) or N ((N,) arrays).

    ``xp`` is accepted for the callers that still pass a namespace and is not used: the kind of
    the answers follows the kind of the starting estimates and signals."""

    name = "paper"
    KIND = KIND_PAPER
    reset_kernel = staticmethod(paper_reset)
    update_kernel = staticmethod(paper_update)
    answer_kernel = staticmethod(paper_answer)

    def __init__(self, params: PaperLawParams, xp: Any = None, name: str = "paper") -> None:
        self.params, self.xp, self.name = params, xp, name
        self.n_flights = params.n_flights()
        self.reset((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def params_rows(self, n: int) -> np.ndarray:
        return self.params.rows(n)

    def new_state(self, n: int) -> np.ndarray:
        return np.zeros((n, S_WIDTH))

    def reset(self, w1_0: Vec3, inertia_0_kg_m2: Vec3) -> None:
        # As KernelEstimator.reset, with the packed rows in .param_rows: .params stays the record
        # (the tests and the schema read it).
        self._scalar = isinstance(inertia_0_kg_m2[0], (float, int))
        n = max(self.params.n_flights(), max(np.size(c) for c in (*w1_0, *inertia_0_kg_m2)))
        self.n_flights = n
        self.param_rows = self.params.rows(n)
        self.state = np.zeros((n, S_WIDTH))
        self._sig = np.empty((n, SIG_WIDTH))
        self._ans = np.full((n, ANS_WIDTH), np.nan)
        self._active = np.ones(n, dtype=bool)
        self._check_bounds()
        paper_reset(self.state, self.param_rows, _rows3(w1_0, n), _rows3(inertia_0_kg_m2, n))
        self._answer()

    def _check_bounds(self) -> None:
        """The consistent projection needs a non-empty set (checked once, not per update)."""
        prm = self.params
        if not (prm.projection and prm.consistent_projection):
            return
        lo = np.ascontiguousarray(self.param_rows[:, P_INERTIA_MIN:P_INERTIA_MIN + 3])
        hi = np.ascontiguousarray(self.param_rows[:, P_INERTIA_MAX:P_INERTIA_MAX + 3])
        if np.any(lo <= 0):
            raise ValueError("lower_kg_m2 must be positive (inertia is positive)")
        if np.any(hi < lo):
            raise ValueError("upper_kg_m2 must be ≥ lower_kg_m2")
        if not project_inertia_rows(lo.copy(), lo, hi, 0.0):
            raise ValueError("the consistent-inertia set is empty for these bounds")

    def _grow(self, n: int) -> None:
        """A batch law reset with float starts (every flight alike) meets its first (N,) values."""
        self.state = np.ascontiguousarray(np.repeat(self.state, n, axis=0))
        self.param_rows = self.params.rows(n)
        self.n_flights = n
        self._sig = np.empty((n, SIG_WIDTH))
        self._ans = np.full((n, ANS_WIDTH), np.nan)
        self._active = np.ones(n, dtype=bool)
        self._answer()

    def update(self, sig: RateSignals, dt_s: float) -> None:
        if self.n_flights == 1 and not isinstance(sig.nu_rad_s[0], float):
            # (N,) signals: answer in arrays, as the signals are, and size the state to them.
            self._fit(*sig.nu_rad_s, *sig.e_rad_s, sig.saturated)
            self._scalar = False
        paper_update(self.state, self.param_rows, signals_into(sig, self.n_flights, self._sig), float(dt_s),
                     self._active)
        paper_answer(self.state, self.param_rows, self._ans)

    def _answer(self) -> None:
        paper_answer(self.state, self.param_rows, self._ans)

    # Older callers read and write these; views of the state.
    @property
    def _w1(self) -> Vec3:
        return self.w1

    @_w1.setter
    def _w1(self, value: Vec3) -> None:
        self._set(S_W1, value)

    @property
    def _w2(self) -> Vec3:
        return self.inertia_kg_m2

    @_w2.setter
    def _w2(self, value: Vec3) -> None:
        self._set(S_W2, value)

    @property
    def adapting(self) -> Any:
        return KernelEstimator.adapting.fget(self)

    @adapting.setter
    def adapting(self, value: Any) -> None:
        self._fit(value)
        self.state[:, S_ADAPTING] = np.asarray(value, dtype=float)
        self._answer()

    def _fit(self, *components: Any) -> None:
        """Grow to the number of flights ``components`` hold (a write-back or the first signals)."""
        n = max(np.size(c) for c in components)
        if n > self.n_flights:
            self._grow(n)
        if n > 1 or any(np.ndim(c) > 0 for c in components):
            self._scalar = False

    def _set(self, off: int, value: Vec3) -> None:
        self._fit(*value)
        self.state[:, off:off + 3] = _rows3(value, self.n_flights)
        self._answer()

    # ------------------------------------------------------------------ logging
    LOG_COLUMNS = {"lyapunov_v": 1}

    def log_values(self, e: Vec3, w1_used: Vec3, w2_used: Vec3, true_w1: Vec3, true_diag_kg_m2: Vec3) -> dict[str, Any]:
        """The Lyapunov function (28) of the estimates the law used with rate error ``e``,
        against the truth (component-wise; :func:`paper_lyapunov`)."""
        parts = (e, w1_used, w2_used, true_w1, true_diag_kg_m2)
        if self.n_flights == 1 and all(isinstance(c, float) for v in parts for c in v):
            rows = np.array(parts)  # (5, 3): one flight's rows, one conversion
            out = np.empty(1)
            paper_lyapunov(self.param_rows, rows[0:1], rows[1:2], rows[2:3], rows[3:4], rows[4:5], out)
            return {"lyapunov_v": float(out[0])}
        n = max(self.n_flights, max(np.size(c) for v in parts for c in v))
        prm = self.param_rows if self.param_rows.shape[0] == n else self.params.rows(n)
        out = np.empty(n)
        paper_lyapunov(prm, *(_rows3(v, n) for v in parts), out)
        return {"lyapunov_v": out}
