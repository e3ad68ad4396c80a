"""What the regression-based estimators in the stage form share (DREM, concurrent learning,
composite adaptation): the head of their state and parameter rows, its kernels, and the Python
side of :class:`~quadadapt.estimators.base.KernelEstimator` they have in common.

Every one of these estimators holds, per flight, the parameter vector θ (SI units: Ix, Iy, Iz
[, Ixy, Ixz, Iyz][, bx, by, bz], PMAX = 9 columns, the unused ones 0), its scale σ (the prior
standard deviations, θ̃ = θ/σ) and θ(0), and the torque regression of
:mod:`quadadapt.estimators.regression` (its REG_WIDTH state block and REG_P parameter block).

State row head (float64, per flight; the estimator's own columns follow from Z_END):

    Z_THETA   0:9     θ, SI units
    Z_SCALE   9:18    σ (unused columns 1.0)
    Z_THETA0  18:27   θ(0)
    Z_REG     27:53   the regression's state (regression.RS_* offsets inside it)
    Z_END     53

Parameter row head (float64, per flight; the estimator's own columns follow from Q_END):

    Q_REG             0:8    the regression's parameters (regression.RP_*: form, λ, lag, products,
                             bias, p = RP_NPAR, ...)
    Q_PRIOR_REL       8      prior_rel_std (σ of a diagonal inertia, relative to I0)
    Q_PRODUCTS_PRIOR  9      products_prior_rel_std (relative to mean I0)
    Q_BIAS_PRIOR      10     bias_prior_std_nm, N·m
    Q_END             11
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadadapt.jit import kernel

from .base import (ANS_BIAS, ANS_INERTIA, ANS_PRODUCTS, ANS_W1, SIG_ALPHA_E, SIG_E, SIG_NU, SIG_NU_D, SIG_NU_D_DOT,
                   SIG_S, SIG_SAT, SIG_TAU, KernelEstimator, RateSignals, Vec3, from_rows, signal_rows)
from .regression import (NO_POINT, PMAX, REG_P, REG_WIDTH, RP_BIAS, RP_NPAR, RP_PRODUCTS, RS_POINTS, ParameterLayout,
                         TorqueRegression, prior_scale, regression_point, whiten)

Z_THETA, Z_SCALE, Z_THETA0, Z_REG = 0, PMAX, 2 * PMAX, 3 * PMAX
Z_END = Z_REG + REG_WIDTH
Q_REG, Q_PRIOR_REL, Q_PRODUCTS_PRIOR, Q_BIAS_PRIOR = 0, REG_P, REG_P + 1, REG_P + 2
Q_END = REG_P + 3

# RateSignals' fields, flattened in order, are the SIG_* columns (t, ν, ν2d, ν̇2d, e, α·e, s, τ, sat).
assert (SIG_NU, SIG_NU_D, SIG_NU_D_DOT, SIG_E, SIG_ALPHA_E, SIG_S, SIG_TAU, SIG_SAT) == (1, 4, 7, 10, 13, 16, 19, 22)


def signals_into(sig: RateSignals, n: int, out: np.ndarray) -> np.ndarray:
    """:func:`~quadadapt.estimators.base.signal_rows` into ``out`` (n, SIG_WIDTH); one flight's
    float signals are written as one flat row (a tenth of the per-column writes' cost)."""
    if n == 1 and isinstance(sig.nu_rad_s[0], float):
        out[0] = (sig.t_s, *sig.nu_rad_s, *sig.nu_d_rad_s, *sig.nu_d_dot_rad_s2, *sig.e_rad_s, *sig.alpha_e, *sig.s,
                  *sig.tau_cmd_nm, sig.saturated, sig.thrust_n)  # SIG_* order (estimators/base.py)
        return out
    return signal_rows(sig, n, out)


# ---------------------------------------------------------------------------- kernels
@kernel
def zoo_reset_row(row: np.ndarray, prm: np.ndarray, i0: np.ndarray) -> None:
    """One flight's head: θ = (I0, 0, ...), σ from the priors, θ(0) = θ, a fresh regression."""
    for j in range(PMAX):
        row[Z_THETA + j] = 0.0
    for j in range(3):
        row[Z_THETA + j] = i0[j]
    prior_scale(i0, prm[Q_PRIOR_REL], prm[Q_PRODUCTS_PRIOR], prm[Q_BIAS_PRIOR], prm[Q_REG + RP_PRODUCTS] != 0.0,
                prm[Q_REG + RP_BIAS] != 0.0, row[Z_SCALE:Z_SCALE + PMAX])
    for j in range(PMAX):
        row[Z_THETA0 + j] = row[Z_THETA + j]
    for j in range(REG_WIDTH):
        row[Z_REG + j] = 0.0


@kernel
def zoo_point(row: np.ndarray, prm: np.ndarray, sig_row: np.ndarray, dt_s: float, phi: np.ndarray, y: np.ndarray,
              prim: np.ndarray, head: np.ndarray, phi_s: np.ndarray) -> bool:
    """Feed one flight's sample to its regression; True when a point is complete, with Φ, y, the
    primitives and Φ̃ = Φ·diag(σ) (phi_s, (3, PMAX)) written."""
    ready = regression_point(row[Z_REG:Z_REG + REG_WIDTH], prm[Q_REG:Q_REG + REG_P], sig_row, dt_s, phi, y, prim,
                             head)
    if ready == NO_POINT:
        return False
    whiten(phi, y, row[Z_SCALE:Z_SCALE + PMAX], 1.0, int(prm[Q_REG + RP_NPAR]), phi_s, y)
    return True


@kernel
def zoo_answer_row(row: np.ndarray, prm: np.ndarray, out: np.ndarray, w1_from_theta: bool) -> None:
    """Inertia, products and bias (NaN where not carried) from θ into one answer row; with
    ``w1_from_theta`` also W1 = ((Iy−Iz)/Ix, (Iz−Ix)/Iy, (Ix−Iy)/Iz) (paper (3))."""
    ix, iy, iz = row[Z_THETA], row[Z_THETA + 1], row[Z_THETA + 2]
    out[ANS_INERTIA], out[ANS_INERTIA + 1], out[ANS_INERTIA + 2] = ix, iy, iz
    if w1_from_theta:
        out[ANS_W1], out[ANS_W1 + 1], out[ANS_W1 + 2] = (iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz
    k = 3
    if prm[Q_REG + RP_PRODUCTS] != 0.0:
        for j in range(3):
            out[ANS_PRODUCTS + j] = row[Z_THETA + 3 + j]
        k = 6
    if prm[Q_REG + RP_BIAS] != 0.0:
        for j in range(3):
            out[ANS_BIAS + j] = row[Z_THETA + k + j]


@kernel
def zoo_answer(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Every flight's answer row with W1 from the inertia (DREM, concurrent learning): W1,
    inertia, products and bias where carried."""
    for i in range(state.shape[0]):
        zoo_answer_row(state[i], params[i], out[i], True)


# ---------------------------------------------------------------------------- the Python side
class ZooKernelEstimator(KernelEstimator):
    """The common Python side: the regression's options and priors packed into the parameter
    head, θ/σ/θ(0) and the regression in the state head, the answers through the kernels."""

    name = "regression"
    WIDTH = Z_END  # the state width (a subclass adds its own columns)
    P_WIDTH = Q_END

    def __init__(self, filter_rate_1_s: float, tau_motor_s: float | None, products: bool, bias: bool,
                 prior_rel_std: float, products_prior_rel_std: float, bias_prior_std_nm: float) -> None:
        # The regression's own checks (one-line errors) and its parameter row; its state lives
        # in this estimator's state rows (Z_REG).
        regression = TorqueRegression("filter", filter_rate_1_s, 1.0, tau_motor_s, products, bias)
        if min(prior_rel_std, products_prior_rel_std, bias_prior_std_nm) <= 0:
            raise ValueError("prior and row standard deviations must be positive")
        self.layout: ParameterLayout = regression.layout
        self.regression_row = regression.param_row
        self.prior_rel_std = float(prior_rel_std)
        self.products_prior_rel_std = float(products_prior_rel_std)
        self.bias_prior_std_nm = float(bias_prior_std_nm)
        self.HAS = frozenset(k for k, on in (("products", products), ("bias", bias)) if on)
        self.n_flights = 1

    def own_params(self, row: np.ndarray) -> None:
        """Write the estimator's own parameter columns (from Q_END) into one row."""

    def params_rows(self, n: int) -> np.ndarray:
        row = np.zeros(self.P_WIDTH)
        row[Q_REG:Q_REG + REG_P] = self.regression_row
        row[Q_PRIOR_REL], row[Q_PRODUCTS_PRIOR], row[Q_BIAS_PRIOR] = (self.prior_rel_std, self.products_prior_rel_std,
                                                                      self.bias_prior_std_nm)
        self.own_params(row)
        return np.tile(row, (n, 1))

    def new_state(self, n: int) -> np.ndarray:
        return np.zeros((n, self.WIDTH))

    def reset(self, w1_0: Vec3, inertia_0_kg_m2: Vec3) -> None:
        self.n_flights = 1  # sized by the starting estimates alone
        super().reset(w1_0, inertia_0_kg_m2)

    def update(self, sig: RateSignals, dt_s: float) -> None:
        type(self).update_kernel(self.state, self.params, signals_into(sig, self.n_flights, self._sig), float(dt_s),
                                 self._active)
        self._answer()

    def _column(self, values: np.ndarray) -> Any:
        """One value per flight as a float (one flight given floats) or an (N,) array."""
        like = 0.0 if self._scalar else np.zeros(1)
        return from_rows(np.asarray(values, dtype=float).reshape(-1, 1), like)[0]

    @property
    def theta_rows(self) -> np.ndarray:
        """θ in SI units (N, p), order as :attr:`ParameterLayout.names`."""
        return self.state[:, Z_THETA:Z_THETA + self.layout.n].copy()

    @property
    def _theta(self) -> np.ndarray:
        """θ (N, p): a view of the state (writable, as the old attribute was)."""
        return self.state[:, Z_THETA:Z_THETA + self.layout.n]

    @property
    def _theta0(self) -> np.ndarray:
        return self.state[:, Z_THETA0:Z_THETA0 + self.layout.n]

    @property
    def _scale(self) -> np.ndarray:
        return self.state[:, Z_SCALE:Z_SCALE + self.layout.n]

    def diagnostics(self) -> dict[str, Any]:
        return {"regression_points": int(self.state[0, Z_REG + RS_POINTS])}

