"""Whatever a flight would reject, ``validate`` rejects first: estimator names and roles, events
against the vehicle they act on, estimator settings against the flight, the excitation design's
feasibility and cost, the log's size; and ``validate`` of a sweep in bounded time and memory."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from quadadapt.cli import main
from quadadapt.config import build
from quadadapt.config.schema import MAX_LOG_BYTES, parse_scenario, to_plain
from quadadapt.errors import QuadadaptError, ScenarioError
from quadadapt.estimators.paper import PaperLaw
from quadadapt.estimators.rls import RLSEstimator
from quadadapt.results.run_folder import run_scenario

ROOT = Path(__file__).resolve().parent.parent
IDENTIFY = yaml.safe_load((ROOT / "scenarios" / "identify.yaml").read_text())


def _short(**changes) -> dict:
    """identify (Lissajous, limited rotors), 0.3 s, no expectations, no recording."""
    raw = {k: v for k, v in IDENTIFY.items() if k != "expect"}
    raw["simulation"] = {**raw["simulation"], "duration_s": 0.3}
    raw["logging"] = {"rate_hz": 100, "rerun": False}
    raw.update(changes)
    return raw


def _refused(raw: dict, fragment: str, tmp_path: Path, capsys) -> None:
    """validate and run both refuse in one line, exit 2, before flying (no run folder)."""
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "out")]):
        assert main(command) == 2, command
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and err.startswith("error: ") and fragment in err, err
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------- names and roles
@pytest.mark.parametrize("shadow", [{"type": "paper"}, {"type": "rls", "name": "paper"}, {"type": "paper", "name": "paper"}])
def test_a_shadow_may_not_take_the_control_roles_name(shadow, tmp_path, capsys):
    _refused(_short(estimators=[shadow]), "estimators[0].name: 'paper' is the control role's name", tmp_path, capsys)


def test_fixed_nominal_keeps_the_controllers_estimates_frozen_beside_a_paper_shadow(tmp_path):
    """The bug: a shadow {type: paper} named paper became the control role, so the "frozen"
    estimates of the fixed-nominal baseline moved."""
    shadow = {"type": "paper", "name": "paper-shadow", "gamma1": 30.0, "gamma2": 0.1}
    scenario = parse_scenario(_short(estimators=[shadow], controller={**IDENTIFY["controller"], "variant": "fixed-nominal"}))
    summary = run_scenario(scenario, tmp_path / "run")
    assert summary["control_estimator"] == "paper"
    assert summary["inertia_final_estimate_kg_m2"] == summary["inertia_initial_estimate_kg_m2"]
    assert summary["estimators"]["paper"]["role"] == "control"
    moved = np.array(summary["estimators"]["paper-shadow"]["final_kg_m2"]) - np.array(summary["inertia_initial_estimate_kg_m2"])
    assert np.max(np.abs(moved)) > 1e-6, "the shadow adapts (so the frozen control role is a real test)"


def test_the_summarys_control_estimator_is_the_one_that_steers(tmp_path):
    scenario = parse_scenario(_short(estimators=[{"type": "rls", "name": "ls"}, {"type": "paper", "name": "gradient"}],
                                     controller={**IDENTIFY["controller"], "estimator": "ls"}))
    control, shadows = build.estimators([scenario], [build.build_vehicle(scenario).truth])
    assert isinstance(control, RLSEstimator) and control.name == "ls"
    assert [s.name for s in shadows] == ["gradient"] and isinstance(shadows[0], PaperLaw)
    summary = run_scenario(scenario, tmp_path / "run")
    assert summary["control_estimator"] == "ls" and summary["estimators"]["ls"]["role"] == "control"
    assert summary["inertia_final_estimate_kg_m2"] == summary["estimators"]["ls"]["final_kg_m2"]


def test_build_picks_the_control_role_by_the_rule_not_by_a_name():
    """Even a record that slipped past the schema with a shadow named like the control role
    flies the controller section's law (frozen under fixed-nominal), the shadow stays a shadow."""
    scenario = parse_scenario(_short(estimators=[{"type": "paper", "name": "x"}],
                                     controller={**IDENTIFY["controller"], "variant": "fixed-nominal"}))
    object.__setattr__(scenario.estimators[0], "name", "paper")  # around the validation, on purpose
    control, shadows = build.estimators([scenario], [build.build_vehicle(scenario).truth])
    assert isinstance(control, PaperLaw) and control.params.adapt is False
    assert len(shadows) == 1 and shadows[0].params.adapt is True


