"""The compiled path (quadadapt.sim.compiled: every stage's kernel in one compiled period
update, MuJoCo stepped from compiled code) against the Python path (the same kernels called one
stage at a time through the stage objects): the same numbers bit for bit on every configuration
the schema allows — the controller matrix, every integrator, realism on and off (sensors, delay,
wind, events), every estimator in both roles — for one flight and for a batch, divergence and
faults included; the fallback and its note; the interpreted driver (NUMBA_DISABLE_JIT)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadadapt.control.reference import Trajectory, YawProfile
from quadadapt.sim import compiled
from quadadapt.sim.batch import BatchFlight
from quadadapt.sim.compiled import driver as D
from quadadapt.sim.compiled import single
from quadadapt.sim.flight import Flight
from test_sim import CONFIGURATIONS, _scenario


def _kernels_or_skip() -> None:
    try:
        compiled.check_available()
    except compiled.Unavailable as exc:
        pytest.skip(f"compiled path unavailable: {exc}")
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("NUMBA_DISABLE_JIT: the kernels run interpreted")


def _config_scenario(cfg: dict, **extra):
    controller = {"law": cfg["law"], "variant": cfg["variant"], "projection": {"enabled": cfg["projection"]},
                  "tilt_limit_deg": cfg["tilt"], **extra.pop("controller", {})}
    return _scenario(rotors={"mode": cfg["rotors"]}, controller=controller,
                     simulation={"duration_s": 0.3, **extra.pop("simulation", {})},
                     initial_state={"random_body_rates_rad_s": 0.3}, **extra)


def _same(a, b) -> None:
    """Bit for bit: the log, the estimates, the counts, the outcome, the stats, every estimator."""
    assert a.log.keys() == b.log.keys()
    for key in a.log:
        np.testing.assert_array_equal(b.log[key], a.log[key], err_msg=key)
    np.testing.assert_array_equal(b.w2_final_kg_m2, a.w2_final_kg_m2)
    np.testing.assert_array_equal(b.w1_final, a.w1_final)
    assert a.control_updates == b.control_updates and a.physics_steps == b.physics_steps
    assert a.diverged_reason == b.diverged_reason and a.diverged_at_s == b.diverged_at_s
    assert a.stats == b.stats
    assert a.estimators.keys() == b.estimators.keys()
    for name, ea in a.estimators.items():
        eb = b.estimators[name]
        assert ea.get("failed") == eb.get("failed"), name
        for key in ("inertia_kg_m2", "ci95_kg_m2", "products_kg_m2", "torque_bias_nm"):
            if ea[key] is None:
                assert eb[key] is None, (name, key)
            else:
                np.testing.assert_array_equal(eb[key], ea[key], err_msg=f"{name}.{key}")
    assert [e["t_s"] for e in a.events] == [e["t_s"] for e in b.events]


def _both(scenario):
    python = Flight(scenario, path="python")
    a = python.run()
    fast = Flight(scenario, path="compiled")
    b = fast.run()
    assert python.path == "python" and fast.path == "compiled"  # the test pins which path each side flies
    return a, b


@pytest.mark.parametrize("cfg", CONFIGURATIONS, ids=lambda c: "-".join(str(v) for v in c.values()))
def test_compiled_flight_gives_the_python_numbers(cfg):
    _kernels_or_skip()
    _same(*_both(_config_scenario(cfg)))


@pytest.mark.parametrize("integrator", ["euler", "implicit", "implicitfast", "rk4"])
@pytest.mark.parametrize("rotors", [{"mode": "ideal"}, {"mode": "limited", "tau_m_s": 0.0}, {"mode": "limited", "tau_m_s": 0.02}],
                         ids=["ideal", "limited-no-lag", "limited-lag"])
def test_several_physics_steps_per_period_with_every_integrator(integrator, rotors):
    """The compiled loop steps MuJoCo ``steps_per_control`` times per period and checks the clock
    against the one the reference was sampled at (time += h per step) at every period."""
    _kernels_or_skip()
    scenario = _scenario(rotors=rotors,
                         simulation={"integrator": integrator, "duration_s": 0.25, "timestep_s": 2.5e-4},
                         logging={"rate_hz": 200})
    _same(*_both(scenario))


ZOO = [{"type": "rls"}, {"type": "iv", "window_s": 0.02}, {"type": "recommended", "window_s": 0.02}, {"type": "drem"},
       {"type": "concurrent"},
       {"type": "composite"}, {"type": "rls", "name": "rlsf", "form": "filter", "forgetting_time_s": 1.0,
                               "cov_trace_max": 50.0, "products": True, "bias": True},
       {"type": "paper", "name": "paper_robust", "robust": {"sigma_1_s": 0.05, "dead_zone_rad_s": 0.01}}]

REALISM = {
    "none": {},
    "sensors": {"sensors": {"type": "realistic"}},
    "sensors-noisy-attitude-delays": {"sensors": {"type": "realistic", "attitude": {"source": "noisy", "delay_steps": 2},
                                                  "gyro": {"delay_steps": 1}, "mocap": {"delay_steps": 3}}},
    "delay": {"actuation": {"delay_periods": 3}},
    "wind": {"wind": {"constant_m_s": [0.5, -0.2, 0.0], "dryden": {"wind_speed_6m_m_s": 2.0},
                      "gusts": [{"start_s": 0.05, "amplitude_m_s": 1.5, "direction": [1.0, 0.0, 0.0]}]}},
    "events": {"events": [{"type": "payload", "t_s": 0.0, "action": "attach", "mass_kg": 0.05,
                           "inertia_kg_m2": [0.0005, 0.0005, 0.0002], "com_m": [0.0, 0.0, -0.01]},
                          {"type": "inertia_step", "t_s": 0.1, "inertia_scale": [1.2, 1.1, 1.0]},
                          {"type": "rotor_loss", "t_s": 0.15, "rotor": "rotor2", "fraction": 0.1},
                          {"type": "payload", "t_s": 0.2, "action": "drop", "mass_kg": 0.05,
                           "inertia_kg_m2": [0.0005, 0.0005, 0.0002], "com_m": [0.0, 0.0, -0.01]}]},
    "all": {"sensors": {"type": "realistic"}, "actuation": {"delay_periods": 2},
            "wind": {"dryden": {"wind_speed_6m_m_s": 1.0}},
            "events": [{"type": "gyro_bias_step", "t_s": 0.12, "bias_rad_s": [0.01, 0.0, -0.02]}]},
}


@pytest.mark.parametrize("realism", list(REALISM), ids=list(REALISM))
@pytest.mark.parametrize("control", ["paper", "rls", "composite"])
def test_realism_and_the_zoo_in_both_roles_give_the_python_numbers(realism, control):
    """Every realism stage on and off, with the whole zoo in shadow and a zoo estimator (or the
    paper's law) in the control role: the compiled path flies it and gives the Python numbers."""
    _kernels_or_skip()
    raw = {"estimators": ZOO, "controller": {"estimator": control},
           "rotors": {"mode": "limited", "tau_m_s": 0.02}, "simulation": {"duration_s": 0.3}, **REALISM[realism]}
    _same(*_both(_scenario(**raw)))


def _batches_same(scenarios: list) -> list:
    """Fly ``scenarios`` as one batch on both paths (the compiled one must take it) and require
    every flight's numbers equal; returns the compiled batch's results."""
    python = BatchFlight(scenarios, full_log=True, path="python").run()
    batch = BatchFlight(scenarios, full_log=True, path="compiled")
    fast = batch.run()
    assert batch.path == "compiled"
    for a, b in zip(python, fast):
        _same(a, b)
    return fast


@pytest.mark.parametrize("cfg", CONFIGURATIONS[::4], ids=lambda c: "-".join(str(v) for v in c.values()))
def test_compiled_batch_gives_the_python_batch_and_the_single_flight_numbers(cfg):
    """Two different flights (gains, seeds) in one mujoco.batch: compiled = Python batch = each
    flight alone, bit for bit."""
    _kernels_or_skip()
    scenarios = [_config_scenario(cfg), _config_scenario(cfg, seed=5, controller={"alpha": 25.0})]
    fast = _batches_same(scenarios)
    _same(Flight(scenarios[0], path="python").run(), fast[0])


@pytest.mark.parametrize("realism", ["sensors", "wind", "events", "all"])
def test_a_realistic_batch_with_the_zoo_gives_the_python_numbers(realism):
    _kernels_or_skip()
    raw = {"estimators": ZOO[:6], "rotors": {"mode": "limited", "tau_m_s": 0.02}, "simulation": {"duration_s": 0.25},
           **REALISM[realism]}
    _batches_same([_scenario(**raw), _scenario(**{**raw, "seed": 3, "controller": {"alpha": 25.0}})])


def test_divergence_is_found_at_the_same_period_on_both_paths():
    """A flight that runs away: the compiled pre-check stops the block after the period, Python
    applies the exact test, so reason, time and log end where the Python loop's do; in a batch
    the other flight flies on."""
    _kernels_or_skip()
    runaway = _scenario(rotors={"mode": "limited"}, simulation={"duration_s": 1.5, "max_position_error_m": 0.3},
                        trajectory={"amplitude_m": [2.0, 0.0, 0.0], "frequency_hz": [1.0, 0.0, 0.0]})
    python, fast = _both(runaway)
    assert python.diverged_reason is not None and "position error" in python.diverged_reason
    assert 0.1 < python.diverged_at_s < 1.4
    _same(python, fast)
    calm = _scenario(rotors={"mode": "limited"}, simulation={"duration_s": 1.5, "max_position_error_m": 0.3})
    batch_py = BatchFlight([runaway, calm], path="python").run()
    batch_c = BatchFlight([runaway, calm], path="compiled").run()
    assert batch_c[0].diverged_reason == python.diverged_reason and batch_c[0].diverged_at_s == python.diverged_at_s
    assert batch_c[1].diverged_reason is None and batch_c[1].control_updates == 1500
    for a, b in zip(batch_py, batch_c):
        _same(a, b)


def test_a_false_alarm_of_the_pre_check_resumes(monkeypatch):
    """A pre-check margin that flags every period: every block ends after one period, the exact
    test says no, the flight resumes, and the numbers are the Python ones."""
    _kernels_or_skip()
    scenario = _scenario(simulation={"duration_s": 0.1, "max_tilt_deg": 180.0})
    original = single.build_plan

    def flag_everything(flight):
        plan = original(flight)
        plan.lim[D.L_COS_TILT] = 2.0
        return plan

    monkeypatch.setattr(single, "build_plan", flag_everything)
    _same(*_both(scenario))


def test_a_false_alarm_of_the_batch_pre_check_resumes(monkeypatch):
    """The batch's compiled pre-check (driver.suspects_batch) flagging every flight every period:
    the exact test (sim/monitor.py) says no each time, and the batch gives the Python batch's
    numbers; a runaway flight beside them still ends where it does alone."""
    _kernels_or_skip()
    from quadadapt.sim.compiled import many

    sim = {"duration_s": 1.0, "max_tilt_deg": 180.0, "max_position_error_m": 0.3}
    calm = _scenario(rotors={"mode": "limited"}, simulation=sim)
    runaway = _scenario(rotors={"mode": "limited"}, simulation=sim,
                        trajectory={"amplitude_m": [2.0, 0.0, 0.0], "frequency_hz": [1.0, 0.0, 0.0]})
    original = many.build

    def flag_everything(*args):
        plan = original(*args)
        plan.lim[D.L_COS_TILT] = 2.0
        return plan

    monkeypatch.setattr(many, "build", flag_everything)
    batch_c = _batches_same([calm, runaway])
    assert batch_c[0].diverged_reason is None and batch_c[1].diverged_reason is not None


def test_a_shadow_that_turns_non_finite_fails_the_same_way_on_both_paths():
    """A composite shadow with a huge gain blows up: failed at the same update, with the same
    one-line reason, on both paths; the flight flies on."""
    _kernels_or_skip()
    raw = {"estimators": [{"type": "composite", "name": "wild", "gamma2": 1e6, "pe_rate_1_s": 1e6}],
           "simulation": {"duration_s": 0.3}}
    a, b = _both(_scenario(**raw))
    _same(a, b)


def test_unsupported_configuration_falls_back_with_one_note(capsys, tmp_path):
    """A user's estimator is not a stage-form one: ``auto`` flies Python and says why once;
    ``compiled`` refuses with the same reason."""
    _kernels_or_skip()
    module = tmp_path / "mine.py"
    module.write_text("from quadadapt.estimators.zoo import ZOO\n"
                      "class Mine(ZOO['rls']):\n    def update(self, sig, dt_s):\n        super().update(sig, dt_s)\n")
    raw = {"estimators": [{"type": "custom", "name": "mine", "class_path": f"{module}:Mine"}],
           "simulation": {"duration_s": 0.05}}
    compiled._NOTED.clear()
    flight = Flight(_scenario(**raw))
    flight.run()
    assert flight.path == "python"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("note: Python control path (unsupported configuration: a shadow-role")
    with pytest.raises(compiled.Unavailable, match="shadow-role estimator"):
        Flight(_scenario(**raw), path="compiled").run()


def test_the_environment_variable_forces_a_path(monkeypatch):
    _kernels_or_skip()
    monkeypatch.setenv(compiled.ENV, "python")
    flight = Flight(_scenario(simulation={"duration_s": 0.02}))
    flight.run()
    assert flight.path == "python"
    monkeypatch.setenv(compiled.ENV, "compiled")
    flight = Flight(_scenario(simulation={"duration_s": 0.02}))
    flight.run()
    assert flight.path == "compiled"
    monkeypatch.setenv(compiled.ENV, "fast")
    with pytest.raises(ValueError, match="QUADADAPT_PATH"):
        Flight(_scenario(simulation={"duration_s": 0.02})).run()


_INTERPRETED = r"""
import json, sys, numpy as np
sys.path.insert(0, sys.argv[1])
from test_sim import _scenario
from test_compiled import REALISM, ZOO
from quadadapt.sim.flight import Flight
# 0.15 s: past the gyro-bias event at 0.12 s; RLS steers, through the trust gate (held, then open).
s = _scenario(estimators=ZOO[:3], simulation={"duration_s": 0.15}, rotors={"mode": "limited", "tau_m_s": 0.02},
              controller={"estimator": "rls"}, **REALISM["all"])
f = Flight(s, path=sys.argv[2])
r = f.run()
print(json.dumps({"path": f.path, "log": {k: v.tolist() for k, v in r.log.items()},
                  "gate": r.estimators["rls"].get("trust_gate")}))
"""


@pytest.mark.slow
def test_the_interpreted_driver_gives_the_compiled_numbers(tmp_path):
    """NUMBA_DISABLE_JIT=1: the same driver and kernels run as plain Python (the reference to
    read and debug) and give the compiled numbers bit for bit."""
    _kernels_or_skip()
    tests = str(Path(__file__).resolve().parent)
    out = {}
    for jit in ("0", "1"):
        env = {**os.environ, "NUMBA_DISABLE_JIT": jit}
        run = subprocess.run([sys.executable, "-c", _INTERPRETED, tests, "compiled"], env=env, capture_output=True,
                             text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-2000:]
        out[jit] = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["0"]["path"] == out["1"]["path"] == "compiled"
    assert out["0"]["log"] == out["1"]["log"]
    assert out["0"]["gate"] == out["1"]["gate"] and out["0"]["gate"]["held_updates"] > 0


@pytest.mark.parametrize("trajectory", [
    Trajectory("hover"),
    Trajectory("circle", radius_m=1.3, period_s=4.0, yaw=YawProfile("sine", 0.1, 1.0, 4.0)),
    Trajectory("helix", climb_rate_m_s=0.3, yaw=YawProfile("rate", 0.2, rate_rad_s=0.7)),
    Trajectory("lissajous", amplitude_m=(1.0, 0.6, 0.2), frequency_hz=(0.2, 0.4, 0.3), phase_rad=(0.1, 0.0, 0.3)),
    Trajectory("figure8", amplitude_m=(1.0, 0.6, 0.2), period_s=7.0),
], ids=lambda t: t.type)
def test_reference_rows_are_the_samples_bit_for_bit(trajectory):
    times, t = [], 0.0
    for _ in range(3000):
        times.append(t)
        t = t + 3.7e-4
    rows = trajectory.sample_rows(np.array(times))
    for row, t in zip(rows, times):
        ref = trajectory(t)
        assert row.tolist() == [t, *ref.pos_m.tolist(), *ref.vel_m_s.tolist(), *ref.acc_m_s2.tolist(), ref.yaw_rad]
    assert math.isfinite(rows.sum())


def test_the_engine_step_from_compiled_code_is_mj_step():
    """mj_step through its address (sim/compiled/engine.py) = mujoco.mj_step, bit for bit."""
    _kernels_or_skip()
    import mujoco
    from quadadapt.sim.compiled.engine import mj_step_address, step_engine
    f1, f2 = Flight(_scenario()), Flight(_scenario())
    f1.data.ctrl[:] = f2.data.ctrl[:] = 1.3
    step_engine(mj_step_address(), f1.model._address, f1.data._address, 200)
    mujoco.mj_step(f2.model, f2.data, nstep=200)
    assert f1.data.time == f2.data.time
    np.testing.assert_array_equal(f1.data.qpos, f2.data.qpos)
    np.testing.assert_array_equal(f1.data.qvel, f2.data.qvel)
