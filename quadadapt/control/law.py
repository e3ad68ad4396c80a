"""The paper's nested control law (SPEC §4), written once, component-wise, for one flight
(floats) or N flights ((N,) arrays): see :mod:`quadadapt.control.xp`.

Outer loop (9)–(22): PD on position → virtual input A (world frame, m/s²) → thrust u (N) and
desired roll/pitch. Link (SPEC §4.2, a choice): second-order command filters turn desired angles
into desired body rates ν2d and their derivative. Inner loop, Theorem 3.1 (25): τ = −Ŵ2·s with
s = α·e + Ŵ1·f(ν2) − ν̇2d, where Ŵ1, Ŵ2 are read from the estimator in the control role. The
adaptation itself is the estimator's (:mod:`quadadapt.estimators`): this module hands it the
signals (e, α·e, s, …) and never changes an estimate.

Conventions: :mod:`quadadapt.control.kinematics`. Imports neither MuJoCo, YAML nor Rerun.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from quadadapt.control.kinematics import (
    body_z_from_quat_c,
    euler_from_quat_c,
    euler_zyx_from_quat,
    j2,
    j2_inverse_apply_c,
    wrap_angle,
    wrap_angle_c,
)
from quadadapt.control.mixer import MixComponents, Mixer
from quadadapt.control.xp import FLOAT

Vec3 = tuple[Any, Any, Any]


# ---------------------------------------------------------------------------- outer loop
def outer_loop(xp, pos_m: Vec3, vel_m_s: Vec3, pos_d_m: Vec3, vel_d_m_s: Vec3, acc_d_m_s2: Vec3, yaw_d_rad: Any,
               kp: Vec3, kd: Vec3, mass_kg: float, drag_kt: float, gravity_m_s2: float) -> tuple[Vec3, tuple[Any, Any], Any]:
    """SPEC §4.1, component-wise. Returns A = (Ax, Ay, Az) in m/s² (world), (φd, θd) in rad, |A|.

    ``U = η̈1d + KD(η̇1d − η̇1) + KP(η1d − η1)``; ``A = U + g·z + (kt/m)·η̇1``;
    ``θd = atan2(Ax cψd + Ay sψd, Az)``; ``φd = asin((Ax sψd − Ay cψd)/|A|)``, so that
    ``|A|·R(φd, θd, ψd)·z = A``. The thrust is ``u = m·A·(R·z)`` with the *actual* R.
    """
    px, py, pz = pos_m
    vx, vy, vz = vel_m_s
    dx, dy, dz = pos_d_m
    dvx, dvy, dvz = vel_d_m_s
    dax, day, daz = acc_d_m_s2
    drag = drag_kt / mass_kg
    ax = dax + kd[0] * (dvx - vx) + kp[0] * (dx - px) + drag * vx
    ay = day + kd[1] * (dvy - vy) + kp[1] * (dy - py) + drag * vy
    az = daz + kd[2] * (dvz - vz) + kp[2] * (dz - pz) + drag * vz + gravity_m_s2
    c, s = xp.cos(yaw_d_rad), xp.sin(yaw_d_rad)
    norm = xp.sqrt(ax * ax + ay * ay + az * az)
    theta_d = xp.atan2(ax * c + ay * s, az)
    phi_d = xp.asin(xp.clip((ax * s - ay * c) / xp.maximum(norm, 1e-12), -1.0, 1.0))
    return (ax, ay, az), (phi_d, theta_d), norm


# ---------------------------------------------------------------------------- command filters
def _expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices only)."""
    norm = np.abs(a).sum(axis=1).max()
    squarings = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0 else 0
    scaled = a / (2.0**squarings)
    result, term = np.eye(len(a)), np.eye(len(a))
    for k in range(1, 20):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