# ---------------------------------------------------------------------------- events against the vehicle
PAYLOAD = {"type": "payload", "t_s": 0.1, "action": "drop", "mass_kg": 0.1}


@pytest.mark.parametrize("events,fragment", [
    ([{**PAYLOAD, "action": "drop", "mass_kg": 0.6}], "events[0].mass_kg: dropping 0.6 kg at t = 0.1 s from a vehicle of 0.52 kg"),
    ([{**PAYLOAD, "action": "drop", "mass_kg": 0.5195}], "(at least 0.001 kg must remain)"),
    ([{"type": "inertia_step", "t_s": 0.1, "inertia_scale": [1.0, 1.0, 5.0]}],
     "events[0].inertia_scale: the inertia step at t = 0.1 s leaves no rigid body: breaks the triangle inequality"),
    ([{**PAYLOAD, "action": "attach", "inertia_kg_m2": [0.0, 0.0, 0.01]}], "events[0].inertia_kg_m2: breaks the triangle inequality"),
    # attached at an offset, dropped at the opposite one: the removed inertia exceeds what was added
    ([{**PAYLOAD, "action": "attach", "com_m": [0.3, 0.0, 0.0]}, {**PAYLOAD, "t_s": 0.2, "action": "drop", "com_m": [-0.3, 0.0, 0.0]}],
     "events[1]: the payload drop at t = 0.2 s leaves no rigid body"),
    ([{**PAYLOAD, "action": "attach", "mass_kg": 1000.0}, {**PAYLOAD, "t_s": 0.2, "action": "attach", "mass_kg": 1.0}],
     "above the 1000 kg a vehicle may have"),
    ([{"type": "rotor_loss", "t_s": 0.1, "rotor": "rotor5", "fraction": 0.2}], "events[0].rotor: must be one of"),
    ([{"type": "rotor_loss", "t_s": 0.1, "rotor": "rotor1", "fraction": 1.5}], "events[0].fraction: must be <= 1"),
    ([{"type": "rotor_loss", "t_s": 0.3, "rotor": "rotor1", "fraction": 0.2}], "events[0].t_s: 0.3 s is not inside the flight"),
    ([{"type": "payload", "t_s": 0.1}], "events[0].action: missing: a payload event states its t_s, action, mass_kg (none is assumed)"),
    ([{"type": "rotor_loss", "t_s": 0.1, "rotor": "rotor1"}], "events[0].fraction: missing"),
    ([{"type": "inertia_step", "inertia_scale": [1, 1, 1.2]}], "events[0].t_s: missing"),
])
def test_events_that_leave_no_flyable_vehicle_are_refused_before_flying(events, fragment, tmp_path, capsys):
    _refused(_short(events=events), fragment, tmp_path, capsys)


def test_events_within_the_vehicles_means_fly(tmp_path):
    events = [{**PAYLOAD, "action": "attach", "com_m": [0.1, 0.0, 0.0], "inertia_kg_m2": [1e-4, 1e-4, 1e-4]},
              {**PAYLOAD, "t_s": 0.2, "action": "drop", "com_m": [0.1, 0.0, 0.0], "inertia_kg_m2": [1e-4, 1e-4, 1e-4]},
              {"type": "inertia_step", "t_s": 0.25, "inertia_scale": [1.0, 1.0, 1.5]}]
    summary = run_scenario(parse_scenario(_short(events=events)), tmp_path / "run")
    assert summary["status"] == "ok" and len(summary["events"]) == 3


