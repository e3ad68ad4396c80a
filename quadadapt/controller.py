"""The paper's nested controller (SPEC §4), on arrays with a leading batch axis (N vehicles).

Outer loop (9)–(22): PD on position → virtual input A (world frame, m/s²) → thrust u (N) and
desired roll/pitch. Link (SPEC §4.2, a choice): second-order command filters turn desired angles
into desired body rates ν2d and their derivative. Inner loop, Theorem 3.1: the adaptive rate law
(25)–(26), whose Ŵ2 estimates diag(Ix, Iy, Iz) and Ŵ1 the ratios W1.

Conventions: quaternions w-first (MuJoCo's); Euler ZYX, R = Rz(ψ)·Ry(θ)·Rx(φ) (body → world);
body rates ν2 = (p, q, r) in body axes (rad/s). This module imports neither MuJoCo, YAML nor
Rerun: it is plain numpy, so a batch of flights runs the same code as one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mixer import Mixer, MixResult

LAWS = ("corrected", "printed")


# ---------------------------------------------------------------------------- kinematics
def euler_zyx_from_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 4) w-first quaternions → (N, 3) Euler angles (φ, θ, ψ), rad, ZYX convention."""
    q = np.asarray(quat_wxyz, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0] = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    out[..., 1] = np.arcsin(np.minimum(np.maximum(2.0 * (w * y - z * x), -1.0), 1.0))
    out[..., 2] = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return out


def quat_from_euler_zyx(euler_rad: np.ndarray) -> np.ndarray:
    """(…, 3) Euler ZYX (φ, θ, ψ) → (…, 4) w-first quaternion of Rz(ψ)·Ry(θ)·Rx(φ)."""
    phi, theta, psi = np.moveaxis(np.asarray(euler_rad, dtype=float) / 2.0, -1, 0)
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack(
        [cp * ct * cf + sp * st * sf, cp * ct * sf - sp * st * cf, cp * st * cf + sp * ct * sf, sp * ct * cf - cp * st * sf],
        axis=-1,
    )


def rotation_from_euler_zyx(euler_rad: np.ndarray) -> np.ndarray:
    """(…, 3) → (…, 3, 3) rotation matrices R = Rz(ψ)·Ry(θ)·Rx(φ) (body → world)."""
    phi, theta, psi = np.moveaxis(np.asarray(euler_rad, dtype=float), -1, 0)
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack(
        [
            np.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf], axis=-1),
            np.stack([sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf], axis=-1),
            np.stack([-st, ct * sf, ct * cf], axis=-1),
        ],
        axis=-2,
    )


def body_z_from_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 4) → (N, 3): the body z axis in world coordinates, R·z."""
    q = np.asarray(quat_wxyz, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0] = 2.0 * (x * z + w * y)
    out[..., 1] = 2.0 * (y * z - w * x)
    out[..., 2] = 1.0 - 2.0 * (x * x + y * y)
    return out


def j2_inverse(euler_rad: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3): J2⁻¹ with ν2 = J2⁻¹·η̇2 (SPEC §1, the corrected J2)."""
    phi, theta = euler_rad[..., 0], euler_rad[..., 1]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    out = np.zeros(phi.shape + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 0, 2] = -st
    out[..., 1, 1] = cf
    out[..., 1, 2] = sf * ct
    out[..., 2, 1] = -sf
    out[..., 2, 2] = cf * ct
    return out


def j2(euler_rad: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3): J2 with η̇2 = J2·ν2."""
    phi, theta = euler_rad[..., 0], euler_rad[..., 1]
    cf, sf, ct, tt = np.cos(phi), np.sin(phi), np.cos(theta), np.tan(theta)
    one, zero = np.ones_like(phi), np.zeros_like(phi)
    return np.stack(
        [np.stack([one, sf * tt, cf * tt], -1), np.stack([zero, cf, -sf], -1), np.stack([zero, sf / ct, cf / ct], -1)],
        axis=-2,
    )


def wrap_angle(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap to (−π, π]."""
    return np.pi - np.mod(np.pi - angle_rad, 2.0 * np.pi)