class SecondOrderFilter:
    """ẍ = ωn²(r − x) − 2ζωn·ẋ per channel, discretized exactly for an input held over dt.

    Its output x and derivative ẋ are consistent (ẋ is the exact derivative of x between
    updates), which is what the rate law's ν̇2d needs. :meth:`advance` works on anything that
    supports arithmetic (floats, arrays, tuples of either through :meth:`advance_components`).
    """

    def __init__(self, wn_rad_s: float, zeta: float, dt_s: float) -> None:
        a = np.array([[0.0, 1.0, 0.0], [-wn_rad_s**2, -2.0 * zeta * wn_rad_s, wn_rad_s**2], [0.0, 0.0, 0.0]])
        m = _expm(a * dt_s)
        (p00, p01), (p10, p11) = m[:2, :2]
        g0, g1 = m[:2, 2]
        self.coefficients = (float(p00), float(p01), float(p10), float(p11), float(g0), float(g1))
        """(Φ00, Φ01, Φ10, Φ11, Γ0, Γ1) of ``[x, ẋ] ← Φ·[x, ẋ] + Γ·r``."""
        self.x: Any = None
        self.xdot: Any = None

    def reset(self, x: Any, xdot: Any) -> None:
        self.x, self.xdot = x, xdot

    def advance(self, target: Any) -> None:
        p00, p01, p10, p11, g0, g1 = self.coefficients
        x, xd = self.x, self.xdot
        self.x, self.xdot = p00 * x + p01 * xd + g0 * target, p10 * x + p11 * xd + g1 * target

    def advance_components(self, target: tuple) -> None:
        """Advance a state held as a tuple of components, one target per component."""
        p00, p01, p10, p11, g0, g1 = self.coefficients
        x, xd = self.x, self.xdot
        if len(target) == 3:  # the law's case, unrolled: a generator costs more than the arithmetic
            (x0, x1, x2), (d0, d1, d2), (r0, r1, r2) = x, xd, target
            self.x = (p00 * x0 + p01 * d0 + g0 * r0, p00 * x1 + p01 * d1 + g0 * r1, p00 * x2 + p01 * d2 + g0 * r2)
            self.xdot = (p10 * x0 + p11 * d0 + g1 * r0, p10 * x1 + p11 * d1 + g1 * r1, p10 * x2 + p11 * d2 + g1 * r2)
            return
        self.x = tuple(p00 * x[i] + p01 * xd[i] + g0 * target[i] for i in range(len(target)))
        self.xdot = tuple(p10 * x[i] + p11 * xd[i] + g1 * target[i] for i in range(len(target)))


# ---------------------------------------------------------------------------- the control law
@dataclass(frozen=True)
class ControlLawGains:
    """The control law's own gains (SPEC §4; the estimator's live with the estimator).

    kp, kd: outer-loop PD gains (1/s², 1/s), k_eta: attitude gain of the link (1/s), per axis,
    each component a float or an (N,) array. angle_filter_* / rate_filter_*: the command filters
    on (φd, θd, ψd) and on ν2d. alpha: the rate-error gain α (1/s), float or (N,).
    tilt_limit_rad: clip |φd|, |θd| (None: no limit, as in the paper).
    """

    kp: Vec3
    kd: Vec3
    k_eta: Vec3
    angle_filter_wn_rad_s: float
    angle_filter_zeta: float
    rate_filter_wn_rad_s: float
    rate_filter_zeta: float
    alpha: Any
    tilt_limit_rad: float | None = None


class ControlStep(NamedTuple):
    """One update of the law, component-wise (floats, or (N,) arrays)."""

    thrust_n: tuple  # 4 rotor commands after the mixer's policy, N
    mix: MixComponents
    u_n: Any  # requested collective thrust, N
    tau_nm: Vec3  # requested body torque, N·m
    eta_d_rad: Vec3  # raw desired angles (φd, θd, ψd)
    eta_d_filtered_rad: Vec3
    nu_d_rad_s: Vec3  # filtered desired body rates
    nu_d_dot_rad_s2: Vec3
    e_rad_s: Vec3  # rate tracking error ν2 − ν2d
    euler_rad: Vec3  # actual attitude (φ, θ, ψ)
    alpha_e: Vec3  # α·e, 1/s²
    f: Vec3  # f(ν2) = (q·r, p·r, p·q), rad²/s²
    s: Vec3  # α·e + Ŵ1·f − ν̇2d, 1/s²