VEHICLE = {"vehicle": {"nominal": {"mass_kg": 0.1, "inertia_kg_m2": [1e-4, 1e-4, 1.8e-4]}}}


@st.composite
def _payload_moments(draw):
    """Mostly a rigid body's moments (the third between |a - b| and a + b), sometimes any three."""
    a, b = draw(st.floats(0.0, 3e-4)), draw(st.floats(0.0, 3e-4))
    if draw(st.integers(0, 4)) == 0:
        return [a, b, draw(st.floats(0.0, 6e-4))]
    return [a, b, draw(st.floats(abs(a - b), a + b))]


@st.composite
def _events(draw):
    events, t = [], 0.0
    for _ in range(draw(st.integers(1, 3))):
        t = draw(st.floats(t, 0.099, allow_nan=False))
        kind = draw(st.sampled_from(["payload", "inertia_step", "rotor_loss"]))
        if kind == "payload":
            events.append({"type": "payload", "t_s": t, "action": draw(st.sampled_from(["attach", "drop"])),
                           "mass_kg": draw(st.floats(1e-4, 0.3)),
                           "inertia_kg_m2": draw(_payload_moments()),
                           "com_m": draw(st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3))})
        elif kind == "inertia_step":
            events.append({"type": "inertia_step", "t_s": t,
                           "inertia_scale": draw(st.lists(st.floats(0.3, 3.0), min_size=3, max_size=3))})
        else:
            events.append({"type": "rotor_loss", "t_s": t, "rotor": draw(st.sampled_from(["rotor1", "rotor2", "rotor3", "rotor4"])),
                           "fraction": draw(st.floats(0.0, 1.0))})
    return events