def coriolis_regressor(nu: np.ndarray) -> np.ndarray:
    """f(ν2) = (q·r, p·r, p·q), paper (3)."""
    p, q, r = nu[..., 0], nu[..., 1], nu[..., 2]
    out = np.empty(nu.shape)
    out[..., 0] = q * r
    out[..., 1] = p * r
    out[..., 2] = p * q
    return out


# ---------------------------------------------------------------------------- outer loop
def outer_loop(
    pos_m: np.ndarray,
    vel_m_s: np.ndarray,
    pos_d_m: np.ndarray,
    vel_d_m_s: np.ndarray,
    acc_d_m_s2: np.ndarray,
    yaw_d_rad: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    mass_kg: float,
    drag_kt: float,
    gravity_m_s2: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SPEC §4.1. Returns the virtual input A (N, 3) in m/s² (world), and (φd, θd) (N, 2) rad.

    ``U = η̈1d + KD(η̇1d − η̇1) + KP(η1d − η1)``; ``A = U + g·z + (kt/m)·η̇1``;
    ``θd = atan2(Ax cψd + Ay sψd, Az)``; ``φd = asin((Ax sψd − Ay cψd)/|A|)``, so that
    ``|A|·R(φd, θd, ψd)·z = A``. The thrust is ``u = m·A·(R·z)`` with the *actual* R.
    """
    u_virtual = acc_d_m_s2 + kd * (vel_d_m_s - vel_m_s) + kp * (pos_d_m - pos_m)
    a = u_virtual + (drag_kt / mass_kg) * vel_m_s
    a[..., 2] += gravity_m_s2
    c, s = np.cos(yaw_d_rad), np.sin(yaw_d_rad)
    norm = np.sqrt(np.einsum("...i,...i->...", a, a))
    tilt = np.empty(a.shape[:-1] + (2,))
    tilt[..., 1] = np.arctan2(a[..., 0] * c + a[..., 1] * s, a[..., 2])
    tilt[..., 0] = np.arcsin(np.minimum(np.maximum((a[..., 0] * s - a[..., 1] * c) / np.maximum(norm, 1e-12), -1.0), 1.0))
    return a, tilt, norm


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
    updates), which is what the rate law's ν̇2d needs. State shape (N, k).
    """

    def __init__(self, wn_rad_s: float, zeta: float, dt_s: float) -> None:
        a = np.array([[0.0, 1.0, 0.0], [-wn_rad_s**2, -2.0 * zeta * wn_rad_s, wn_rad_s**2], [0.0, 0.0, 0.0]])
        m = _expm(a * dt_s)
        self._phi = m[:2, :2]
        self._gamma = m[:2, 2]
        self.x: np.ndarray | None = None
        self.xdot: np.ndarray | None = None

    @property
    def coefficients(self) -> tuple[float, float, float, float, float, float]:
        """(Φ00, Φ01, Φ10, Φ11, Γ0, Γ1) of ``[x, ẋ] ← Φ·[x, ẋ] + Γ·r``."""
        (p00, p01), (p10, p11) = self._phi
        g0, g1 = self._gamma
        return float(p00), float(p01), float(p10), float(p11), float(g0), float(g1)

    def reset(self, x: np.ndarray, xdot: np.ndarray) -> None:
        self.x, self.xdot = np.array(x, dtype=float), np.array(xdot, dtype=float)

    def advance(self, target: np.ndarray) -> None:
        p00, p01, p10, p11, g0, g1 = self.coefficients
        x, xd = self.x, self.xdot
        self.x, self.xdot = p00 * x + p01 * xd + g0 * target, p10 * x + p11 * xd + g1 * target


# ---------------------------------------------------------------------------- adaptive controller
@dataclass(frozen=True)
class ControllerGains:
    """Every gain of SPEC §4 (per-axis arrays are (3,)).

    kp, kd: outer-loop PD gains (1/s², 1/s). k_eta: attitude gain of the link (1/s).
    angle_filter_wn_rad_s / _zeta: filter on (φd, θd, ψd); rate_filter_*: filter on ν2d.
    alpha (1/s), gamma1, gamma2: Theorem 3.1's gains. law: ``corrected`` (N2d = diag(ν̇2d),
    the form the proof needs) or ``printed`` (N2d = diag(ν2d), as typeset). adapt: False
    freezes Ŵ1, Ŵ2 at their initial values (the non-adaptive baseline).
    projection: clip Ŵ2 to [inertia_min, inertia_max] and Ŵ1 to [−w1_bound, w1_bound].
    pause_on_saturation: no adaptation in an update whose torque the rotors could not deliver.
    tilt_limit_rad: clip |φd|, |θd| (None: no limit, as in the paper).
    """

    kp: np.ndarray
    kd: np.ndarray
    k_eta: np.ndarray
    angle_filter_wn_rad_s: float
    angle_filter_zeta: float
    rate_filter_wn_rad_s: float
    rate_filter_zeta: float
    alpha: float
    gamma1: float
    gamma2: float
    law: str = "corrected"
    adapt: bool = True
    projection: bool = True
    inertia_min_kg_m2: np.ndarray = field(default_factory=lambda: np.full(3, 1e-4))
    inertia_max_kg_m2: np.ndarray = field(default_factory=lambda: np.full(3, 1.0))
    w1_bound: float = 1.0
    pause_on_saturation: bool = True
    tilt_limit_rad: float | None = None

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"controller.law: must be one of {LAWS}, got {self.law!r}")


