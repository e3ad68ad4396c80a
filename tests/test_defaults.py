"""One declaration per default (issue 18): every scenario field that a stage also takes as a
parameter has the stage's default, read from the stage's own declaration (its constructor's
keywords, its parameter dataclass's fields, or what it builds when not told).

Two oracles per field, each of which fails on its own:
- the pairing: the schema's default equals the stage's declaration, read here with inspect
  (independently of config.fields.declared, which the schema uses);
- the pin: today's value, so that changing a stage's default (which changes every scenario that
  leaves the key out) fails here and is done on purpose, with the pin.

The known disagreements are marked ``xfail(strict=True)``, each naming its two declarations: the
schema's value is the one a scenario flies (config/build.py always passes it), and the stage's
owner aligns the stage; when that happens the strict xfail turns into a failure that says so.
"""

from __future__ import annotations

import dataclasses
import inspect
import math

import numpy as np
import pytest

from quadadapt.config import parse_scenario
from quadadapt.config import realism as R
from quadadapt.config import schema as S
from quadadapt.config.build import build_sensors, build_wind
from quadadapt.control.excitation import design_excitation
from quadadapt.control.reference import Trajectory, YawProfile
from quadadapt.disturbances.wind import ConstantWind, DiscreteGust, DrydenTurbulence, WindField
from quadadapt.estimators.paper import PaperLaw, PaperLawParams
from quadadapt.estimators.zoo import ZOO
from quadadapt.plant.vehicle import Perturbation, RotorParams, VehicleParams, build_model
from quadadapt.sensors.attitude import MahonyFilter, NoisyOrientation
from quadadapt.sensors.base import PlantTruth
from quadadapt.sensors.imu import Accelerometer, Gyro
from quadadapt.sensors.mocap import Mocap
from quadadapt.sensors.stage import RealisticSensors

NONE_DECLARED = "<no default>"  # the stage requires the parameter: the schema's is the only default
_DEG = math.pi / 180.0


def stage_default(stage: object, name: str) -> object:
    """What ``stage`` declares for ``name``: a dataclass field's default, or a keyword's default
    of the constructor (up the MRO while a constructor passes ``**kwargs`` on) or function."""
    if dataclasses.is_dataclass(stage):
        field = {f.name: f for f in dataclasses.fields(stage)}[name]
        if field.default is not dataclasses.MISSING:
            return field.default
        return field.default_factory() if field.default_factory is not dataclasses.MISSING else NONE_DECLARED
    for function in [k.__init__ for k in stage.__mro__ if "__init__" in vars(k)] if isinstance(stage, type) else [stage]:
        params = inspect.signature(function).parameters
        if name in params:
            default = params[name].default
            return NONE_DECLARED if default is inspect.Parameter.empty else default
        assert any(p.kind is p.VAR_KEYWORD for p in params.values()), f"{stage.__qualname__} takes no {name!r}"
    raise AssertionError(f"{stage!r} takes no {name!r}")


def schema_default(record: type, name: str) -> object:
    info = record.__pydantic_fields__[name]
    return info.default_factory() if info.default_factory is not None else info.default


def same(schema_value: object, stage_value: object) -> bool:
    """Equal as the flight uses them: a stage's one number for three axes is the schema's Vec3."""
    if isinstance(schema_value, tuple) and len(schema_value) == 3 and not isinstance(stage_value, (tuple, list)):
        stage_value = (stage_value,) * 3
    if isinstance(stage_value, list):
        stage_value = tuple(stage_value)
    if isinstance(stage_value, float) or type(stage_value).__module__ == "numpy":
        stage_value = float(stage_value)
    return type(schema_value) is type(stage_value) and schema_value == stage_value


def disagree(reason: str) -> pytest.MarkDecorator:
    return pytest.mark.xfail(strict=True, reason=reason)


