"""Oracles for the wind models (pure numpy; no MuJoCo).

Spectra: Welch-style averaged periodograms (Hann window, 4096-sample segments, 50 % overlap,
numpy FFT) of 64 seeded flights × 2¹⁵ samples at 100 Hz, averaged over 8 log-spaced bands of
0.2–5 Hz, against the Dryden PSDs averaged over the same bins: every band within 8 %
(measured: within 4 %). The band starts at 0.2 Hz, 8 frequency bins above zero, because below
that the window's finite resolution biases a periodogram of these steep spectra upwards (+9 %
measured at 0.1–0.16 Hz); it stops at 5 Hz (a tenth of Nyquist) where aliasing of the sampled
process is below 0.5 %. Variances: 4 standard errors, as in test_sensors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadadapt.disturbances.base import NoWind
from quadadapt.disturbances.wind import (
    FT_M,
    ConstantWind,
    DiscreteGust,
    DrydenTurbulence,
    WindField,
    dryden_psd_hz,
    low_altitude_parameters,
)

PARAMS = dict(sigma_u_m_s=1.0, sigma_v_m_s=0.8, sigma_w_m_s=0.5, length_u_m=20.0,
              length_v_m=20.0, length_w_m=5.0, airspeed_m_s=10.0)


@pytest.fixture(scope="module")
def long_record():
    n, dt, steps = 64, 0.01, 2**15
    turb = DrydenTurbulence(**PARAMS)
    turb.reset(n, np.random.default_rng(2024), dt)
    x = np.empty((steps, n, 3))
    for k in range(steps):
        turb.at(k * dt)
        x[k] = turb.uvw_m_s
    return x, dt


def welch(x: np.ndarray, dt: float, seg: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD per column of x (time first), averaged over segments and flights."""
    w = np.hanning(seg)
    acc, count = 0.0, 0
    for s0 in range(0, x.shape[0] - seg + 1, seg // 2):
        chunk = x[s0:s0 + seg] - x[s0:s0 + seg].mean(axis=0)
        spec = np.fft.rfft(chunk * w.reshape((-1,) + (1,) * (x.ndim - 1)), axis=0)
        acc = acc + np.sum(np.abs(spec) ** 2, axis=1)
        count += x.shape[1]
    psd = acc / count * 2.0 * dt / np.sum(w**2)
    return np.fft.rfftfreq(seg, dt), psd


@pytest.mark.parametrize("axis,sigma,length,longitudinal", [
    (0, 1.0, 20.0, True), (1, 0.8, 20.0, False), (2, 0.5, 5.0, False)])
def test_dryden_spectra_match_the_psd(long_record, axis, sigma, length, longitudinal):
    x, dt = long_record
    f, psd = welch(x, dt)
    model = dryden_psd_hz(f, sigma, length, 10.0, longitudinal)
    edges = np.geomspace(0.2, 5.0, 9)
    errors = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (f >= lo) & (f < hi)
        errors.append(psd[m, axis].mean() / model[m].mean() - 1.0)
    errors = np.array(errors)
    print(f"Dryden axis {axis}: band errors {np.round(100 * errors, 1)} %")
    assert np.all(np.abs(errors) < 0.08), errors


def test_dryden_variances_equal_sigma_squared(long_record):
    x, _ = long_record
    # Across 4000 independent flights at one time the process is in its stationary
    # distribution (the filters start there): variance within 4 SE of σ².
    n = 4000
    turb = DrydenTurbulence(**PARAMS)
    turb.reset(n, np.random.default_rng(7), 0.01)
    for t in (0.0, 3.0):
        turb.at(t)
        uvw = turb.uvw_m_s
        for axis, sigma in enumerate((1.0, 0.8, 0.5)):
            ratio = uvw[:, axis].var() / sigma**2
            assert abs(ratio - 1) < 4 * math.sqrt(2 / (n - 1)), (t, axis, ratio)
    # Time averages of the long records: looser (correlated samples: ~64·327/(2T) independent
    # ones for T = 2 s), within 5 %.
    for axis, sigma in enumerate((1.0, 0.8, 0.5)):
        assert abs(x[..., axis].var() / sigma**2 - 1) < 0.05


def test_dryden_psd_integrates_to_sigma_squared():
    f = np.linspace(0.0, 2000.0, 2_000_001)
    for longitudinal in (True, False):
        s = dryden_psd_hz(f, 0.7, 15.0, 8.0, longitudinal)
        integral = np.sum((s[1:] + s[:-1]) / 2) * (f[1] - f[0])
        assert abs(integral / 0.49 - 1) < 2e-3


def test_first_order_lag_correlation_is_exact():
    """The u filter is exactly discretised: lag-1 correlation e^{−V·dt/L}, any dt."""
    n, dt = 4000, 0.3
    turb = DrydenTurbulence(**PARAMS)
    turb.reset(n, np.random.default_rng(8), dt)
    a = turb.at(0.0)[:, 0].copy()
    b = turb.at(dt)[:, 0].copy()
    rho = np.mean(a * b) / np.sqrt(np.mean(a * a) * np.mean(b * b))
    assert abs(rho - math.exp(-10.0 * dt / 20.0)) < 4 * (1 - rho**2) / math.sqrt(n)


def test_low_altitude_parameters_follow_mil_f_8785c():
    w20, h_m = 7.0, 50.0 * FT_M
    p = low_altitude_parameters(w20, h_m)
    h = 50.0
    assert p["sigma_w_m_s"] == pytest.approx(0.7)
    assert p["sigma_u_m_s"] == pytest.approx(0.7 / (0.177 + 0.000823 * h) ** 0.4)
    assert p["length_u_m"] == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * FT_M)
    assert p["length_w_m"] == pytest.approx(h * FT_M)
    # Below 10 ft the model is evaluated at 10 ft.
    assert low_altitude_parameters(w20, 1.0) == low_altitude_parameters(w20, 10 * FT_M)
    turb = DrydenTurbulence(wind_speed_6m_m_s=w20, altitude_m=h_m, direction_rad=0.3)
    assert turb.airspeed_m_s == w20 and turb.params == p


