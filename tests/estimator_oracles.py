"""Oracle data for the estimator zoo: a known rigid body integrated in numpy, fed as the flight would.

Plant: I·ν̇ + ν × (I·ν) = τ + b + w, integrated with RK4 at ``substeps`` steps per control period
(with an optional first-order rotor lag T·τ̇ = τ_cmd − τ in the state). Per control period k the
estimator sees the rates at the start of the period (optionally with gyro white noise) and the
torque command held over it. Everything random comes from seeded numpy Generators.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadadapt.estimators.base import Estimator, RateSignals, w1_from_inertia

TRUE_DIAG = np.array([0.0080, 0.0075, 0.0140])  # kg·m²; Ix + Iy − Iz = 0.0015 (a physical body)
NOMINAL = np.array([0.0069, 0.0069, 0.0129])  # the project's Table 1 values, the starting guess


def tensor(diag=TRUE_DIAG, products=(0.0, 0.0, 0.0)) -> np.ndarray:
    ixy, ixz, iyz = products
    return np.array([[diag[0], ixy, ixz], [ixy, diag[1], iyz], [ixz, iyz, diag[2]]], dtype=float)


# Exciting torque: two sines per axis at incommensurate frequencies (Hz), amplitude per sine (N·m).
_FREQ_HZ = np.array([[0.7, 1.9], [0.9, 2.3], [0.5, 1.3]])


@dataclass
class FlightData:
    """Sampled signals of N flights over K control periods (arrays (K, N, 3))."""

    dt_s: float
    nu_meas: np.ndarray
    nu_true: np.ndarray
    tau_cmd: np.ndarray  # what the estimator is told (held over the period)
    alpha: float

    @property
    def n_periods(self) -> int:
        return self.nu_meas.shape[0]

    @property
    def n_flights(self) -> int:
        return self.nu_meas.shape[1]

    def signals(self, k: int, flight: int | None = None) -> RateSignals:
        """RateSignals of period k: all flights as (N,) arrays, or one flight as floats.

        Made-up but consistent tracking signals: ν2d = 0, ν̇2d = 0, e = ν, α·e, s = α·e + W1·f."""
        if flight is None:
            nu = self.nu_meas[k].T
            tau = self.tau_cmd[k].T
            comp = lambda a: (a[0], a[1], a[2])  # noqa: E731
            zero = np.zeros(self.n_flights)
            sat = np.zeros(self.n_flights, dtype=bool)
        else:
            nu = self.nu_meas[k, flight]
            tau = self.tau_cmd[k, flight]
            comp = lambda a: (float(a[0]), float(a[1]), float(a[2]))  # noqa: E731
            zero = 0.0
            sat = False
        w1 = w1_from_inertia(*NOMINAL)
        f = (nu[1] * nu[2], nu[0] * nu[2], nu[0] * nu[1])
        ae = tuple(self.alpha * nu[i] for i in range(3))
        s = tuple(ae[i] + w1[i] * f[i] for i in range(3))
        zeros = (zero, zero, zero) if flight is None else (0.0, 0.0, 0.0)
        return RateSignals(
            t_s=k * self.dt_s,
            nu_rad_s=comp(nu),
            nu_d_rad_s=zeros,
            nu_d_dot_rad_s2=zeros,
            e_rad_s=comp(nu),
            alpha_e=comp(np.array(ae)),
            s=comp(np.array(s)),
            tau_cmd_nm=comp(tau),
            saturated=sat,
        )


def _rhs(i_mat, i_inv, nu, tau):
    """ν̇ = I⁻¹(τ − ν × Iν), batched (N, 3)."""
    inu = nu @ i_mat.T
    # ν × Iν written out: np.cross is several times slower on small arrays.
    gyro = np.empty_like(nu)
    gyro[:, 0] = nu[:, 1] * inu[:, 2] - nu[:, 2] * inu[:, 1]
    gyro[:, 1] = nu[:, 2] * inu[:, 0] - nu[:, 0] * inu[:, 2]
    gyro[:, 2] = nu[:, 0] * inu[:, 1] - nu[:, 1] * inu[:, 0]
    return (tau - gyro) @ i_inv.T


def diag_rhs(diag: np.ndarray, nu: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """ν̇ of N bodies (nu, tau (N, 3)) with the diagonal inertia ``diag`` (3,): Euler's
    equations I·ν̇ = τ − ν × (I·ν), written out per component."""
    inu = nu * diag
    gyro = np.empty_like(nu)
    gyro[:, 0] = nu[:, 1] * inu[:, 2] - nu[:, 2] * inu[:, 1]
    gyro[:, 1] = nu[:, 2] * inu[:, 0] - nu[:, 0] * inu[:, 2]
    gyro[:, 2] = nu[:, 0] * inu[:, 1] - nu[:, 1] * inu[:, 0]
    return (tau - gyro) / diag


def rk4_diag(diag: np.ndarray, nu: np.ndarray, tau: np.ndarray, h: float) -> np.ndarray:
    """One RK4 step of :func:`diag_rhs` over h s, the torque held."""
    k1 = diag_rhs(diag, nu, tau)
    k2 = diag_rhs(diag, nu + 0.5 * h * k1, tau)
    k3 = diag_rhs(diag, nu + 0.5 * h * k2, tau)
    k4 = diag_rhs(diag, nu + h * k3, tau)
    return nu + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


def simulate(
    i_mat: np.ndarray,
    dt_s: float = 0.005,
    duration_s: float = 20.0,
    n_flights: int = 1,
    seed: int = 0,
    amplitude_nm: float = 0.01,
    damping_nm_s: float = 0.01,
    bias_nm=(0.0, 0.0, 0.0),
    tau_motor_s: float | None = None,
    process_noise_nm: float = 0.0,
    torque_report_noise_nm: float = 0.0,
    gyro_noise_rad_s: float = 0.0,
    substeps: int = 4,
    alpha: float = 20.0,
    freq_scale: float = 1.0,
    steps_nm: float = 0.0,
    step_s: float = 0.1,
    rotor_start_offset_nm=(0.0, 0.0, 0.0),
) -> FlightData:
    """Open-loop exciting flights: τ_cmd = Σ sines − c·ν_meas (weak damping keeps rates bounded).

    process_noise_nm: white torque per period acting on the plant, unknown to the estimator.
    torque_report_noise_nm: white noise on the torque the estimator is told (not on the plant).
    gyro_noise_rad_s: white noise on the sampled rates (plant and controller see it via c·ν_meas).
    freq_scale: multiplies the excitation frequencies.
    steps_nm / step_s: adds random torque steps (std steps_nm, a new level every step_s): a broad
        spectrum, where a rotor lag shows (with smooth open-loop sines its error is nearly
        orthogonal to ν̇: τ ≈ τ_cmd − T·τ̇_cmd).
    rotor_start_offset_nm: with the lag, the rotors' torque at the start minus the first command
        (0: settled on it, as the estimators assume).
    """
    rng = np.random.default_rng(seed)
    k_total = int(round(duration_s / dt_s))
    i_inv = np.linalg.inv(i_mat)
    phase = rng.uniform(0, 2 * np.pi, size=(n_flights, 3, 2))
    nu = rng.normal(0.0, 0.3, size=(n_flights, 3))
    tau_real = np.zeros((n_flights, 3))
    bias = np.asarray(bias_nm, dtype=float)
    out_meas = np.empty((k_total, n_flights, 3))
    out_true = np.empty((k_total, n_flights, 3))
    out_tau = np.empty((k_total, n_flights, 3))
    h = dt_s / substeps
    w2pi = 2 * np.pi * _FREQ_HZ * freq_scale  # (3, 2)
    steps = np.zeros((n_flights, 3))
    per_step = max(1, int(round(step_s / dt_s)))
    for k in range(k_total):
        t = k * dt_s
        if steps_nm and k % per_step == 0:
            steps = steps_nm * rng.standard_normal((n_flights, 3))
        meas = nu + gyro_noise_rad_s * rng.standard_normal((n_flights, 3)) if gyro_noise_rad_s else nu.copy()
        cmd = amplitude_nm * np.sin(w2pi[None] * t + phase).sum(axis=2) - damping_nm_s * meas + steps
        w = process_noise_nm * rng.standard_normal((n_flights, 3)) if process_noise_nm else 0.0
        out_meas[k], out_true[k] = meas, nu
        out_tau[k] = cmd + (torque_report_noise_nm * rng.standard_normal((n_flights, 3)) if torque_report_noise_nm else 0.0)
        if k == 0 and tau_motor_s is not None:
            tau_real = cmd + np.asarray(rotor_start_offset_nm, dtype=float)  # 0: settled, as the estimators assume
        for _ in range(substeps):
            if tau_motor_s is None:
                ext = cmd + bias + w
                k1 = _rhs(i_mat, i_inv, nu, ext)
                k2 = _rhs(i_mat, i_inv, nu + 0.5 * h * k1, ext)
                k3 = _rhs(i_mat, i_inv, nu + 0.5 * h * k2, ext)
                k4 = _rhs(i_mat, i_inv, nu + h * k3, ext)
                nu = nu + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
            else:
                def f(nu_, tr_):
                    return _rhs(i_mat, i_inv, nu_, tr_ + bias + w), (cmd - tr_) / tau_motor_s

                a1, b1 = f(nu, tau_real)
                a2, b2 = f(nu + 0.5 * h * a1, tau_real + 0.5 * h * b1)
                a3, b3 = f(nu + 0.5 * h * a2, tau_real + 0.5 * h * b2)
                a4, b4 = f(nu + h * a3, tau_real + h * b3)
                nu = nu + (h / 6) * (a1 + 2 * a2 + 2 * a3 + a4)
                tau_real = tau_real + (h / 6) * (b1 + 2 * b2 + 2 * b3 + b4)
    return FlightData(dt_s=dt_s, nu_meas=out_meas, nu_true=out_true, tau_cmd=out_tau, alpha=alpha)


def reset_batch(est: Estimator, n_flights: int, start=NOMINAL) -> None:
    comps = tuple(np.full(n_flights, float(v)) for v in start)
    est.reset(w1_from_inertia(*comps), comps)


def reset_single(est: Estimator, start=NOMINAL) -> None:
    comps = tuple(float(v) for v in start)
    est.reset(w1_from_inertia(*comps), comps)


def run_batch(est: Estimator, data: FlightData, start=NOMINAL, record_every: int | None = None):
    """Feed all flights as (N,) arrays. Returns the final inertia (N, 3) and, if asked, the
    history every ``record_every`` periods (M, N, 3)."""
    reset_batch(est, data.n_flights, start)
    hist = []
    for k in range(data.n_periods):
        est.update(data.signals(k), data.dt_s)
        if record_every and (k + 1) % record_every == 0:
            hist.append(np.column_stack(est.inertia_kg_m2))
    final = np.column_stack(est.inertia_kg_m2)
    return (final, np.array(hist)) if record_every else final


def run_single(est: Estimator, data: FlightData, flight: int, start=NOMINAL) -> np.ndarray:
    reset_single(est, start)
    for k in range(data.n_periods):
        est.update(data.signals(k, flight), data.dt_s)
    return np.array(est.inertia_kg_m2)


def fly_closed_loop(
    est: Estimator,
    i_mat: np.ndarray,
    dt_s: float = 0.002,
    duration_s: float = 20.0,
    alpha: float = 20.0,
    amplitude_rad_s: float = 1.5,
    substeps: int = 2,
    start=NOMINAL,
) -> np.ndarray:
    """One flight with ``est`` in the control role: τ = −Ŵ2⊙s, s = α·e + Ŵ1⊙f − ν̇2d (SPEC §4.3),
    desired rates ν2d(t) = sums of sines (analytic ν̇2d). Returns the inertia history (K, 3)."""
    i_inv = np.linalg.inv(i_mat)
    reset_single(est, start)
    nu = np.zeros((1, 3))
    w2pi = 2 * np.pi * _FREQ_HZ * 0.6
    phase = np.array([[0.0, 1.0], [2.0, 0.5], [1.0, 3.0]])
    hist = np.empty((int(round(duration_s / dt_s)), 3))
    h = dt_s / substeps
    for k in range(hist.shape[0]):
        t = k * dt_s
        nud = amplitude_rad_s * np.sin(w2pi * t + phase).sum(axis=1)
        nud_dot = amplitude_rad_s * (w2pi * np.cos(w2pi * t + phase)).sum(axis=1)
        v = nu[0]
        e = v - nud
        f = np.array([v[1] * v[2], v[0] * v[2], v[0] * v[1]])
        w1 = np.array(est.w1)
        w2 = np.array(est.inertia_kg_m2)
        s = alpha * e + w1 * f - nud_dot
        tau = -w2 * s
        fl = lambda a: tuple(float(x) for x in a)  # noqa: E731
        est.update(
            RateSignals(t, fl(v), fl(nud), fl(nud_dot), fl(e), fl(alpha * e), fl(s), fl(tau), False), dt_s
        )
        ext = tau[None]
        for _ in range(substeps):
            k1 = _rhs(i_mat, i_inv, nu, ext)
            k2 = _rhs(i_mat, i_inv, nu + 0.5 * h * k1, ext)
            k3 = _rhs(i_mat, i_inv, nu + 0.5 * h * k2, ext)
            k4 = _rhs(i_mat, i_inv, nu + h * k3, ext)
            nu = nu + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        hist[k] = est.inertia_kg_m2
    return hist


def interpreted_json(snippet: str):
    """Run ``snippet`` (Python source printing JSON on its last line) in a fresh interpreter with
    NUMBA_DISABLE_JIT=1 from the repository root, and return that parsed line: the reference
    path's numbers, for the interpreted = compiled tests."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    done = subprocess.run([sys.executable, "-c", snippet], cwd=root, env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])