# ---------------------------------------------------------------------------- the pairs, pinned
# (schema record, field, stage, the stage's parameter, today's value)
_PAPER = [
    (S.ControllerSection, "law", PaperLawParams, "law", "corrected"),
    (S.ControllerSection, "pause_on_saturation", PaperLawParams, "pause_on_saturation", True),
    (S.PaperEstimatorSection, "law", PaperLawParams, "law", "corrected"),
    (S.PaperEstimatorSection, "pause_on_saturation", PaperLawParams, "pause_on_saturation", True),
    (S.ProjectionSection, "enabled", PaperLawParams, "projection", True),
    (S.ProjectionSection, "w1_bound", PaperLawParams, "w1_bound", 1.0),
    (S.ProjectionSection, "consistent", PaperLawParams, "consistent_projection", False),
    (S.RobustSection, "sigma_1_s", PaperLawParams, "sigma_1_s", 0.0),
    (S.RobustSection, "e_mod_gain", PaperLawParams, "e_mod_gain", 0.0),
    (S.RobustSection, "dead_zone_rad_s", PaperLawParams, "dead_zone_rad_s", 0.0),
    # PaperLawParams declares no gains: the schema's (config/schema.py PAPER_GAMMA*) are the only ones.
    (S.ControllerSection, "gamma1", PaperLawParams, "gamma1", 0.1),
    (S.ControllerSection, "gamma2", PaperLawParams, "gamma2", 0.01),
    (S.PaperEstimatorSection, "gamma1", PaperLawParams, "gamma1", 0.1),
    (S.PaperEstimatorSection, "gamma2", PaperLawParams, "gamma2", 0.01),
]
_REGRESSION = {"filter_rate_1_s": 20.0, "tau_motor_s": None, "products": False, "bias": False, "prior_rel_std": 0.5}
_RLS = {**_REGRESSION, "form": "window", "window_s": 0.05, "forgetting_time_s": None, "cov_trace_max": None,
        "cov_eig_max": None, "reset_min_eig": None, "row_std_nm": 1e-3, "com": False, "com_prior_std_m": 0.02,
        "ci_hac": False, "cusum_threshold": None, "cusum_drift": 0.5, "cusum_warmup_points": 10,
        "lag_settle_taus": 0.0, "lag_start": False}
