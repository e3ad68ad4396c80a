"""The estimator stage: its interface and the signals every estimator is handed.

One control update hands each estimator the same :class:`RateSignals`, body frame, SI units.
Every signal is *component-wise*: a tuple of three components (p, q, r axes), each component a
Python float (one flight, the fast path) or an ``(N,)`` numpy array (N flights side by side, the
batch axis). An estimator must accept both and answer in the same kind it was given
(:func:`as_rows` / :func:`from_rows` convert for estimators whose maths is matrix-shaped).

Roles: one estimator is in the *control* role (its estimates feed the control law); any number
of others run in the *shadow* role on the same signals (the flight is the same for all of them).
This module imports neither MuJoCo, YAML nor Rerun.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np

Component = Any  # a float (one flight) or an (N,) float array (N flights)
Vec3 = tuple[Component, Component, Component]


class RateSignals(NamedTuple):
    """What one control update at time ``t_s`` hands the estimators (body frame).

    nu_rad_s: measured body rates ν2 = (p, q, r), rad/s.
    nu_d_rad_s / nu_d_dot_rad_s2: filtered desired rates ν2d and their derivative ν̇2d.
    e_rad_s: rate tracking error e = ν2 − ν2d, rad/s.
    alpha_e: α·e, the control law's rate-error term (1/s²).
    s: the control law's α·e + Ŵ1·f(ν2) − ν̇2d (1/s², the torque per unit inertia it asks for;
       τ = −Ŵ2·s), with the Ŵ1 of the estimator in the control role. An estimator with its own
       Ŵ1 forms its own s from alpha_e, f(ν2) = (q·r, p·r, p·q) and nu_d_dot_rad_s2.
    tau_cmd_nm: body torque (τp, τq, τr) the rotor commands of this update realise through the
       nominal mixer (after the saturation policy, before any motor lag), N·m. It is held over
       the coming control period.
    saturated: the mixer clipped something this update (bool, or (N,) bool array).
    """

    t_s: float
    nu_rad_s: Vec3
    nu_d_rad_s: Vec3
    nu_d_dot_rad_s2: Vec3
    e_rad_s: Vec3
    alpha_e: Vec3
    s: Vec3
    tau_cmd_nm: Vec3
    saturated: Any


def as_rows(components: Sequence[Component]) -> np.ndarray:
    """Component-wise values → an (N, k) array (N = 1 for floats)."""
    return np.column_stack([np.atleast_1d(np.asarray(c, dtype=float)) for c in components])


def from_rows(rows: np.ndarray, like: Component) -> tuple:
    """An (N, k) array → k components of the kind of ``like`` (floats if ``like`` is a float)."""
    if isinstance(like, (float, int)):
        return tuple(float(x) for x in rows[0])
    return tuple(rows[:, j] for j in range(rows.shape[1]))


def w1_from_inertia(ix: Component, iy: Component, iz: Component) -> Vec3:
    """W1 = ((Iy − Iz)/Ix, (Iz − Ix)/Iy, (Ix − Iy)/Iz) of a diagonal inertia (paper (3))."""
    return (iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz


class Estimator:
    """Base class of an online inertia estimator for N flights.

    Life cycle: :meth:`reset` once (with the starting estimates, component-wise), then
    :meth:`update` exactly once per control period with that update's :class:`RateSignals` and the
    period ``dt_s``. Between updates the control law reads :attr:`w1` and :attr:`inertia_kg_m2`
    (the diagonal (Ix, Iy, Iz), kg·m², body axes), component-wise in the kind of the signals.

    Optional answers (None where the method has none): :meth:`ci95_kg_m2` (half-widths of a 95 %
    interval per axis), :meth:`products_kg_m2` (Ixy, Ixz, Iyz), :meth:`torque_bias_nm`.
    :meth:`diagnostics` returns extra named scalars/columns worth logging.
    """

    name: str = "estimator"

    def reset(self, w1_0: Vec3, inertia_0_kg_m2: Vec3) -> None:
        raise NotImplementedError

    def update(self, sig: RateSignals, dt_s: float) -> None:
        raise NotImplementedError

    @property
    def w1(self) -> Vec3:
        raise NotImplementedError

    @property
    def inertia_kg_m2(self) -> Vec3:
        raise NotImplementedError

    def ci95_kg_m2(self) -> Vec3 | None:
        return None

    def products_kg_m2(self) -> Vec3 | None:
        return None

    def torque_bias_nm(self) -> Vec3 | None:
        return None

    def diagnostics(self) -> dict[str, Any]:
        return {}