@settings(max_examples=40, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(events=_events())
def test_generated_events_are_refused_in_one_line_or_fly_without_a_traceback(events, tmp_path_factory):
    raw = {"seed": 0, **VEHICLE, "simulation": {"duration_s": 0.1, "timestep_s": 0.0005}, "logging": {"rate_hz": 100, "rerun": False},
           "events": events}
    try:
        scenario = parse_scenario(raw, "fuzz")
    except ScenarioError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("fuzz: events[")
        return
    summary = run_scenario(scenario, tmp_path_factory.mktemp("ev") / "run")  # any exception fails the test
    assert summary["status"] in ("ok", "diverged", "expectations-failed")


# ---------------------------------------------------------------------------- estimators against the flight
@pytest.mark.parametrize("shadow,fragment", [
    ({"type": "rls", "reset_min_eig": 100.0, "cov_eig_max": 0.001}, "estimators[0].reset_min_eig: the reset floor 100 is not below the eigenvalue ceiling"),
    ({"type": "rls", "reset_min_eig": 0.5, "cov_trace_max": 1.0}, "is not below cov_trace_max / 3 parameters"),
    ({"type": "rls", "reset_min_eig": 0.5, "cov_trace_max": 3.0, "bias": True}, "is not below cov_trace_max / 6 parameters"),
    ({"type": "rls", "reset_min_eig": 2.0}, "estimators[0].reset_min_eig: 2 is not below 1"),
    ({"type": "rls", "forgetting_time_s": 0.0001, "cov_eig_max": 1.0e12}, "estimators[0].forgetting_time_s: 0.0001 s is shorter than one regression point"),
    ({"type": "rls", "form": "filter", "forgetting_time_s": 0.0001}, "shorter than one regression point (0.001 s, the control period)"),
    ({"type": "iv", "form": "filter"}, "estimators[0].form: the IV estimator needs form 'window'"),
    ({"type": "iv", "window_s": 0.0001}, "estimators[0].window_s: the IV estimator needs windows of at least two control periods"),
])
def test_estimator_settings_a_flight_would_reject_are_refused(shadow, fragment, tmp_path, capsys):
    _refused(_short(estimators=[shadow]), fragment, tmp_path, capsys)


def test_forgetting_without_a_covariance_limit_is_refused_where_p_would_overflow():
    with pytest.raises(ScenarioError, match=r"estimators\[0\].forgetting_time_s: without cov_trace_max or cov_eig_max"):
        parse_scenario(_short(estimators=[{"type": "rls", "forgetting_time_s": 1.0}], simulation={"duration_s": 1000.0}))
    parse_scenario(_short(estimators=[{"type": "rls", "forgetting_time_s": 1.0, "cov_trace_max": 10.0}],
                          simulation={"duration_s": 1000.0}, logging={"rate_hz": 10, "rerun": False}))


def test_sane_covariance_limits_fly(tmp_path):
    shadow = {"type": "rls", "forgetting_time_s": 1.0, "cov_trace_max": 2.0, "cov_eig_max": 0.5, "reset_min_eig": 1e-6}
    summary = run_scenario(parse_scenario(_short(estimators=[shadow])), tmp_path / "run")
    assert summary["status"] == "ok"


# ---------------------------------------------------------------------------- excitation
def test_an_infeasible_excitation_is_refused_by_validate(tmp_path, capsys):
    raw = _short(trajectory={"type": "excitation", "max_tilt_deg": 0.5})
    _refused(raw, "trajectory: none of the 400 excitation candidates fits the tilt limit (0.5 deg)", tmp_path, capsys)


def test_the_excitation_search_is_bounded(tmp_path, capsys):
    raw = _short(trajectory={"type": "excitation", "horizon_s": 600, "candidates": 100_000})
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    start = time.perf_counter()
    assert main(["validate", str(path)]) == 2
    assert time.perf_counter() - start < 10
    assert "trajectory.candidates: 100,000 candidates on 120,001 time samples" in capsys.readouterr().err


# ---------------------------------------------------------------------------- the log's size
def test_a_log_beyond_the_bound_is_refused_with_its_size(tmp_path, capsys):
    raw = _short(simulation={**IDENTIFY["simulation"], "duration_s": 100.0, "timestep_s": 1e-4, "control_rate_hz": 10000},
                 logging={"rate_hz": 10000, "rerun": False})
    _refused(raw, "logging.rate_hz: the log would hold 1,000,000 samples x 66 columns = 528 MB", tmp_path, capsys)


def test_every_shipped_scenario_logs_far_inside_the_bound():
    from quadadapt.assets import shipped_scenarios
    from quadadapt.config import load_scenario

    for name, path in shipped_scenarios().items():
        s = load_scenario(path)
        assert s.log_samples * s.log_columns() * 8 < MAX_LOG_BYTES / 20, name


def test_the_log_columns_are_the_recorders(tmp_path):
    """The size the bound is computed from is the log a flight writes (realism included)."""
    raw = _short(sensors={"type": "realistic"}, wind={"constant_m_s": [1.0, 0.0, 0.0]}, actuation={"delay_periods": 2},
                 estimators=[{"type": "rls", "name": "a"}, {"type": "drem", "name": "b"}],
                 events=[{"type": "rotor_loss", "t_s": 0.1, "rotor": "rotor1", "fraction": 0.2}])
    scenario = parse_scenario(raw)
    run_scenario(scenario, tmp_path / "run")
    with np.load(tmp_path / "run" / "flight.npz") as log:
        columns = sum(int(np.prod(log[k].shape[1:])) for k in log.files if log[k].ndim >= 1 and len(log[k]) == scenario.log_samples)
    assert scenario.log_columns() == columns


# ---------------------------------------------------------------------------- validate of a sweep
def _full_check(path: Path) -> str:
    """What ``sweep`` checks before flying, the old way: every flight expanded and kept."""
    from quadadapt.campaign.sweep import Sweep

    try:
        sweep = Sweep(path)
        sweep.check_batchable()
    except QuadadaptError as exc:
        return f"error: {exc}"
    return f"ok: {sweep.name} {len(sweep.flights)}"


def _lazy_check(path: Path) -> str:
    from quadadapt.config.sweepfile import validate_sweep

    try:
        name, flights = validate_sweep(path)
    except QuadadaptError as exc:
        return f"error: {exc}"
    return f"ok: {name} {flights}"


B = f"base: {ROOT / 'scenarios' / 'identify.yaml'}\n"
SWEEPS = {
    "grid_and_draws": B + "grid: {controller.alpha: [50.0, 80.0]}\nrandom: {count: 5, seed: 4, vary: "
                          "{vehicle.perturbation.inertia_scale: {uniform: {low: [1, 1, 0.7], high: [1.5, 1.5, 1.0]}}}}\n",
    "a_flight_fails": B + "random: {count: 40, seed: 1, vary: {controller.alpha: {uniform: {low: 10, high: 5000}}}}\n",
    "late_flight_fails_before_an_early_batch_error": B + "chunk_size: 2\ngrid: {simulation.duration_s: [1.0, 2.0], "
                                                         "controller.alpha: [50.0, 80.0, -1.0]}\n",
    "batch_error_in_a_later_chunk": B + "chunk_size: 2\ngrid: {rotors.tau_m_s: [0.02, 0.02, 0.01, 0.02]}\n",
    "products_after_a_difference": B + "chunk_size: 3\ngrid: {vehicle.perturbation.com_offset_m: [[0, 0, 0], [0.01, 0, 0]], "
                                       "simulation.integrator: [rk4, euler]}\n",
    "base_fixed_by_the_grid": "base: broken.yaml\ngrid: {controller.alpha: [50.0]}\n",
    "none_section": "base: empty-rotors.yaml\ngrid: {rotors.tau_m_s: [0.01]}\n",
    "used_by_key_presence": B + "grid: {trajectory.type: [lissajous, hover]}\n",
    "whole_section": B + "grid: {vehicle.perturbation: [{inertia_scale: 1.2}, {mass_scale: 0.5}]}\n",
    "unknown_key": B + "grid: {controller.alpah: [1.0]}\n",
    "events_per_flight": B + "grid: {events: [[], [{type: rotor_loss, t_s: 1.0, rotor: rotor1, fraction: 0.2}], [{type: payload, t_s: 1.0, action: drop, mass_kg: 5.0}]]}\n",
    "chunk_log": B + "overrides: {simulation: {duration_s: 30}, logging: {rate_hz: 1000}}\nchunk_size: 100000\n"
                     "random: {count: 1000, vary: {seed: {integers: {low: 0, high: 10}}}}\n",
}


@pytest.mark.parametrize("case", sorted(SWEEPS))
def test_validate_of_a_sweep_gives_what_the_full_expansion_gives(case, tmp_path):
    (tmp_path / "broken.yaml").write_text(yaml.safe_dump({**IDENTIFY, "controller": {**IDENTIFY["controller"], "alpha": -1.0}}))
    (tmp_path / "empty-rotors.yaml").write_text("rotors:\n")
    path = tmp_path / "sweep.yaml"
    path.write_text(SWEEPS[case])
    assert _lazy_check(path) == _full_check(path)


def test_a_chunk_whose_log_exceeds_the_bound_is_refused(tmp_path):
    path = tmp_path / "sweep.yaml"
    path.write_text(SWEEPS["chunk_log"])
    assert _lazy_check(path).startswith(f"error: {path}: chunk_size: a chunk of 1,000 flights would log")


def test_an_event_in_the_unflown_end_of_the_duration_is_refused(tmp_path, capsys):
    """0.3004 s at 1 kHz flies 300 periods (0.3 s): an event at 0.3002 s would never happen."""
    raw = _short(simulation={**IDENTIFY["simulation"], "duration_s": 0.3004}, events=[{"type": "rotor_loss", "t_s": 0.3002, "rotor": "rotor1", "fraction": 0.2}])
    _refused(raw, "events[0].t_s: 0.3002 s is after the last control period the flight flies", tmp_path, capsys)
    raw["events"][0]["t_s"] = 0.2999
    summary = run_scenario(parse_scenario(raw), tmp_path / "run")
    assert [e["type"] for e in summary["events"]] == ["rotor_loss"]