_ZOO_PINS = {
    "rls": _RLS,
    "iv": {**_RLS, "instrument_delay_windows": 1, "instrument_shift_periods": 0},
    "composite": {**_REGRESSION, "gamma1": 30.0, "gamma2": 0.1, "pe_rate_1_s": 20.0},
    "concurrent": {**_REGRESSION, "rate_1_s": 50.0, "stack_size": 20, "record_interval_s": 0.05},
    "drem": {**_REGRESSION, "rate_1_s": 20.0, "extension_forgetting_1_s": 0.5},
}
_SECTIONS = {schema_default(t, "type"): t for t in S.ESTIMATOR_TYPES}
# Schema fields of a zoo section that are not its estimator's parameters (config/build.py).
_NOT_PARAMETERS = {"type", "name", "torque", "expect_error_pct"}
_ZOO = [(_SECTIONS[kind], field, ZOO[kind], field, pins[field]) for kind, pins in _ZOO_PINS.items() for field in pins]
_SENSORS = [
    *[(R.GyroSection, f, Gyro, f, v) for f, v in (
        ("noise_density_rad_s_sqrt_hz", 0.014 * _DEG), ("bias_random_walk_rad_s2_sqrt_hz", 8.0 / 3600.0 * _DEG),
        ("initial_bias_rad_s", (0.0, 0.0, 0.0)), ("initial_bias_std_rad_s", 0.0), ("scale_factor_error", (0.0, 0.0, 0.0)))],
    *[(R.AccelSection, f, Accelerometer, f, v) for f, v in (
        ("noise_density_m_s2_sqrt_hz", 190e-6 * 9.80665), ("bias_random_walk_m_s3_sqrt_hz", 6.0e-3),
        ("initial_bias_m_s2", (0.0, 0.0, 0.0)), ("initial_bias_std_m_s2", 0.0), ("scale_factor_error", (0.0, 0.0, 0.0)))],
    (R.AttitudeSection, "source", RealisticSensors, "attitude", "mahony"),
    (R.AttitudeSection, "kp_rad_s", MahonyFilter, "kp_rad_s", 1.0),
    (R.AttitudeSection, "ki_rad_s2", MahonyFilter, "ki_rad_s2", 0.25),
    (R.AttitudeSection, "kp_heading_rad_s", MahonyFilter, "kp_heading_rad_s", 1.0),
    (R.AttitudeSection, "orientation_std_rad", NoisyOrientation, "std_rad", 0.5 * _DEG),
    (R.AttitudeSection, "heading", RealisticSensors, "mahony_heading", True),
    (R.AttitudeSection, "accel_compensation", RealisticSensors, "mahony_accel_compensation", True),
    (R.AttitudeSection, "accel_cutoff_hz", RealisticSensors, "mahony_accel_cutoff_hz", 5.0),
    *[(R.MocapSection, f, Mocap, f, v) for f, v in (
        ("rate_hz", 100.0), ("noise_std_m", 0.5e-3), ("latency_s", 0.010), ("velocity_cutoff_hz", 10.0))],
]
_WIND = [
    (R.WindSection, "constant_m_s", ConstantWind, "velocity_m_s", (0.0, 0.0, 0.0)),
    (R.DrydenSection, "direction_rad", DrydenTurbulence, "direction_rad", 0.0),
    (R.DrydenSection, "airspeed_m_s", DrydenTurbulence, "airspeed_m_s", None),
    (R.GustSection, "direction", DiscreteGust, "direction", (1.0, 0.0, 0.0)),
    # DiscreteGust requires these: the schema's are the only defaults.
    (R.GustSection, "start_s", DiscreteGust, "start_s", 1.0),
    (R.GustSection, "amplitude_m_s", DiscreteGust, "amplitude_m_s", 0.0),
]
_PLANT = [
    *[(S.PerturbationSection, f, Perturbation, f, v) for f, v in (
        ("inertia_scale", (1.0, 1.0, 1.0)), ("inertia_kg_m2", None), ("products_kg_m2", (0.0, 0.0, 0.0)),
        ("com_offset_m", (0.0, 0.0, 0.0)), ("mass_scale", 1.0), ("mass_kg", None))],
    *[(S.RotorsSection, f, RotorParams, f, v) for f, v in (
        ("mode", "limited"), ("thrust_to_weight", 2.5), ("f_max_n", None), ("tau_m_s", 0.02))],
    (S.SimulationSection, "integrator", build_model, "integrator", "rk4"),
]
_REFERENCE = [
    *[(S.TrajectorySection, f, Trajectory, f, v) for f, v in (
        ("type", "hover"), ("center_m", (0.0, 0.0, 1.0)), ("step_m", (0.0, 0.0, 0.0)), ("step_time_s", 1.0),
        ("radius_m", 1.0), ("period_s", 5.0), ("climb_rate_m_s", 0.0), ("amplitude_m", (0.0, 0.0, 0.0)),
        ("frequency_hz", (0.0, 0.0, 0.0)), ("phase_rad", (0.0, 0.0, 0.0)))],
    (S.TrajectorySection, "design_seed", design_excitation, "seed", 0),
    (S.TrajectorySection, "candidates", design_excitation, "candidates", 400),
    *[(S.YawSection, f, YawProfile, f, v) for f, v in (
        ("type", "constant"), ("value_rad", 0.0), ("amplitude_rad", 0.0), ("rate_rad_s", 0.0))],
]
# Where the two declarations differ today. The schema's value is the one that flies.
_DISAGREE = [
    pytest.param(R.DrydenSection, "wind_speed_6m_m_s", DrydenTurbulence, "wind_speed_6m_m_s", 5.0, marks=disagree(
        "DrydenSection.wind_speed_6m_m_s = 5.0 m/s, DrydenTurbulence(wind_speed_6m_m_s=None): no low-altitude "
        "intensity unless given (then the sigmas)"), id="DrydenSection.wind_speed_6m_m_s"),
    pytest.param(R.DrydenSection, "altitude_m", DrydenTurbulence, "altitude_m", 2.0, marks=disagree(
        "DrydenSection.altitude_m = 2.0 m, DrydenTurbulence(altitude_m=None): required with wind_speed_6m_m_s"),
        id="DrydenSection.altitude_m"),
    pytest.param(R.GustSection, "rise_s", DiscreteGust, "rise_s", 0.5, marks=disagree(
        "GustSection.rise_s = 0.5 s, DiscreteGust(rise_s=None): from length_m / airspeed_m_s"), id="GustSection.rise_s"),
    pytest.param(R.GustSection, "shape", DiscreteGust, "shape", "pulse", marks=disagree(
        "GustSection.shape = 'pulse', DiscreteGust(shape='hold') (the standard's shape)"), id="GustSection.shape"),
    pytest.param(S.YawSection, "period_s", YawProfile, "period_s", 5.0, marks=disagree(
        "YawSection.period_s = 5.0 s, YawProfile(period_s=1.0)"), id="YawSection.period_s"),
    pytest.param(S.SimulationSection, "timestep_s", build_model, "timestep_s", 2e-4, marks=disagree(
        "SimulationSection.timestep_s = 2e-4 s, build_model(timestep_s=1e-4)"), id="SimulationSection.timestep_s"),
]
PAIRS = [pytest.param(*row, id=f"{row[0].__name__}.{row[1]}")
         for row in _PAPER + _ZOO + _SENSORS + _WIND + _PLANT + _REFERENCE] + _DISAGREE


@pytest.mark.parametrize("record, field, stage, parameter, pinned", PAIRS)
def test_the_schema_default_is_the_stage_declaration(record, field, stage, parameter, pinned):
    declared = stage_default(stage, parameter)
    if declared is NONE_DECLARED:  # one declaration, the schema's; a default added to the stage must agree
        return
    assert same(schema_default(record, field), declared), (
        f"{record.__name__}.{field} = {schema_default(record, field)!r}, but {stage.__name__} declares "
        f"{parameter}={declared!r}")


