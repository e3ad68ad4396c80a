"""Oracles for the sensor models (pure numpy; no MuJoCo).

Statistical tolerances: a sample mean of M independent N(0, σ²) draws has standard error
σ/√M, a sample variance relative standard error √(2/(M−1)) and a sample std about half that;
every statistical check below allows 4 standard errors (a false failure once in ~16 000 runs
per check), and the seeds are fixed, so the tests are deterministic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadadapt.sensors.attitude import MahonyFilter, NoisyOrientation
from quadadapt.sensors.base import PlantTruth
from quadadapt.sensors.delay import DelayLine
from quadadapt.sensors.imu import (
    BMI088_GYRO_NOISE_DENSITY_RAD_S_SQRT_HZ,
    Accelerometer,
    Gyro,
    InertialSensor,
)
from quadadapt.sensors.mocap import Mocap
from quadadapt.sensors.quat import attitude_error_rad, quat_conj, quat_exp, quat_log, quat_mul, rotate, rotate_inv
from quadadapt.sensors.stage import RealisticSensors

G = 9.81
UP = np.array([0.0, 0.0, 1.0])


def truth_at(t: float, n: int, omega=(0.3, -0.2, 0.5), phase: np.ndarray | None = None) -> PlantTruth:
    """A smooth flight: a circle in x-y with a climb, and a constant body rate."""
    ph = np.zeros(n) if phase is None else phase
    c, s = np.cos(t + ph), np.sin(t + ph)
    pos = np.stack([c, s, 1.0 + 0.1 * t + 0 * c], -1)
    vel = np.stack([-s, c, 0.1 + 0 * c], -1)
    acc = np.stack([-c, -s, 0 * c], -1)
    w = np.broadcast_to(np.asarray(omega, dtype=float), (n, 3))
    q = quat_exp(w * t)
    f_b = rotate_inv(q, acc + G * UP)
    return PlantTruth(pos, vel, q, np.array(w), f_b)


# --------------------------------------------------------------------------- IMU noise and bias

@pytest.mark.parametrize("dt_s", [1e-3, 4e-3])
@pytest.mark.parametrize("cls,density", [(Gyro, BMI088_GYRO_NOISE_DENSITY_RAD_S_SQRT_HZ), (Accelerometer, 1.86e-3)])
def test_white_noise_mean_and_std_match_the_density(cls, density, dt_s):
    n, steps = 64, 2000
    kw = ({"noise_density_rad_s_sqrt_hz": density, "bias_random_walk_rad_s2_sqrt_hz": 0.0}
          if cls is Gyro else {"noise_density_m_s2_sqrt_hz": density, "bias_random_walk_m_s3_sqrt_hz": 0.0})
    sensor = cls(**kw)
    sensor.reset(n, np.random.default_rng(1), dt_s)
    x = np.array([0.1, -0.2, 9.81])
    err = np.stack([sensor.measure(np.broadcast_to(x, (n, 3))) for _ in range(steps)]) - x
    sigma = density / math.sqrt(dt_s)
    m = err[..., 0].size
    for axis in range(3):
        e = err[..., axis].ravel()
        assert abs(e.mean()) < 4 * sigma / math.sqrt(m)
        assert abs(e.std() / sigma - 1.0) < 4 / math.sqrt(2 * m)


def test_bias_random_walk_variance_grows_as_density_squared_times_t():
    k_density, dt_s, n = 2e-3, 0.01, 2000
    gyro = Gyro(noise_density_rad_s_sqrt_hz=0.0, bias_random_walk_rad_s2_sqrt_hz=k_density)
    gyro.reset(n, np.random.default_rng(2), dt_s)
    x = np.zeros((n, 3))
    checks = {100: None, 250: None, 500: None}
    for k in range(1, 501):
        y = gyro.measure(x)  # reads b_{k-1}; the bias has taken k-1 steps
        if k in checks:
            checks[k] = y.copy()
    m = 3 * n
    for k, y in checks.items():
        t = (k - 1) * dt_s
        ratio = y.var() / (k_density**2 * t)  # mean is 0 by construction; var about 0
        assert abs(ratio - 1.0) < 4 * math.sqrt(2 / (m - 1)), (k, ratio)


def test_initial_bias_and_scale_factor_are_exact_without_noise():
    n = 5
    sens = InertialSensor(initial_bias=[0.01, -0.02, 0.03], scale_factor_error=[0.01, -0.005, 0.002])
    sens.reset(n, np.random.default_rng(3), 1e-3)
    x = np.random.default_rng(4).normal(size=(n, 3))
    y = sens.measure(x)
    np.testing.assert_allclose(y, x * [1.01, 0.995, 1.002] + [0.01, -0.02, 0.03], rtol=0, atol=1e-15)


def test_random_initial_bias_has_its_std():
    n = 4000
    gyro = Gyro(noise_density_rad_s_sqrt_hz=0.0, bias_random_walk_rad_s2_sqrt_hz=0.0,
                initial_bias_std_rad_s=0.02)
    gyro.reset(n, np.random.default_rng(5), 1e-3)
    b = gyro.bias
    assert abs(b.mean()) < 4 * 0.02 / math.sqrt(b.size)
    assert abs(b.std() / 0.02 - 1) < 4 / math.sqrt(2 * b.size)


# ------------------------------------------------------------------------------------ delay line

@pytest.mark.parametrize("k", [0, 1, 3, 7])
def test_delay_line_shifts_by_exactly_k_samples(k):
    x = np.random.default_rng(6).normal(size=(50, 4, 3))
    line = DelayLine(k)
    line.reset(x[0] * 0 + 5.0)
    out = np.stack([line.push(v) for v in x])
    np.testing.assert_array_equal(out[k:], x[: len(x) - k])
    np.testing.assert_array_equal(out[:k], np.full((k, 4, 3), 5.0))


def test_stage_measurement_delay_is_exactly_k_periods():
    n, dt = 3, 1e-3
    stage = RealisticSensors(attitude="truth", delay_steps={"nu_rad_s": 3, "pos_m": 2})
    stage.reset(n, np.random.default_rng(0), truth_at(0.0, n, omega=(0, 0, 0)), dt)
    truths, meas = [], []
    for j in range(20):
        tr = truth_at(j * dt, n, omega=(0.1 * j, 0, 0))  # rates that change every step
        truths.append(tr)
        meas.append(stage.measure(j * dt, tr))
    for j in range(3, 20):
        np.testing.assert_array_equal(meas[j].nu_rad_s, truths[j - 3].nu_rad_s)
        np.testing.assert_array_equal(meas[j].pos_m, truths[j - 2].pos_m)
        np.testing.assert_array_equal(meas[j].vel_m_s, truths[j].vel_m_s)


# ----------------------------------------------------------------------------------------- mocap

def test_mocap_holds_between_samples_and_its_latency_is_exact():
    dt, n = 1e-3, 2
    mocap = Mocap(rate_hz=100.0, noise_std_m=0.0, latency_s=0.020, velocity_cutoff_hz=None)
    pos = lambda t: np.stack([np.full(n, 0.3 * t), np.full(n, -0.1 * t), np.full(n, 1.0)], -1)
    mocap.reset(n, np.random.default_rng(0), 0.0, pos(0.0), np.tile([0.3, -0.1, 0.0], (n, 1)))
    for j in range(200):
        p, v = mocap.measure(j * dt, pos(j * dt))
        if j >= 20:
            capture_step = 10 * ((j - 20) // 10)  # the last capture at least 20 ms old
            np.testing.assert_allclose(p, pos(capture_step * dt), rtol=0, atol=1e-15)
            # Constant velocity: the difference of captures is exact.
            np.testing.assert_allclose(v, np.tile([0.3, -0.1, 0.0], (n, 1)), rtol=0, atol=1e-12)
        else:
            np.testing.assert_allclose(p, pos(0.0), atol=1e-15)
        assert mocap.captured == (j % 10 == 0)
        assert mocap.arrived == (j >= 20 and j % 10 == 0)


def test_mocap_noise_std_and_differenced_velocity_std():
    n, dt, sigma = 200, 1e-2, 0.5e-3
    mocap = Mocap(rate_hz=100.0, noise_std_m=sigma, latency_s=0.0, velocity_cutoff_hz=None)
    zero = np.zeros((n, 3))
    mocap.reset(n, np.random.default_rng(8), 0.0, zero, zero)
    ps, vs = [], []
    for j in range(300):
        p, v = mocap.measure(j * dt, zero)
        ps.append(p.copy())
        vs.append(v.copy())
    ps, vs = np.array(ps[2:]), np.array(vs[2:])
    m = ps.size
    assert abs(ps.std() / sigma - 1) < 4 / math.sqrt(2 * m)
    # Successive differences are correlated (lag 1: −1/2) so the plain SE understates; 8 SE.
    assert abs(vs.std() / (math.sqrt(2) * sigma / dt) - 1) < 8 / math.sqrt(2 * m)


# -------------------------------------------------------------------------------------- attitude

def _simulate_filter(filt, steps, dt, n, gyro_fn, accel_fn, heading=True, q0=None, omega=(0.3, -0.2, 0.5)):
    w = np.broadcast_to(np.asarray(omega, float), (n, 3))
    filt.reset(q0)
    errs = []
    for k in range(steps):
        q_true = quat_exp(w * (k * dt))
        f_b = rotate_inv(q_true, np.broadcast_to(G * UP, (n, 3)))
        h_b = rotate_inv(q_true, np.broadcast_to([1.0, 0, 0], (n, 3))) if heading else None
        q_est = filt.update(gyro_fn(w), accel_fn(f_b), dt, heading_b=h_b)
        errs.append(attitude_error_rad(q_est, quat_exp(w * ((k + 1) * dt))))
    return np.array(errs)


def test_mahony_converges_to_the_true_attitude_from_an_initial_error():
    n, dt = 6, 1e-2
    rng = np.random.default_rng(9)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.deg2rad([10, 30, 45, 60, 90, 120])[:, None]
    q0 = quat_exp(axes * angles)  # the true attitude at t = 0 is the identity
    bias = np.array([0.02, -0.01, 0.015])
    filt = MahonyFilter()
    errs = _simulate_filter(filt, int(60 / dt), dt, n, lambda w: w + bias, lambda f: f, q0=q0)
    np.testing.assert_allclose(errs[0], angles[:, 0], atol=0.02)
    # Measured (dt = 10 ms): largest error 0.14 rad at 5 s, 2e-3 at 30 s, 2.4e-6 at 60 s.
    assert errs[int(30 / dt)].max() < 5e-3
    assert errs[-1].max() < 1e-5, errs[-1]
    np.testing.assert_allclose(filt.gyro_bias_rad_s, np.tile(bias, (n, 1)), atol=1e-5)


def test_mahony_with_bmi088_noise_stays_within_its_stated_error():
    n, dt = 8, 2e-3
    gyro, accel = Gyro(), Accelerometer()
    gyro.reset(n, np.random.default_rng(10), dt)
    accel.reset(n, np.random.default_rng(11), dt)
    orient = NoisyOrientation()
    orient.reset(n, np.random.default_rng(12))
    filt = MahonyFilter()
    w = np.broadcast_to(np.array([0.3, -0.2, 0.5]), (n, 3))
    filt.reset(np.tile([1.0, 0, 0, 0], (n, 1)))
    errs = []
    for k in range(int(12 / dt)):
        q_true = quat_exp(w * (k * dt))
        f_b = rotate_inv(q_true, np.broadcast_to(G * UP, (n, 3)))
        h_b = rotate_inv(orient.measure(q_true), np.broadcast_to([1.0, 0, 0], (n, 3)))
        q_est = filt.update(gyro.measure(w), accel.measure(f_b), dt, heading_b=h_b)
        errs.append(attitude_error_rad(q_est, quat_exp(w * ((k + 1) * dt))))
    errs = np.array(errs)[int(4 / dt):]
    print(f"Mahony with noise: RMS {np.degrees(np.sqrt(np.mean(errs**2))):.4f} deg, max {np.degrees(errs.max()):.4f} deg")
    rms_deg = np.degrees(np.sqrt(np.mean(errs**2)))
    # Stated: with the defaults (BMI088 noise, RotorS bias walk, 0.5° heading noise, k_P = 1),
    # the RMS attitude error is below 0.25° and the largest below 0.6° (measured: 0.11°, 0.25°).
    assert rms_deg < 0.25, rms_deg
    assert np.degrees(errs.max()) < 0.6


def test_noisy_orientation_error_has_the_given_std():
    n, sigma = 500, np.deg2rad(0.5)
    meas = NoisyOrientation(std_rad=sigma)
    meas.reset(n, np.random.default_rng(13))
    q = quat_exp(np.random.default_rng(14).normal(size=(n, 3)))
    d = np.stack([quat_log(quat_mul(quat_conj(q), meas.measure(q))) for _ in range(40)])
    m = d[..., 0].size
    assert abs(d.mean()) < 4 * sigma / math.sqrt(d.size)
    for axis in range(3):
        assert abs(d[..., axis].std() / sigma - 1) < 4 / math.sqrt(2 * m)


def test_quaternion_helpers():
    rng = np.random.default_rng(15)
    v = rng.normal(size=(10, 3))
    q = quat_exp(rng.normal(size=(10, 3)))
    np.testing.assert_allclose(rotate_inv(q, rotate(q, v)), v, atol=1e-14)
    phi = rng.normal(size=(10, 3))
    phi *= (np.pi * 0.9) / np.maximum(np.linalg.norm(phi, axis=1, keepdims=True), np.pi * 0.9)
    np.testing.assert_allclose(quat_log(quat_exp(phi)), phi, atol=1e-12)
    # exp(θ ẑ) rotates x into (cos θ, sin θ, 0): body → world.
    qz = quat_exp(np.array([[0, 0, 0.3]]))
    np.testing.assert_allclose(rotate(qz, np.array([[1.0, 0, 0]])), [[np.cos(0.3), np.sin(0.3), 0]], atol=1e-15)


# ------------------------------------------------------------------- seeds, batch, the stage

def _run_stage(stage, rngs, n, steps=300, dt=1e-3, phase=None):
    stage.reset_flights(rngs, truth_at(0.0, n, phase=phase), dt)
    out = []
    for j in range(steps):
        m = stage.measure(j * dt, truth_at(j * dt, n, phase=phase))
        out.append(np.concatenate([np.asarray(a) for a in m], axis=1))
    return np.array(out)


def test_same_seed_same_numbers_different_seed_different():
    n = 3
    a = _run_stage(RealisticSensors.realistic(), np.random.default_rng(21).spawn(n), n)
    b = _run_stage(RealisticSensors.realistic(), np.random.default_rng(21).spawn(n), n)
    c = _run_stage(RealisticSensors.realistic(), np.random.default_rng(22).spawn(n), n)
    np.testing.assert_array_equal(a, b)
    # Every element differs once every part's noise has entered (the mocap's first frame
    # arrives at 10 ms; before it the velocity is the initial truth).
    assert not np.any(a[20:] == c[20:])


def test_batch_equals_single_flights_with_the_spawned_generators():
    n = 4
    phase = np.linspace(0, 1, n)
    batch = RealisticSensors.realistic(delay_steps={"nu_rad_s": 2})
    stage_rng = np.random.default_rng(31)
    batch.reset(n, stage_rng, truth_at(0.0, n, phase=phase), 1e-3)  # reset = spawn(n)
    ref = _run_stage(RealisticSensors.realistic(delay_steps={"nu_rad_s": 2}),
                     np.random.default_rng(31).spawn(n), n, phase=phase)
    kids = np.random.default_rng(31).spawn(n)
    for i in range(n):
        single = _run_stage(RealisticSensors.realistic(delay_steps={"nu_rad_s": 2}), [kids[i]], 1,
                            phase=phase[i:i + 1])
        np.testing.assert_array_equal(single[:, 0], ref[:, i])


def test_switching_a_part_off_leaves_the_others_numbers_unchanged():
    n = 2
    full = _run_stage(RealisticSensors.realistic(attitude="truth"), np.random.default_rng(41).spawn(n), n)
    no_mocap = _run_stage(RealisticSensors.realistic(attitude="truth", mocap=None),
                          np.random.default_rng(41).spawn(n), n)
    np.testing.assert_array_equal(full[..., 10:13], no_mocap[..., 10:13])  # the gyro's columns
    assert not np.array_equal(full[..., 0:3], no_mocap[..., 0:3])


def test_stage_logs_truth_and_measurement_side_by_side():
    n, dt = 2, 1e-3
    stage = RealisticSensors.realistic()
    stage.reset(n, np.random.default_rng(51), truth_at(0.0, n), dt)
    tr = truth_at(dt, n)
    m = stage.measure(dt, tr)
    log = stage.log_signals()
    for f in ("pos_m", "vel_m_s", "quat_wxyz", "nu_rad_s"):
        np.testing.assert_array_equal(log[f"true_{f}"], getattr(tr, f))
        np.testing.assert_array_equal(log[f"meas_{f}"], getattr(m, f))
    assert log["gyro_bias_rad_s"].shape == (n, 3) and log["attitude_error_rad"].shape == (n, 1)
    assert np.all(log["attitude_error_rad"] < 0.01)


def test_all_truth_stage_is_exact():
    n, dt = 2, 1e-3
    stage = RealisticSensors(attitude="truth")
    stage.reset(n, np.random.default_rng(0), truth_at(0.0, n), dt)
    tr = truth_at(0.5, n)
    m = stage.measure(0.5, tr)
    for f in ("pos_m", "vel_m_s", "quat_wxyz", "nu_rad_s"):
        np.testing.assert_array_equal(getattr(m, f), getattr(tr, f))


def test_realistic_stage_attitude_error_on_an_accelerating_flight():
    """All defaults (BMI088 IMU, Mahony with heading and mocap acceleration compensation, 100 Hz
    mocap with 10 ms latency) on a 1 m/s circle (1 m/s² centripetal, 1 rad/s): stated bounds
    RMS < 0.6°, max < 1.5° after 4 s (measured over 5–15 s: RMS 0.35°, max 0.9°; without the
    compensation 5°)."""
    n, dt = 4, 2e-3
    stage = RealisticSensors.realistic()
    stage.reset(n, np.random.default_rng(1), truth_at(0.0, n), dt)
    errs = []
    for j in range(1, int(10 / dt)):
        tr = truth_at(j * dt, n)
        m = stage.measure(j * dt, tr)
        errs.append(attitude_error_rad(m.quat_wxyz, tr.quat_wxyz))
    errs = np.degrees(np.array(errs)[int(4 / dt):])
    print(f"stage on a circle: attitude RMS {np.sqrt(np.mean(errs**2)):.3f} deg, max {errs.max():.3f} deg")
    assert np.sqrt(np.mean(errs**2)) < 0.6
    assert errs.max() < 1.5
