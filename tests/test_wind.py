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

import os
import subprocess
import sys
from pathlib import Path

from quadadapt.disturbances.base import NoWind, Wind
from quadadapt.disturbances.wind import (
    FT_M,
    ConstantWind,
    DiscreteGust,
    DrydenTurbulence,
    WindBatch,
    WindField,
    dryden_psd_hz,
    low_altitude_parameters,
    wind_kernel,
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


# ---------------------------------------------------------------------------- the stage form
# Numbers saved from the numpy implementation these kernels replaced (main at 7483ae6), sampled
# at 1 kHz with the generators sim/plant_io hands the wind (child 1 of default_rng(seed)).
GUSTY_SAVED = {  # scenarios/gusty.yaml, seed 0: constant + Dryden + two pulse gusts
    0: [1.7247512288719986, -2.38152848924241, 0.28527118184639827],
    1: [1.7022884039010098, -2.355455608574695, 0.2558602577894823],
    1000: [0.8527044431299118, -2.6879035108909095, -0.6586205388710543],
    8250: [3.91464710337372, -0.8078399983948132, 0.3354227556434392],  # inside the first gust
    9999: [1.8789659460185189, -1.7090626690412263, 0.6774315935828008],
}
MIXED_SAVED = {  # _mixed() with seeds 5, 6, 7, 8 (the last flight in still air)
    0: [[1.5426153526434372, -0.2155912736576388, -0.4304288868271995],
        [0.3164012217964187, -0.5890573895834349, -0.45082490410741816], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]],
    2250: [[3.8192344863149716, 1.1246649200590015, 0.41734987876543184],
           [0.7955103916537617, 0.34742758320958733, 0.6005508809188661], [1.4999999999999998, 2.0, 0.0],
           [0.0, 0.0, 0.0]],
    3500: [[3.212577563202018, 0.8062097691510199, -1.016417251212332],
           [-0.19566385752749893, 0.6530254004363911, -0.7792480395934076], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]],
    9999: [[1.9442049493145965, 2.6071186963456867, 0.15187178761315362],
           [1.7310421550983879, -0.2932450946775056, 0.3527640573349893], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]],
}


def _mixed() -> list[WindField | None]:
    """Four flights with different winds: every part, one with two gusts, one calm."""
    a = WindField([ConstantWind(velocity_m_s=(0.5, -0.2, 0.1)),
                   DrydenTurbulence(wind_speed_6m_m_s=4.0, altitude_m=3.0, direction_rad=0.7),
                   DiscreteGust(start_s=1.0, amplitude_m_s=2.0, rise_s=0.4, direction=(1, 1, 0), shape="hold"),
                   DiscreteGust(start_s=3.0, amplitude_m_s=-1.5, rise_s=0.7, direction=(0, 0.3, 1), shape="pulse")])
    b = WindField([ConstantWind(velocity_m_s=(1.0, 0.0, 0.0)),
                   DrydenTurbulence(sigma_u_m_s=1.0, sigma_v_m_s=0.8, sigma_w_m_s=0.5, length_u_m=20.0,
                                    length_v_m=0.5, length_w_m=5.0, airspeed_m_s=10.0, direction_rad=-2.0)])
    c = WindField([ConstantWind(velocity_m_s=(0.0, 2.0, 0.0)),
                   DiscreteGust(start_s=2.0, amplitude_m_s=3.0, rise_s=0.5, shape="pulse")])
    return [a, b, c, None]


def _wind_generators(seeds):
    return [np.random.default_rng(s).spawn(2)[1] for s in seeds]  # plant_io: children [sensors, wind]


def _batch_record(fields, seeds, steps, dt=0.001):
    batch = WindBatch(fields)
    batch.reset_flights(_wind_generators(seeds), dt)
    return np.array([batch.velocity_m_s(k * dt) for k in range(steps)])