@pytest.mark.parametrize("record, field, stage, parameter, pinned", [pytest.param(*p.values, id=p.id) for p in PAIRS])
def test_the_default_is_todays(record, field, stage, parameter, pinned):
    value = schema_default(record, field)
    if isinstance(pinned, float):
        assert value == pytest.approx(pinned, rel=1e-15, abs=0.0) and isinstance(value, float)
    else:
        assert value == pinned and type(value) is type(pinned)


def test_every_zoo_parameter_of_the_schema_is_paired_and_pinned():
    """A field added to a zoo section (or an estimator added to the zoo) is paired here too."""
    for kind, cls in ZOO.items():
        section = _SECTIONS[kind]
        assert set(section.__pydantic_fields__) - _NOT_PARAMETERS == set(_ZOO_PINS[kind]), kind
    assert set(ZOO) == set(_ZOO_PINS)


@pytest.mark.parametrize("kind", sorted(ZOO) + ["paper"])
def test_an_estimators_default_name_is_its_class_name_and_its_type(kind):
    cls = PaperLaw if kind == "paper" else ZOO[kind]
    section = _SECTIONS[kind]
    assert schema_default(section, "name") == cls.name == kind


def test_the_paper_sections_share_every_default():
    """The controller's own law and a shadow copy of it (PaperEstimatorSection) mean the same."""
    shared = set(S.ControllerSection.__pydantic_fields__) & set(S.PaperEstimatorSection.__pydantic_fields__)
    assert shared >= {"gamma1", "gamma2", "law", "pause_on_saturation", "projection", "robust"}
    for name in shared:
        assert schema_default(S.ControllerSection, name) == schema_default(S.PaperEstimatorSection, name), name


@pytest.mark.xfail(strict=True, reason="PaperLawParams' default box is absolute, inertia_min/max_kg_m2 = (1e-4, 1) "
                                        "kg·m² per axis; the schema's is relative, ProjectionSection.inertia_min/"
                                        "max_scale = 0.25/4.0 x the nominal inertia (config/build.py paper_params)")
@pytest.mark.parametrize("bound, scale", [("inertia_min_kg_m2", "inertia_min_scale"), ("inertia_max_kg_m2", "inertia_max_scale")])
def test_the_paper_law_projection_box(bound, scale):
    nominal = VehicleParams().inertia_kg_m2
    schema_box = tuple(schema_default(S.ProjectionSection, scale) * n for n in nominal)
    assert schema_box == tuple(stage_default(PaperLawParams, bound))


def test_the_paper_law_projection_box_is_todays():
    assert (schema_default(S.ProjectionSection, "inertia_min_scale"), schema_default(S.ProjectionSection, "inertia_max_scale")) == (0.25, 4.0)


# ---------------------------------------------------------------------------- what the stage builds
def test_the_sensor_parts_are_on_and_undelayed_as_the_realistic_stage_builds_them():
    """enabled / delay_steps: RealisticSensors.realistic() (every part on) and no delay_steps given."""
    stage, plain = RealisticSensors.realistic(), RealisticSensors()
    for record, part in ((R.GyroSection, stage.gyro), (R.AccelSection, stage.accel), (R.MocapSection, stage.mocap)):
        assert schema_default(record, "enabled") is True and part is not None, record.__name__
    delays = {"nu_rad_s": R.GyroSection, "quat_wxyz": R.AttitudeSection, "pos_m": R.MocapSection, "vel_m_s": R.MocapSection}
    for field, record in delays.items():
        assert schema_default(record, "delay_steps") == plain.delay_steps[field] == 0, field


@pytest.mark.xfail(strict=True, reason="MahonyFilter(gravity_m_s2=9.81) (sensors/attitude.py G_M_S2), the nominal "
                                        "vehicle's gravity_m_s2 = 9.8 (VehicleParams, NominalSection); build_sensors "
                                        "passes the vehicle's")
def test_the_mahony_filter_gravity_is_the_vehicles():
    assert same(schema_default(S.NominalSection, "gravity_m_s2"), stage_default(MahonyFilter, "gravity_m_s2"))


def test_the_vehicle_defaults_are_table_1():
    """NominalSection reads VehicleParams (paper Table 1) field by field."""
    for field in S.NominalSection.__pydantic_fields__:
        assert same(schema_default(S.NominalSection, field), stage_default(VehicleParams, field)), field