@dataclass
class ControlOutput:
    """One controller update for N vehicles; every array has leading axis N."""

    thrust_n: np.ndarray  # (N, 4) rotor commands
    mix: MixResult
    u_n: np.ndarray  # (N,) requested collective thrust
    tau_nm: np.ndarray  # (N, 3) requested body torque
    eta_d_rad: np.ndarray  # (N, 3) raw desired angles (φd, θd, ψd)
    eta_d_filtered_rad: np.ndarray  # (N, 3)
    nu_d_rad_s: np.ndarray  # (N, 3) filtered desired body rates
    nu_d_dot_rad_s2: np.ndarray  # (N, 3)
    e_rad_s: np.ndarray  # (N, 3) rate tracking error ν2 − ν2d
    euler_rad: np.ndarray  # (N, 3) actual attitude
    adapting: np.ndarray  # (N,) adaptation ran this update


def adaptation_rates(
    gains: ControllerGains,
    e: np.ndarray,
    f: np.ndarray,
    w1_hat: np.ndarray,
    nu_d: np.ndarray,
    nu_d_dot: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(dŴ1/dt, dŴ2/dt) of (26), elementwise: ``γ1·f⊙e`` and ``γ2·e⊙(α·e + Ŵ1⊙f − N2d)`` with
    N2d = ν̇2d (``corrected``, which makes dV/dt = −α|e|²) or ν2d (``printed``)."""
    n2d = nu_d_dot if gains.law == "corrected" else nu_d
    return gains.gamma1 * f * e, gains.gamma2 * e * (gains.alpha * e + w1_hat * f - n2d)


class AdaptiveController:
    """Nested controller for N vehicles sharing gains; call :meth:`reset`, then :meth:`update`
    exactly once per control period ``dt_s`` (zero-order hold in between)."""

    def __init__(
        self,
        gains: ControllerGains,
        mixer: Mixer,
        *,
        mass_kg: float,
        drag_kt: float,
        gravity_m_s2: float,
        dt_s: float,
        w1_initial: np.ndarray,
        w2_initial_kg_m2: np.ndarray,
    ) -> None:
        self.gains = gains
        self.mixer = mixer
        self.mass_kg, self.drag_kt, self.gravity = mass_kg, drag_kt, gravity_m_s2
        self.dt_s = dt_s
        self.w1_hat = np.array(w1_initial, dtype=float, ndmin=2)
        self.w2_hat = np.array(w2_initial_kg_m2, dtype=float, ndmin=2)
        self._angle_filter = SecondOrderFilter(gains.angle_filter_wn_rad_s, gains.angle_filter_zeta, dt_s)
        self._rate_filter = SecondOrderFilter(gains.rate_filter_wn_rad_s, gains.rate_filter_zeta, dt_s)

    def reset(self, quat_wxyz: np.ndarray, nu_rad_s: np.ndarray, yaw_d_rad: np.ndarray | float = 0.0) -> None:
        """Start the command filters on the actual attitude and rates, so e(0) = 0 and nothing
        jumps at t = 0. The filtered yaw starts on the branch of the actual yaw nearest ψd, so a
        continuous ψd (which may exceed π) is followed without an extra turn."""
        euler = euler_zyx_from_quat(np.atleast_2d(quat_wxyz))
        nu = np.atleast_2d(np.asarray(nu_rad_s, dtype=float))
        euler_rate = np.einsum("nij,nj->ni", j2(euler), nu)
        yaw_d = np.broadcast_to(np.asarray(yaw_d_rad, dtype=float), euler[:, 2].shape)
        euler[:, 2] = yaw_d + wrap_angle(euler[:, 2] - yaw_d)
        self._angle_filter.reset(euler, euler_rate)
        self._rate_filter.reset(nu, np.zeros_like(nu))

    def update(
        self,
        pos_m: np.ndarray,
        vel_m_s: np.ndarray,
        quat_wxyz: np.ndarray,
        nu_rad_s: np.ndarray,
        pos_d_m: np.ndarray,
        vel_d_m_s: np.ndarray,
        acc_d_m_s2: np.ndarray,
        yaw_d_rad: np.ndarray,
    ) -> ControlOutput:
        """One control update. Positions/velocities world frame, ν2 body frame; (N, ·) arrays
        (the reference may broadcast)."""
        g = self.gains
        a, tilt_d, _ = outer_loop(
            pos_m, vel_m_s, pos_d_m, vel_d_m_s, acc_d_m_s2, yaw_d_rad, g.kp, g.kd, self.mass_kg, self.drag_kt, self.gravity
        )
        if g.tilt_limit_rad is not None:
            tilt_d = np.clip(tilt_d, -g.tilt_limit_rad, g.tilt_limit_rad)
        u = self.mass_kg * np.einsum("ni,ni->n", a, body_z_from_quat(quat_wxyz))
        euler = euler_zyx_from_quat(quat_wxyz)
        yaw_d = np.broadcast_to(yaw_d_rad, euler[:, 2].shape)
        eta_d = np.concatenate([tilt_d, yaw_d[:, None]], axis=1)

        # Link: filtered angles → desired body rates (SPEC §4.2); the yaw error is wrapped.
        eta_f, eta_f_dot = self._angle_filter.x, self._angle_filter.xdot
        err = eta_f - euler
        err[:, 2] = wrap_angle(err[:, 2])
        nu_d_raw = np.einsum("nij,nj->ni", j2_inverse(euler), eta_f_dot + g.k_eta * err)
        nu_d, nu_d_dot = self._rate_filter.x, self._rate_filter.xdot

        # Theorem 3.1.
        nu = np.asarray(nu_rad_s, dtype=float)
        e = nu - nu_d
        f = coriolis_regressor(nu)
        s = g.alpha * e + self.w1_hat * f - nu_d_dot
        tau = -self.w2_hat * s
        mix = self.mixer.mix(np.concatenate([u[:, None], tau], axis=1))

        adapting = np.full(e.shape[0], g.adapt)
        if g.pause_on_saturation:
            adapting &= ~mix.saturated
        if g.adapt:
            k = adapting[:, None] * self.dt_s
            dw1, dw2 = adaptation_rates(g, e, f, self.w1_hat, nu_d, nu_d_dot)
            self.w1_hat = self.w1_hat + k * dw1
            self.w2_hat = self.w2_hat + k * dw2
            if g.projection:
                self.w1_hat = np.minimum(np.maximum(self.w1_hat, -g.w1_bound), g.w1_bound)
                self.w2_hat = np.minimum(np.maximum(self.w2_hat, g.inertia_min_kg_m2), g.inertia_max_kg_m2)

        # The filters see this update's commands and hold them over the coming period.
        self._angle_filter.advance(eta_d)
        self._rate_filter.advance(nu_d_raw)
        return ControlOutput(mix.thrust_n, mix, u, tau, eta_d, eta_f, nu_d, nu_d_dot, e, euler, adapting)