def test_turbulence_axes_follow_the_wind_direction():
    turb = DrydenTurbulence(**PARAMS, direction_rad=math.pi / 2)
    turb.reset(3, np.random.default_rng(9), 0.01)
    w = turb.at(0.5)
    uvw = turb.uvw_m_s
    np.testing.assert_allclose(w, np.stack([-uvw[:, 1], uvw[:, 0], uvw[:, 2]], -1), atol=1e-15)


def test_turbulence_is_held_between_samples_and_repeatable_at_one_time():
    turb = DrydenTurbulence(**PARAMS)
    turb.reset(2, np.random.default_rng(10), 0.01)
    a = turb.at(0.05).copy()
    np.testing.assert_array_equal(turb.at(0.0549), a)
    np.testing.assert_array_equal(turb.at(0.05), a)
    assert not np.array_equal(turb.at(0.06), a)
    with pytest.raises(ValueError):
        turb.at(0.01)


@pytest.mark.parametrize("shape", ["hold", "pulse"])
def test_gust_is_the_one_minus_cosine_formula(shape):
    start, vm, dm, v_air = 1.0, 3.0, 12.0, 4.0  # rise = 3 s
    d = np.array([1.0, 2.0, 0.5])
    gust = DiscreteGust(start_s=start, amplitude_m_s=vm, direction=d, length_m=dm,
                        airspeed_m_s=v_air, shape=shape)
    gust.reset(2, np.random.default_rng(0), 0.01)
    u = d / np.linalg.norm(d)
    for t in np.linspace(0.0, 10.0, 1001):
        x = v_air * (t - start)
        if x < 0:
            expected = 0.0
        elif x <= dm:
            expected = vm / 2 * (1 - math.cos(math.pi * x / dm))
        elif shape == "hold":
            expected = vm
        elif x <= 2 * dm:
            expected = vm / 2 * (1 - math.cos(math.pi * x / dm))
        else:
            expected = 0.0
        np.testing.assert_allclose(gust.velocity_m_s(t, np.zeros((2, 3))), np.tile(expected * u, (2, 1)),
                                   rtol=0, atol=1e-12)


def test_gust_parameters_per_flight():
    gust = DiscreteGust(start_s=[0.0, 1.0], amplitude_m_s=[2.0, -1.0], rise_s=0.5)
    gust.reset(2, np.random.default_rng(0), 0.01)
    np.testing.assert_allclose(gust.at(0.75)[:, 0], [2.0, 0.0])
    np.testing.assert_allclose(gust.at(1.25)[:, 0], [2.0, -0.5])


def test_constant_wind_and_the_sum():
    n, dt = 3, 0.01
    parts = [ConstantWind(velocity_m_s=(2.0, -1.0, 0.0)), DrydenTurbulence(**PARAMS),
             DiscreteGust(start_s=0.2, amplitude_m_s=1.5, rise_s=0.3, direction=(0, 1, 0)), NoWind()]
    field = WindField(parts)
    field.reset(n, np.random.default_rng(11), dt)
    # The same parts reset by hand with the generators the field gives them (slot i of every
    # flight's generator): the sum equals the parts' sum.
    flights = np.random.default_rng(11).spawn(n)
    kids = [g.spawn(len(parts)) for g in flights]
    alone = [ConstantWind(velocity_m_s=(2.0, -1.0, 0.0)), DrydenTurbulence(**PARAMS),
             DiscreteGust(start_s=0.2, amplitude_m_s=1.5, rise_s=0.3, direction=(0, 1, 0))]
    for i, p in enumerate(alone):
        p.reset_flights([kids[f][i] for f in range(n)], dt)
    pos = np.zeros((n, 3))
    for k in range(100):
        t = k * dt
        expected = sum(p.velocity_m_s(t, pos) for p in alone)
        np.testing.assert_array_equal(field.velocity_m_s(t, pos), expected)
    assert not field.calm and WindField([NoWind(), ConstantWind()]).calm


def _record(wind, rngs, steps=300, dt=0.01):
    wind.reset_flights(rngs, dt)
    pos = np.zeros((len(rngs), 3))
    return np.array([wind.velocity_m_s(k * dt, pos) for k in range(steps)])


def _field():
    return WindField([ConstantWind(velocity_m_s=(1.0, 0, 0)),
                      DrydenTurbulence(wind_speed_6m_m_s=5.0, altitude_m=3.0),
                      DiscreteGust(start_s=1.0, amplitude_m_s=2.0, rise_s=0.5)])


def test_same_seed_same_wind_different_seed_different():
    a = _record(_field(), np.random.default_rng(1).spawn(2))
    b = _record(_field(), np.random.default_rng(1).spawn(2))
    c = _record(_field(), np.random.default_rng(2).spawn(2))
    np.testing.assert_array_equal(a, b)
    assert not np.any(a == c)


def test_batch_equals_single_flights_with_the_spawned_generators():
    n = 5
    batch = _field()
    batch.reset(n, np.random.default_rng(3), 0.01)  # reset = reset_flights(rng.spawn(n))
    pos = np.zeros((n, 3))
    together = np.array([batch.velocity_m_s(k * 0.01, pos) for k in range(1500)])
    kids = np.random.default_rng(3).spawn(n)
    for i in range(n):
        single = _record(_field(), [kids[i]], steps=1500)
        np.testing.assert_array_equal(single[:, 0], together[:, i])