def test_a_missing_declaration_is_one_line_naming_it():
    """What the schema's import says when a stage renames or drops a parameter it reads."""
    from quadadapt.config.fields import declared

    with pytest.raises(LookupError, match=r"^RotorParams takes no parameter 'tau_s'$"):
        declared(RotorParams, "tau_s")
    with pytest.raises(LookupError, match=r"^PaperLawParams declares no default for 'gamma1'$"):
        declared(PaperLawParams, "gamma1")
    with pytest.raises(LookupError, match=r"^DiscreteGust declares no default for 'start_s'$"):
        declared(DiscreteGust, "start_s")
    with pytest.raises(LookupError, match=r"^IVEstimator takes no parameter 'nope'$"):
        declared(ZOO["iv"], "nope")  # through IVEstimator's **kwargs to RLSEstimator, which has none
    assert declared(ZOO["iv"], "window_s") == stage_default(ZOO["rls"], "window_s")
    assert declared(Gyro, "initial_bias_rad_s", vec3=True) == (0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------- end to end
def _measure(stage: RealisticSensors, steps: int = 30) -> list[np.ndarray]:
    """The stage's measurements of two flights at rest, tilted and turning, 1 kHz."""
    quat = np.array([[0.9, 0.1, -0.2, 0.3], [1.0, 0.0, 0.0, 0.0]])
    truth = PlantTruth(np.array([[0.1, -0.2, 1.0], [0.0, 0.0, 1.0]]), np.zeros((2, 3)),
                       quat / np.linalg.norm(quat, axis=1, keepdims=True), np.array([[0.3, -0.1, 0.2], [0.0, 0.0, 0.0]]),
                       np.array([[0.2, -0.1, 9.8], [0.0, 0.0, 9.8]]))
    stage.reset_flights([np.random.default_rng(seed) for seed in (3, 4)], truth, 1e-3)
    out = [np.concatenate([np.asarray(a) for a in stage.measure(k * 1e-3, truth)], axis=1) for k in range(steps)]
    return out


def test_a_default_realistic_scenario_builds_the_stages_own_defaults():
    """``sensors: {type: realistic}`` with nothing else is RealisticSensors.realistic() with the
    vehicle's gravity (the one default the schema sets: see the Mahony test above), number for number."""
    built = build_sensors(parse_scenario({"sensors": {"type": "realistic"}}))
    own = RealisticSensors.realistic(mahony=MahonyFilter(gravity_m_s2=VehicleParams().gravity_m_s2))
    for a, b in zip(_measure(built), _measure(own), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_default_wind_builds_the_wind_models_own_defaults():
    """Constant, Dryden and a gust given with only what the schema itself declares for them
    (the Dryden intensity and altitude, the gust's start, rise and shape) fly the models' own defaults."""
    built = build_wind(parse_scenario({"wind": {"constant_m_s": 1.0, "dryden": {}, "gusts": [{"amplitude_m_s": 2.0}]}}))
    own = WindField([ConstantWind(velocity_m_s=(1.0, 1.0, 1.0)), DrydenTurbulence(wind_speed_6m_m_s=5.0, altitude_m=2.0),
                     DiscreteGust(start_s=1.0, amplitude_m_s=2.0, rise_s=0.5, shape="pulse")])
    for wind in (built, own):
        wind.reset_flights([np.random.default_rng(5)], 1e-2)
    for k in range(300):
        np.testing.assert_array_equal(built.velocity_m_s(k * 1e-2, None), own.velocity_m_s(k * 1e-2, None))


def test_the_change_test_and_the_recommended_preset_are_todays():
    """The change test's defaults (estimators/rls.py CUSUM_*; threshold off in the sections, 16
    in the preset) and the recommended configuration (config/schema.py RECOMMENDED_ESTIMATOR)."""
    from quadadapt.estimators import rls

    assert (rls.CUSUM_DRIFT, rls.CUSUM_THRESHOLD, rls.CUSUM_WARMUP_POINTS, rls.CUSUM_CLIP, rls.CUSUM_RHO_MAX) == \
        (0.5, 16.0, 10, 3.0, 0.9)
    assert S.RECOMMENDED_ESTIMATOR == {"type": "rls", "name": "recommended", "form": "triangle", "window_s": 0.05,
                                       "torque": "lagged", "com": True, "lag_start": True, "ci_hac": True,
                                       "cusum_threshold": 14.0}
    from quadadapt.results import identify_log

    assert identify_log.LOG_RECOMMENDED == {"type": "iv", "name": "recommended", "form": "window", "window_s": 0.05,
                                            "torque": "commanded", "com": True, "ci_hac": True,
                                            "cusum_threshold": None, "instrument_shift_periods": 1}