class ControlLaw:
    """Nested controller for one flight (``xp`` = FLOAT) or N flights sharing the filters
    (``xp`` = ARRAY). Call :meth:`reset`, then :meth:`update` exactly once per control period
    ``dt_s`` (zero-order hold in between)."""

    def __init__(self, gains: ControlLawGains, mixer: Mixer, *, mass_kg: float, drag_kt: float, gravity_m_s2: float,
                 dt_s: float, xp=FLOAT) -> None:
        self.gains, self.mixer, self.xp = gains, mixer, xp
        self.mass_kg, self.drag_kt, self.gravity, self.dt_s = mass_kg, drag_kt, gravity_m_s2, dt_s
        self._angle_filter = SecondOrderFilter(gains.angle_filter_wn_rad_s, gains.angle_filter_zeta, dt_s)
        self._rate_filter = SecondOrderFilter(gains.rate_filter_wn_rad_s, gains.rate_filter_zeta, dt_s)

    def reset(self, quat_wxyz: np.ndarray, nu_rad_s: np.ndarray, yaw_d_rad: np.ndarray | float = 0.0) -> None:
        """Start the command filters on the actual attitude and rates ((N, 4), (N, 3) arrays), so
        e(0) = 0 and nothing jumps at t = 0. The filtered yaw starts on the branch of the actual
        yaw nearest ψd, so a continuous ψd (which may exceed π) is followed without an extra turn."""
        euler = euler_zyx_from_quat(np.atleast_2d(quat_wxyz))
        nu = np.atleast_2d(np.asarray(nu_rad_s, dtype=float))
        euler_rate = np.einsum("nij,nj->ni", j2(euler), nu)
        yaw_d = np.broadcast_to(np.asarray(yaw_d_rad, dtype=float).reshape(-1), euler[:, 2].shape)
        euler[:, 2] = yaw_d + wrap_angle(euler[:, 2] - yaw_d)

        def comps(rows: np.ndarray) -> tuple:
            if self.xp is FLOAT:
                return tuple(float(x) for x in rows[0])
            return tuple(rows[:, i].copy() for i in range(rows.shape[1]))

        self._angle_filter.reset(comps(euler), comps(euler_rate))
        self._rate_filter.reset(comps(nu), comps(np.zeros_like(nu)))

    def update(self, pos_m: Vec3, vel_m_s: Vec3, quat_wxyz: tuple, nu_rad_s: Vec3, pos_d_m: Vec3, vel_d_m_s: Vec3,
               acc_d_m_s2: Vec3, yaw_d_rad: Any, w1_hat: Vec3, w2_hat_kg_m2: Vec3) -> ControlStep:
        """One control update: world-frame position/velocity, w-first quaternion, body rates and
        the reference, component-wise; Ŵ1, Ŵ2 from the estimator in the control role."""
        xp, g = self.xp, self.gains
        (ax, ay, az), (phi_d, theta_d), _ = outer_loop(xp, pos_m, vel_m_s, pos_d_m, vel_d_m_s, acc_d_m_s2, yaw_d_rad,
                                                        g.kp, g.kd, self.mass_kg, self.drag_kt, self.gravity)
        if g.tilt_limit_rad is not None:
            lim = g.tilt_limit_rad
            phi_d, theta_d = xp.clip(phi_d, -lim, lim), xp.clip(theta_d, -lim, lim)
        qw, qx, qy, qz = quat_wxyz
        bzx, bzy, bzz = body_z_from_quat_c(qw, qx, qy, qz)
        u = self.mass_kg * (ax * bzx + ay * bzy + az * bzz)
        phi, theta, psi = euler_from_quat_c(xp, qw, qx, qy, qz)

        # Link: filtered angles → desired body rates (SPEC §4.2); the yaw error is wrapped.
        ke = g.k_eta
        ex, exd = self._angle_filter.x, self._angle_filter.xdot
        e0, e1 = ex[0] - phi, ex[1] - theta
        e2 = wrap_angle_c(xp, ex[2] - psi)
        raw = j2_inverse_apply_c(xp, phi, theta, exd[0] + ke[0] * e0, exd[1] + ke[1] * e1, exd[2] + ke[2] * e2)
        nu_d, nu_d_dot = self._rate_filter.x, self._rate_filter.xdot

        # Theorem 3.1, (25).
        p, q, r = nu_rad_s
        e = (p - nu_d[0], q - nu_d[1], r - nu_d[2])
        f = (q * r, p * r, p * q)
        alpha = g.alpha
        alpha_e = (alpha * e[0], alpha * e[1], alpha * e[2])
        s = (alpha_e[0] + w1_hat[0] * f[0] - nu_d_dot[0], alpha_e[1] + w1_hat[1] * f[1] - nu_d_dot[1],
             alpha_e[2] + w1_hat[2] * f[2] - nu_d_dot[2])
        tau = (-w2_hat_kg_m2[0] * s[0], -w2_hat_kg_m2[1] * s[1], -w2_hat_kg_m2[2] * s[2])
        mix = self.mixer.mix_components(xp, u, tau[0], tau[1], tau[2])

        # The filters see this update's commands and hold them over the coming period.
        eta_d = (phi_d, theta_d, yaw_d_rad)
        self._angle_filter.advance_components(eta_d)
        self._rate_filter.advance_components(raw)
        return ControlStep(mix.thrust_n, mix, u, tau, eta_d, ex, nu_d, nu_d_dot, e, (phi, theta, psi), alpha_e, f, s)