def test_wind_batch_keeps_the_numbers_of_the_numpy_implementation():
    from quadadapt.config import load_scenario
    from quadadapt.sim.plant_io import build_wind

    gusty = load_scenario(Path(__file__).resolve().parent.parent / "scenarios" / "gusty.yaml")
    rec = _batch_record([build_wind(gusty)], [gusty.seed], 10000, gusty.control_dt_s)
    for k, v in GUSTY_SAVED.items():
        np.testing.assert_array_equal(rec[k, 0], v)
    rec = _batch_record(_mixed(), [5, 6, 7, 8], 10000)
    for k, v in MIXED_SAVED.items():
        np.testing.assert_array_equal(rec[k], v)


def test_wind_batch_equals_each_field_alone():
    """Packing N different winds into one call (padding, Dryden rows, per-flight streams) gives
    every flight what its own field gives it."""
    dt, steps = 0.01, 600
    together = _batch_record(_mixed(), [5, 6, 7, 8], steps, dt)
    for i, (field, g) in enumerate(zip(_mixed(), _wind_generators([5, 6, 7, 8]))):
        field = field if field is not None else WindField([ConstantWind()])
        alone = _record(field, [g], steps, dt)
        np.testing.assert_array_equal(alone[:, 0], together[:, i])


def test_the_kernel_as_the_driver_calls_it():
    """ensure() then wind_kernel(t, *kernel_args(), out) is velocity_m_s; a jump over three
    blocks of the stream lands where stepping every period lands."""
    dt = 0.001
    driven, stepped, jumped = (WindBatch(_mixed()) for _ in range(3))
    for b in (driven, stepped, jumped):
        b.reset_flights(_wind_generators([5, 6, 7, 8]), dt)
    assert driven.compilable and len(driven.streams()) == 1
    out = np.empty((4, 3))
    for k in range(2600):
        for s in driven.streams():
            s.ensure()
        wind_kernel(k * dt, *driven.kernel_args(), out)
        np.testing.assert_array_equal(out, stepped.velocity_m_s(k * dt))
    np.testing.assert_array_equal(jumped.velocity_m_s(2599 * dt), out)
    with pytest.raises(ValueError, match="forwards only"):
        jumped.velocity_m_s(0.5)


def test_python_winds_still_join_a_batch():
    class Breeze(Wind):  # a user's wind the kernel does not know
        def reset(self, n, rng, dt_s):
            self.n = n

        def velocity_m_s(self, t_s, pos_m):
            return np.full((self.n, 3), t_s)

    batch = WindBatch([WindField([ConstantWind(velocity_m_s=(1.0, 0, 0)), Breeze()]), None])
    batch.reset_flights(_wind_generators([1, 2]), 0.01)
    assert not batch.compilable
    np.testing.assert_array_equal(batch.velocity_m_s(0.5), [[1.5, 0.5, 0.5], [0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="needs as many generators"):
        batch.reset_flights(_wind_generators([1]), 0.01)


_REFERENCE = """
import sys, numpy as np
sys.path.insert(0, {tests!r})
from test_wind import _batch_record, _mixed
np.save({out!r}, _batch_record(_mixed(), [5, 6, 7, 8], 1200))
"""


def test_the_interpreted_kernels_give_the_same_numbers(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same functions as plain Python: bit for bit the same wind."""
    out = tmp_path / "interpreted.npy"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    code = _REFERENCE.format(tests=str(Path(__file__).resolve().parent), out=str(out))
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300)
    np.testing.assert_array_equal(np.load(out), _batch_record(_mixed(), [5, 6, 7, 8], 1200))


def test_an_empty_gust_entry_is_an_error_not_a_gust_of_defaults():
    """``gusts: [null]`` (found by the schema fuzz): one line naming the entry, not a silent
    zero-amplitude gust."""
    import pytest

    from quadadapt.config.schema import parse_scenario
    from quadadapt.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"wind\.gusts: entry 1 is empty"):
        parse_scenario({"wind": {"gusts": [{"amplitude_m_s": 1.0}, None]}})
