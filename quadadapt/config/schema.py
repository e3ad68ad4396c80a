"""The scenario schema, declared once: frozen pydantic records, validated on construction
whether they come from a YAML file or from Python.

Every key is known (an unknown one is an error with a "did you mean" suggestion), every value is
type- and range-checked, and every error is one line naming the field. Defaults are documented in
the README's schema table and written out in full to each run folder (``scenario.yaml``).
The bounds are physical sanity limits: they keep every later stage (filters, MuJoCo, the log)
away from overflow, underflow and values MuJoCo would reject only at run time.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Optional

import numpy as np
import yaml
from pydantic import AfterValidator, BeforeValidator, TypeAdapter, ValidationError, model_validator

from quadadapt.estimators.composite import CompositeEstimator
from quadadapt.estimators.concurrent import ConcurrentLearningEstimator
from quadadapt.estimators.drem import DREMEstimator
from quadadapt.estimators.gate import TrustGateParams
from quadadapt.estimators.iv import IVEstimator
from quadadapt.estimators.paper import LAWS, PaperLaw, PaperLawParams
from quadadapt.estimators.rls import CUSUM_THRESHOLD, RLSEstimator
from quadadapt.errors import ParameterError, ScenarioError
from quadadapt.control.excitation import design_excitation
from quadadapt.control.reference import Trajectory, YawProfile
from quadadapt.plant.vehicle import INTEGRATORS, Perturbation, RotorParams, VehicleParams, build_model, check_inertia_tensor
from quadadapt.config.fields import (Bool, Choice, Int, Num, SafeName, Section, Str, TaggedUnion, Vec3, check_mapping_keys, require_tags,
                     check_used_by_values, declared, fail, record, render, short)
from quadadapt.config.loading import read_yaml
from quadadapt.config import realism  # realism sections (issue 11): sensors, actuation, wind, events
from quadadapt.config.vehicle_models import DEFAULT_MODEL, model_names, vehicle_model

_TABLE1 = VehicleParams()
# adaptive: Theorem 3.1. fixed-nominal: the same controller with the estimates frozen at their
# initial values (the nominal, wrong inertia by default). fixed-true: frozen at the true values
# read from the compiled model (the best this controller structure can do with known inertia).
VARIANTS = ("adaptive", "fixed-nominal", "fixed-true")
# The name of the controller section's own law in the control role (controller.estimator's
# default); no shadow estimator may take it.
CONTROL_ROLE = "paper"

# ---------------------------------------------------------------------------- bounds (README table)
MASS = dict(gt=0, le=1e3, at_least=(1e-3, "lighter vehicles are outside what the model and MuJoCo handle"))  # kg
INERTIA = dict(gt=0, le=1e3, at_least=(1e-7, "smaller moments are outside what the model and MuJoCo handle"))  # kg·m²
MIN_MASS_KG, MIN_INERTIA_KG_M2 = 1e-3, 1e-7
# The flight's log (samples x columns x 8 bytes) is held in memory, written to flight.npz and
# sent to the recording: a flight uses about 150 MB plus four times its log, so this bound keeps
# a flight near 1 GB (the shipped scenarios log 2 MB or less).
MAX_LOG_BYTES = 200_000_000
SCALE = dict(ge=1e-3, le=1e3)  # factors on nominal values
LENGTH = dict(ge=-1e4, le=1e4)  # m, positions and amplitudes
ANGLE = dict(ge=-1e3, le=1e3)  # rad
RATE = dict(ge=-1e3, le=1e3)  # rad/s or m/s
PERIOD = dict(ge=1e-3, le=1e6)  # s
GAIN = dict(gt=0, le=1e6)
FREQ = dict(ge=1e-3, le=1e5)  # rad/s, command filters

# Defaults: each stage declares its own (its constructor's keywords, its parameter dataclass) and
# the records below read them with fields.declared, so there is one declaration per default
# (tests/test_defaults.py pairs every field with its stage). What no stage declares is declared
# here once: the paper's gains γ1, γ2 (PaperLawParams has no default for them) and its projection
# box, which the schema gives relative to the nominal inertia; PaperLawParams' own default box is
# absolute, (1e-4, 1) kg·m², and never reaches a scenario (config/build.py passes the schema's).
PAPER_GAMMA1, PAPER_GAMMA2 = 0.1, 0.01
PAPER_INERTIA_SCALES = (0.25, 4.0)  # the box [min, max] x the nominal inertia


class _Record:
    """What every record shares: unknown keys and the USED_BY rule first (so that a misspelt key
    is reported before its section's other problems), the rule on values after."""

    @model_validator(mode="before")
    @classmethod
    def _keys(cls, data: Any) -> Any:
        return check_mapping_keys(cls, data)

    @model_validator(mode="after")
    def _used_by(self) -> Any:
        return check_used_by_values(self)


def _surely_physical(diag: tuple[float, float, float]) -> bool:
    """A diagonal tensor that plant.vehicle.check_inertia_tensor certainly accepts (positive, the
    triangle inequalities with a margin), in plain floats: the check itself costs ~25 µs of
    numpy, paid for every flight of a sweep. False means only "ask the check", which words the error."""
    a, b, c = diag
    margin = 1.0 + 1e-9
    return a > 0 and b > 0 and c > 0 and b + c >= a * margin and c + a >= b * margin and a + b >= c * margin


def _check_diagonal(diag: tuple[float, float, float], key: str) -> None:
    if not _surely_physical(diag):
        check_inertia_tensor(np.diag(np.array(diag, dtype=float)), key)


@functools.lru_cache(maxsize=1)
def _recorder_columns() -> int:
    from quadadapt.config.log_layout import LOG_COLUMNS

    return sum(LOG_COLUMNS.values())


@functools.lru_cache(maxsize=256)
def _rotor_params(section: "RotorsSection") -> RotorParams:
    return RotorParams(**to_plain(section))


@functools.lru_cache(maxsize=256)
def _vehicle_params(section: "VehicleSection") -> VehicleParams:
    model = vehicle_model(section.model)
    geometry = {} if model is None else {"rotor_positions_m": model.rotor_positions_m, "yaw_signs": model.yaw_signs}
    return VehicleParams(**to_plain(section.nominal), model=section.model, **geometry)


def _ok_inertia(tensor: np.ndarray, key: str) -> None:
    if np.count_nonzero(tensor - np.diag(np.diag(tensor))) == 0 and _surely_physical(tuple(np.diag(tensor))):
        return
    try:
        check_inertia_tensor(tensor, key)
    except ParameterError as exc:
        path, _, message = str(exc).partition(": ")
        raise fail(message, path) from None


@record
class NominalSection(_Record):
    """The vehicle the controller believes in (default: paper Table 1)."""

    mass_kg: Num(**MASS) = _TABLE1.mass_kg
    gravity_m_s2: Num(gt=0, le=100, at_least=(1e-2, "the thrust limits are derived from the weight")) = _TABLE1.gravity_m_s2
    drag_kt_n_s_m: Num(ge=0, le=1e3) = _TABLE1.drag_kt_n_s_m
    arm_length_m: Num(ge=1e-3, le=10) = _TABLE1.arm_length_m
    rotor_drag_factor_d: Num(ge=1e-12, le=1) = _TABLE1.rotor_drag_factor_d
    thrust_factor_b: Num(ge=1e-12, le=1) = _TABLE1.thrust_factor_b
    inertia_kg_m2: Vec3(**INERTIA) = _TABLE1.inertia_kg_m2
    # Yaw reaction torque per newton of rotor thrust (m); empty = rotor_drag_factor_d / thrust_factor_b.
    torque_to_thrust_m: Num(gt=0, le=1) | None = _TABLE1.torque_to_thrust_m

    @model_validator(mode="after")
    def _physical(self) -> NominalSection:
        if not _surely_physical(self.inertia_kg_m2):
            _ok_inertia(np.diag(self.inertia_kg_m2), "inertia_kg_m2")
        if self.torque_to_thrust_m is not None:  # d and b then set nothing: only their defaults may stand
            for key in ("rotor_drag_factor_d", "thrust_factor_b"):
                if getattr(self, key) != getattr(_TABLE1, key):
                    raise fail("not used when torque_to_thrust_m is given (the yaw torque per newton); give one of them", key)
        return self


@record
class PerturbationSection(_Record):
    """How the simulated vehicle differs from the nominal one."""

    inertia_scale: Vec3(**SCALE) = declared(Perturbation, "inertia_scale", vec3=True)
    inertia_kg_m2: Vec3(**INERTIA) | None = declared(Perturbation, "inertia_kg_m2", vec3=True)
    products_kg_m2: Vec3(ge=-1e3, le=1e3) = declared(Perturbation, "products_kg_m2", vec3=True)
    com_offset_m: Vec3(ge=-10, le=10) = declared(Perturbation, "com_offset_m", vec3=True)
    mass_scale: Num(**SCALE) = declared(Perturbation, "mass_scale")
    mass_kg: Num(**MASS) | None = declared(Perturbation, "mass_kg")

    @model_validator(mode="after")
    def _one_of_each(self) -> PerturbationSection:
        # A scale beside the absolute value would be ignored: say so instead (its default is fine,
        # so that a run folder's scenario.yaml, which writes every key, still loads).
        if self.inertia_kg_m2 is not None and self.inertia_scale != (1.0, 1.0, 1.0):
            raise fail("not used when inertia_kg_m2 is given; give one of them", "inertia_scale")
        if self.mass_kg is not None and self.mass_scale != 1.0:
            raise fail("not used when mass_kg is given; give one of them", "mass_scale")
        return self


MODELS = model_names()


def _model_defaults(raw: dict) -> dict:
    """A scenario's plain data with what its vehicle model gives filled in where the scenario
    leaves a key out: ``vehicle.nominal`` (mass, gravity, drag, arm length, torque-to-thrust
    ratio, inertia) and, for limited rotors, ``rotors`` (thrust limit f_max_n unless
    thrust_to_weight is given, motor time constant). The quadrotor (Table 1) gives nothing: its
    numbers are the schema's defaults. The result is what ``to_plain`` writes, so a run folder's
    scenario.yaml loads back to the same vehicle with or without its model's file."""
    vehicle = raw.get("vehicle")
    if not isinstance(vehicle, dict) or not isinstance(vehicle.get("model"), str) or vehicle["model"] not in MODELS:
        return raw  # no model, or one the field itself refuses with its did-you-mean
    try:
        model = vehicle_model(vehicle["model"])
    except ParameterError as exc:  # a broken params.yaml: "vehicle.model: FILE: key: what was wrong"
        raise fail(str(exc).partition(": ")[2], "vehicle.model") from None
    if model is None:
        return raw
    nominal_defaults, rotor_defaults = model.nominal_defaults(), model.rotor_defaults()
    out = dict(raw)
    nominal = vehicle.get("nominal", {})
    if isinstance(nominal, dict):
        out["vehicle"] = {**vehicle, "nominal": {**nominal_defaults, **nominal}}
    rotors = raw.get("rotors", {})
    if isinstance(rotors, dict) and rotors.get("mode", declared(RotorParams, "mode")) == "limited":
        fill = {k: v for k, v in rotor_defaults.items() if not (k == "f_max_n" and "thrust_to_weight" in rotors)}
        out["rotors"] = {**fill, **rotors}
    return out


def _forget_model_defaults(plain: dict, model: str) -> None:
    """Drop from ``plain`` (a resolved scenario) the vehicle.nominal and rotors keys that still
    hold model ``model``'s values, so that a change of vehicle.model brings the new model's."""
    if model not in MODELS:
        return
    own = to_plain(parse_scenario({"vehicle": {"model": model}}))
    for section, keys in (("vehicle", ("nominal",)), ("rotors", ())):
        node, ref = plain.get(section), own[section]
        for key in keys:
            node, ref = (node or {}).get(key), ref[key]
        if isinstance(node, dict):
            for key in [k for k in node if k in ref and node[k] == ref[k]]:
                del node[key]


@record
class VehicleSection(_Record):
    """The vehicle: which model (``quadrotor``: the paper's Table 1; or a folder of models/ with a
    params.yaml, ``crazyflie2``), what the controller believes (nominal, by default the model's),
    and how the simulated vehicle differs from it."""

    model: Choice(*MODELS) = DEFAULT_MODEL
    nominal: Section(NominalSection) = dataclasses.field(default_factory=NominalSection)
    perturbation: Section(PerturbationSection) = dataclasses.field(default_factory=PerturbationSection)


@record
class RotorsSection(_Record):
    USED_BY: ClassVar[tuple] = ("mode", {"ideal": (), "limited": ("thrust_to_weight", "f_max_n", "tau_m_s")})

    mode: Choice("ideal", "limited") = declared(RotorParams, "mode")
    thrust_to_weight: Num(gt=1, le=1e3) = declared(RotorParams, "thrust_to_weight")
    f_max_n: Num(gt=0, le=1e6) | None = declared(RotorParams, "f_max_n")
    tau_m_s: Num(ge=0, le=10) = declared(RotorParams, "tau_m_s")

    @model_validator(mode="after")
    def _lag(self) -> RotorsSection:
        if 0 < self.tau_m_s < 1e-6:  # below any physics step: a stiff filter, not a motor
            raise fail(f"must be 0 (no lag) or at least 1e-06 s, got {self.tau_m_s!r}", "tau_m_s")
        default_ttw = declared(RotorParams, "thrust_to_weight")
        if self.f_max_n is not None and self.thrust_to_weight != default_ttw:
            # f_max_n wins in the plant (RotorParams): the other would be kept in scenario.yaml unused.
            raise fail("not used when f_max_n is given (the rotor limit is f_max_n); give one of them",
                       "thrust_to_weight")
        return self


@record
class FilterSection(_Record):
    wn_rad_s: Num(**FREQ) = 40.0
    zeta: Num(ge=1e-3, le=100) = 1.0


@record
class EstimateSection(_Record):
    """Initial estimates; empty = the nominal vehicle's inertia and W1."""

    inertia_kg_m2: Vec3(**INERTIA) | None = None
    w1: Vec3(ge=-1e3, le=1e3) | None = None


@record
class ProjectionSection(_Record):
    enabled: Bool = declared(PaperLawParams, "projection")
    inertia_min_scale: Num(gt=0, le=1e3) = PAPER_INERTIA_SCALES[0]
    inertia_max_scale: Num(gt=0, le=1e3) = PAPER_INERTIA_SCALES[1]
    w1_bound: Num(gt=0, le=1e3) = declared(PaperLawParams, "w1_bound")
    # also project onto physically consistent inertia (triangle inequalities)
    consistent: Bool = declared(PaperLawParams, "consistent_projection")

    @model_validator(mode="after")
    def _order(self) -> ProjectionSection:
        if not self.inertia_max_scale > self.inertia_min_scale:
            raise fail(f"must exceed inertia_min_scale ({self.inertia_min_scale})", "inertia_max_scale")
        return self

    def check(self, path: str = "") -> None:
        """Kept for callers of the old API: construction has already checked it."""


@record
class RobustSection(_Record):
    """Robust modifications of the paper's law (all off by default; Ioannou & Sun 1996, §8.4)."""

    sigma_1_s: Num(ge=0, le=1e6) = declared(PaperLawParams, "sigma_1_s")  # σ-modification: leakage towards the starting estimates
    e_mod_gain: Num(ge=0, le=1e6) = declared(PaperLawParams, "e_mod_gain")  # e-modification: leakage scaled by |e|, s/rad
    dead_zone_rad_s: Num(ge=0, le=1e3) = declared(PaperLawParams, "dead_zone_rad_s")  # no adaptation while |e| is inside this band


@record
class DelayCompensationSection(_Record):
    """The control law's forward model through the actuation delay (control/law.py,
    DelayCompensation): the inner loop acts on the body rates and attitude predicted ``periods``
    ahead through the torques already commanded and the nominal inertia."""

    periods: Int(ge=1, le=10_000) | None = None  # control periods; null: actuation.delay_periods
    motor_lag: Bool = True  # model the rotors' lag (rotors.tau_m_s of limited rotors)
    attitude: Bool = False  # also predict the attitude the link uses (measured: worse tracking, docs/realism.md)
    model: Choice("nominal", "estimate") = "nominal"  # inertia of the forward model: the nominal, or the control role's


@record
class TrustGateSection(_Record):
    """What the control law takes from a control-role estimator other than the paper's law
    (estimators/gate.py): its answer once trusted (inside the projection box, physical, the 95 %
    interval at most ``ci95_rel_max`` of the estimate), else the last trusted one."""

    enabled: Bool = declared(TrustGateParams, "enabled")
    ci95_rel_max: Num(gt=0, le=1e3) = declared(TrustGateParams, "ci95_rel_max")


@record
class ControllerSection(_Record):
    kp: Vec3(**GAIN) = (4.0, 4.0, 6.0)
    kd: Vec3(**GAIN) = (3.0, 3.0, 4.0)
    k_eta: Vec3(**GAIN) = (8.0, 8.0, 6.0)
    angle_filter: Section(FilterSection) = dataclasses.field(default_factory=FilterSection)
    rate_filter: Section(FilterSection) = dataclasses.field(default_factory=FilterSection)
    alpha: Num(gt=0, le=1e7) = 30.0
    gamma1: Num(**GAIN) = PAPER_GAMMA1
    gamma2: Num(**GAIN) = PAPER_GAMMA2
    law: Choice(*LAWS) = declared(PaperLawParams, "law")
    variant: Choice(*VARIANTS) = "adaptive"
    pause_on_saturation: Bool = declared(PaperLawParams, "pause_on_saturation")
    tilt_limit_deg: Num(gt=0, lt=90) | None = None
    initial_estimate: Section(EstimateSection) = dataclasses.field(default_factory=EstimateSection)
    projection: Section(ProjectionSection) = dataclasses.field(default_factory=ProjectionSection)
    robust: Section(RobustSection) = dataclasses.field(default_factory=RobustSection)
    # Which estimator feeds the control law: "paper" (the law configured by this section) or the
    # name of an entry of the top-level estimators: list (the only way to choose the control role).
    estimator: SafeName = "paper"
    # Certainty equivalence's safety net for that estimator (not used with the paper's law).
    trust_gate: Section(TrustGateSection) = dataclasses.field(default_factory=TrustGateSection)
    # Off by default; {} predicts through actuation.delay_periods (README, Delay compensation).
    delay_compensation: Section(DelayCompensationSection, optional=True) | None = None


@record
class YawSection(_Record):
    USED_BY: ClassVar[tuple] = ("type", {"constant": ("value_rad",), "sine": ("value_rad", "amplitude_rad", "period_s"),
                                         "rate": ("value_rad", "rate_rad_s")})

    type: Choice("constant", "sine", "rate") = declared(YawProfile, "type")
    value_rad: Num(**ANGLE) = declared(YawProfile, "value_rad")
    amplitude_rad: Num(**ANGLE) = declared(YawProfile, "amplitude_rad")
    period_s: Num(**PERIOD) = 5.0  # the schema's own: YawProfile declares 1.0 (tests/test_defaults.py)
    rate_rad_s: Num(**RATE) = declared(YawProfile, "rate_rad_s")


_TRAJECTORY_KEYS = {
    "hover": ("center_m",),
    "step": ("center_m", "step_m", "step_time_s"),
    "circle": ("center_m", "radius_m", "period_s"),
    "helix": ("center_m", "radius_m", "period_s", "climb_rate_m_s"),
    "lissajous": ("center_m", "amplitude_m", "frequency_hz", "phase_rad"),
    "figure8": ("center_m", "amplitude_m", "period_s"),
    # Designed (control/excitation.py): a Lissajous path and a sine heading chosen to maximise the
    # information matrix's smallest eigenvalue within the tilt and rotor limits; no yaw: key.
    "excitation": ("center_m", "horizon_s", "max_tilt_deg", "thrust_band", "max_amplitude_m", "max_frequency_hz",
                   "design_seed", "candidates"),
}


@record
class TrajectorySection(_Record):
    USED_BY: ClassVar[tuple] = ("type", {k: (*v, "yaw") if k != "excitation" else v for k, v in _TRAJECTORY_KEYS.items()})

    type: Choice(*_TRAJECTORY_KEYS) = declared(Trajectory, "type")
    center_m: Vec3(**LENGTH) = declared(Trajectory, "center_m", vec3=True)
    step_m: Vec3(**LENGTH) = declared(Trajectory, "step_m", vec3=True)
    step_time_s: Num(ge=0, le=1e5) = declared(Trajectory, "step_time_s")
    radius_m: Num(gt=0, le=1e4) = declared(Trajectory, "radius_m")
    period_s: Num(**PERIOD) = declared(Trajectory, "period_s")
    climb_rate_m_s: Num(**RATE) = declared(Trajectory, "climb_rate_m_s")
    amplitude_m: Vec3(**LENGTH) = declared(Trajectory, "amplitude_m", vec3=True)
    frequency_hz: Vec3(ge=0, le=1e3) = declared(Trajectory, "frequency_hz", vec3=True)
    phase_rad: Vec3(**ANGLE) = declared(Trajectory, "phase_rad", vec3=True)
    yaw: Section(YawSection) = dataclasses.field(default_factory=YawSection)
    horizon_s: Num(ge=0.5, le=600) = 5.0  # the excitation's design horizon
    max_tilt_deg: Num(gt=0, lt=90) = 35.0
    thrust_band: tuple[Num(ge=0, le=1), Num(ge=0, le=1)] = (0.15, 0.85)  # rotor thrust band, fractions of f_max
    max_amplitude_m: Num(gt=0, le=100) = 1.5
    max_frequency_hz: Num(ge=0.2, le=20) = 1.2
    design_seed: Int(ge=0, le=2**32 - 1) = declared(design_excitation, "seed")
    candidates: Int(ge=1, le=100_000) = declared(design_excitation, "candidates")

    @model_validator(mode="after")
    def _band(self) -> TrajectorySection:
        if not self.thrust_band[0] < self.thrust_band[1]:
            raise fail(f"low must be below high, got {list(self.thrust_band)}", "thrust_band")
        return self


@record
class InitialStateSection(_Record):
    """Empty position/velocity = the trajectory's at t = 0; attitude ``trajectory`` = the
    attitude the outer loop asks for at t = 0 (a start consistent with the reference)."""

    position_m: Vec3(**LENGTH) | None = None
    velocity_m_s: Vec3(**RATE) | None = None
    attitude: Choice("trajectory", "level", "euler") = "trajectory"
    euler_rad: Vec3(**ANGLE) = (0.0, 0.0, 0.0)
    body_rates_rad_s: Vec3(**RATE) = (0.0, 0.0, 0.0)
    random_body_rates_rad_s: Num(ge=0, le=1e3) = 0.0

    @model_validator(mode="after")
    def _euler_used(self) -> InitialStateSection:
        if self.attitude != "euler" and self.euler_rad != (0.0, 0.0, 0.0):
            raise fail(f"not used by attitude {self.attitude!r} (only attitude: euler reads it)", "euler_rad")
        return self


@record
class SimulationSection(_Record):
    integrator: Choice(*INTEGRATORS) = declared(build_model, "integrator")
    timestep_s: Num(ge=1e-6, le=0.01) = 2e-4  # the schema's own: build_model declares 1e-4 (tests/test_defaults.py)
    control_rate_hz: Num(ge=1, le=1e6) = 1000.0
    duration_s: Num(gt=0, le=1e5) = 10.0
    max_position_error_m: Num(gt=0, le=1e6) = 5.0
    max_body_rate_rad_s: Num(gt=0, le=1e6) = 60.0
    max_tilt_deg: Num(gt=0, le=180) = 85.0


@record
class LoggingSection(_Record):
    rate_hz: Num(ge=1e-3, le=1e6) = 100.0
    rerun: Bool = True


@record
class Bound(_Record):
    """Limits on a summary metric; per-axis metrics take one number or three."""

    max: Vec3() | None = None
    min: Vec3() | None = None

    @model_validator(mode="after")
    def _given(self) -> Bound:
        if self.max is None and self.min is None:
            raise fail("give max, min, or both")
        if self.max is not None and self.min is not None:
            for axis, (lo, hi) in enumerate(zip(self.min, self.max)):
                if lo > hi:
                    raise fail(f"min {lo:g} exceeds max {hi:g}: no value can pass", f"min[{axis}]" if len(set(self.min)) > 1 else "min")
        return self

    def check(self, path: str = "") -> None:
        """Kept for callers of the old API: construction has already checked it."""


@record
class ExpectSection(_Record):
    """What must hold. Each given bound becomes one named expectation in the summary."""

    diverged: Bool = False  # expected divergence status (default: it must not diverge)
    inertia_error_pct: Section(Bound, optional=True) | None = None
    position_rmse_m: Section(Bound, optional=True) | None = None
    position_error_final_m: Section(Bound, optional=True) | None = None
    rate_error_rms_rad_s: Section(Bound, optional=True) | None = None
    saturated_fraction: Section(Bound, optional=True) | None = None
    w1_error: Section(Bound, optional=True) | None = None


# ---------------------------------------------------------------------------- tagged unions
@record
class PaperEstimatorSection(_Record):
    """A shadow copy of the paper's adaptation law (26): it sees the same signals as the
    controller's estimator and is logged beside it, without feeding the control law. The fields
    mean what the controller's fields of the same name mean."""

    type: Literal["paper"] = "paper"
    name: SafeName = PaperLaw.name
    gamma1: Num(**GAIN) = PAPER_GAMMA1
    gamma2: Num(**GAIN) = PAPER_GAMMA2
    law: Choice(*LAWS) = declared(PaperLawParams, "law")
    pause_on_saturation: Bool = declared(PaperLawParams, "pause_on_saturation")
    projection: Section(ProjectionSection) = dataclasses.field(default_factory=ProjectionSection)
    robust: Section(RobustSection) = dataclasses.field(default_factory=RobustSection)
    expect_error_pct: Section(Bound, optional=True) | None = None  # what its final error must be (per axis, magnitude)


# Options of the torque regression every zoo estimator is built on (estimators/regression.py).
TORQUE_SOURCES = ("commanded", "lagged")


@record
class _RegressionOptions(_Record):
    """torque: ``commanded`` (the mixer's torque as is) or ``lagged`` (through a first-order lag
    with the nominal motor time constant rotors.tau_m_s, or tau_motor_s when given). bias: a
    constant torque bias term (absorbs a CoM offset only at constant thrust; rls/iv have ``com``).
    products: the full tensor (Ixy, Ixz, Iyz).
    prior_rel_std: the starting estimate's assumed relative standard deviation."""

    # Every zoo class declares these options itself; they are read from RLSEstimator's, and
    # tests/test_defaults.py checks that the other zoo classes declare the same.
    name: SafeName = "estimator"
    torque: Choice(*TORQUE_SOURCES) = "commanded"
    tau_motor_s: Num(gt=0, le=10) | None = declared(RLSEstimator, "tau_motor_s")
    bias: Bool = declared(RLSEstimator, "bias")
    products: Bool = declared(RLSEstimator, "products")
    filter_rate_1_s: Num(gt=0, le=1e4) = declared(RLSEstimator, "filter_rate_1_s")
    prior_rel_std: Num(gt=0, le=1e3) = declared(RLSEstimator, "prior_rel_std")
    expect_error_pct: Section(Bound, optional=True) | None = None  # what its final error must be (per axis, magnitude)


@record
class RLSEstimatorSection(_RegressionOptions):
    """Recursive least squares on the integrated-momentum regression, with forgetting and
    covariance limits (estimators/rls.py); gives 95 % intervals."""

    type: Literal["rls"] = "rls"
    name: SafeName = RLSEstimator.name
    form: Choice("window", "filter", "triangle") = declared(RLSEstimator, "form")
    window_s: Num(ge=1e-4, le=100) = declared(RLSEstimator, "window_s")
    forgetting_time_s: Num(gt=0, le=1e6) | None = declared(RLSEstimator, "forgetting_time_s")
    cov_trace_max: Num(gt=0, le=1e12) | None = declared(RLSEstimator, "cov_trace_max")
    cov_eig_max: Num(gt=0, le=1e12) | None = declared(RLSEstimator, "cov_eig_max")
    reset_min_eig: Num(gt=0, le=1e12) | None = declared(RLSEstimator, "reset_min_eig")
    row_std_nm: Num(gt=0, le=1e3) = declared(RLSEstimator, "row_std_nm")
    # The CoM offset (rx, ry) from the thrust-proportional torque (estimators/regression.py).
    com: Bool = declared(RLSEstimator, "com")
    com_prior_std_m: Num(gt=0, le=10) = declared(RLSEstimator, "com_prior_std_m")
    # The calibrated 95 % interval (Newey-West lag 1 + AR(1) tail, estimators/rls.py).
    ci_hac: Bool = declared(RLSEstimator, "ci_hac")
    # With the lag model: the rotor time constants after the first sample that give no point
    # (the lag model's starting state is a guess; estimators/regression.py, "Torque source").
    lag_settle_taus: Num(ge=0, le=1e3) = declared(RLSEstimator, "lag_settle_taus")
    # Or keep them and estimate the lag model's start error (3 more parameters, N·m).
    lag_start: Bool = declared(RLSEstimator, "lag_start")
    # Change detection (two-sided CUSUM on the signed normalised residual, estimators/rls.py):
    # None: off; on an alarm P is reset to P0 and the residual books restart.
    cusum_threshold: Num(gt=0, le=1e6) | None = declared(RLSEstimator, "cusum_threshold")
    cusum_drift: Num(ge=0, le=100) = declared(RLSEstimator, "cusum_drift")
    cusum_warmup_points: Int(ge=1, le=100000) = declared(RLSEstimator, "cusum_warmup_points")

    @model_validator(mode="after")
    def _covariance_limits(self) -> RLSEstimatorSection:
        if self.com and self.products and self.bias:
            raise fail("the CoM with products and bias needs 11 parameters (at most 9): set bias: false (the CoM "
                       "and the bias both model a static torque)", "com")
        if self.lag_start and self.torque != "lagged" and self.tau_motor_s is None:
            raise fail("lag_start estimates the lag model's start error: it needs torque: lagged (or tau_motor_s)",
                       "lag_start")
        if self.lag_start and self.products and (self.bias or self.com):
            raise fail(f"lag_start with the products and the {'bias' if self.bias else 'CoM'} needs more than 9 "
                       "parameters: drop one of them", "lag_start")
        # In scaled units P starts at the identity (estimators/rls.py); the limits are applied
        # before the reset test, so a floor the limited P can never reach resets it at every point.
        floor, p = self.reset_min_eig, 3 * (1 + self.products + self.bias + self.lag_start) + 2 * self.com
        if floor is None:
            return self
        if self.cov_eig_max is not None and floor >= self.cov_eig_max:
            raise fail(f"the reset floor {floor:g} is not below the eigenvalue ceiling cov_eig_max {self.cov_eig_max:g}, so "
                       "P would be reset at every point; give reset_min_eig < cov_eig_max", "reset_min_eig")
        if self.cov_trace_max is not None and floor * p >= self.cov_trace_max:
            raise fail(f"the reset floor {floor:g} is not below cov_trace_max / {p} parameters = {self.cov_trace_max / p:g} "
                       "(the largest smallest eigenvalue a P of that trace has), so P would be reset at every point; "
                       "lower reset_min_eig or raise cov_trace_max", "reset_min_eig")
        if floor >= 1.0 and self.forgetting_time_s is None:
            raise fail(f"{floor:g} is not below 1: without forgetting P only shrinks from its start P0 = I (scaled units), "
                       "so a floor at or above 1 resets it at every point; give a value below 1", "reset_min_eig")
        return self


@record
class IVEstimatorSection(RLSEstimatorSection):
    """Recursive instrumental variables: unbiased when the gyro is noisy (estimators/iv.py)."""

    type: Literal["iv"] = "iv"
    name: SafeName = IVEstimator.name
    instrument_delay_windows: Int(ge=1, le=100) = declared(IVEstimator, "instrument_delay_windows")
    instrument_shift_periods: Int(ge=0, le=1000) = declared(IVEstimator, "instrument_shift_periods")

    @model_validator(mode="after")
    def _window_form(self) -> IVEstimatorSection:
        if self.form != "window":
            raise fail(f"the IV estimator needs form 'window' (its instrument is an earlier, disjoint window's regressor), "
                       f"got {self.form!r}", "form")
        return self


@record
class CompositeEstimatorSection(_RegressionOptions):
    """The paper's tracking-error law plus a prediction-error term (estimators/composite.py)."""

    type: Literal["composite"] = "composite"
    name: SafeName = CompositeEstimator.name
    gamma1: Num(**GAIN) = declared(CompositeEstimator, "gamma1")
    gamma2: Num(**GAIN) = declared(CompositeEstimator, "gamma2")
    pe_rate_1_s: Num(ge=0, le=1e6) = declared(CompositeEstimator, "pe_rate_1_s")


@record
class ConcurrentEstimatorSection(_RegressionOptions):
    """Concurrent learning with a min-eigenvalue data stack (estimators/concurrent.py)."""

    type: Literal["concurrent"] = "concurrent"
    name: SafeName = ConcurrentLearningEstimator.name
    rate_1_s: Num(ge=0, le=1e6) = declared(ConcurrentLearningEstimator, "rate_1_s")
    stack_size: Int(ge=1, le=1000) = declared(ConcurrentLearningEstimator, "stack_size")
    record_interval_s: Num(ge=1e-4, le=100) = declared(ConcurrentLearningEstimator, "record_interval_s")


@record
class DREMEstimatorSection(_RegressionOptions):
    """Dynamic regressor extension and mixing (estimators/drem.py)."""

    type: Literal["drem"] = "drem"
    name: SafeName = DREMEstimator.name
    rate_1_s: Num(ge=0, le=1e6) = declared(DREMEstimator, "rate_1_s")
    extension_forgetting_1_s: Num(ge=0, le=1e6) = declared(DREMEstimator, "extension_forgetting_1_s")


def _class_path(value: Any) -> Any:
    module, _, cls = value.rpartition(":") if isinstance(value, str) else ("", "", "")
    # A file path may hold colons of its own (the class name is after the last one); a dotted module may not.
    if not (module.strip() and cls.strip()) or (":" in module and not module.endswith(".py")):
        raise fail(f"expected module:Class (a dotted module or a .py file, a colon, the class name), got {short(value)}")
    return value


def _class_paths_from(raw: dict, folder: Path) -> dict:
    """``raw`` with each custom estimator's relative ``file.py:Class`` path taken from ``folder``
    (the scenario file's) where the file is there: a scenario then flies from any working folder.
    A path that exists only from the working folder keeps that meaning (as before)."""
    entries = raw.get("estimators")
    if not isinstance(entries, list):
        return raw
    out = []
    for e in entries:
        if isinstance(e, dict) and e.get("type") == "custom" and isinstance(e.get("class_path"), str):
            module, sep, cls = e["class_path"].rpartition(":")
            if sep and module.endswith(".py") and not Path(module).is_absolute():
                beside = folder / module
                if beside.is_file() and not Path(module).is_file():
                    e = {**e, "class_path": f"{beside.resolve()}:{cls}"}
        out.append(e)
    return {**raw, "estimators": out}


@record
class CustomEstimatorSection(_Record):
    """A user's estimator: a class implementing quadadapt.estimators.base.Estimator, imported from
    ``class_path`` (``package.module:Class`` or ``path/to/file.py:Class``) and built as
    ``Class(**params)`` when the flight is built (estimators/zoo.py, load_estimator_class)."""

    type: Literal["custom"] = "custom"
    name: SafeName = "custom"
    class_path: Annotated[str, BeforeValidator(_class_path)] = "module:Class"
    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    expect_error_pct: Section(Bound, optional=True) | None = None


@record
class IdentitySensorSection(_Record):
    """The controller and estimators read the plant's true state (today's behaviour)."""

    type: Literal["identity"] = "identity"


# A new member: one record class above with ``type: Literal["..."]``, and its name in one of these.
ESTIMATOR_TYPES = (PaperEstimatorSection, RLSEstimatorSection, IVEstimatorSection, CompositeEstimatorSection,
                   ConcurrentEstimatorSection, DREMEstimatorSection, CustomEstimatorSection)
SENSOR_TYPES = (IdentitySensorSection, realism.RealisticSensorSection)
EstimatorSection = TaggedUnion(ESTIMATOR_TYPES)
SensorSection = TaggedUnion(SENSOR_TYPES, default="identity")
MAX_ESTIMATORS = 32


def _unique_names(estimators: tuple) -> tuple:
    """Names are unique across the control role and the shadows: a shadow named like the control
    role would be taken for it (and its estimates reported as the controller's)."""
    if len(estimators) > MAX_ESTIMATORS:
        raise fail(f"at most {MAX_ESTIMATORS} shadow estimators, got {len(estimators)}")
    seen: dict[str, int] = {}
    for i, e in enumerate(estimators):
        if e.name == CONTROL_ROLE:
            raise fail(f"{CONTROL_ROLE!r} is the control role's name (the controller section's law), so a shadow may not "
                       f"take it; give this one another name (e.g. name: {e.type}-shadow), and choose what steers with "
                       "controller.estimator", f"[{i}].name")
        if e.name in seen:
            raise fail(f"{e.name!r} is already the name of estimators[{seen[e.name]}]; give each a unique name", f"[{i}].name")
        seen[e.name] = i
    return estimators


# The recommended configuration for a real vehicle (docs/estimation.md leads with it): a named
# preset that the schema resolves into an RLS section with these options; any option given beside
# ``type: recommended`` replaces the preset's. Why each: the triangle form (estimators/regression.py)
# averages the gyro noise out of the regressor, so least squares is hardly attenuated by it any
# more (the errors-in-variables bias falls roughly m-fold, m the samples per half: 50 at 1 kHz)
# and needs no instrument; the lag model and the CoM are what a real vehicle's torque holds; ci_hac
# calibrates the interval (its lag-1 term is the triangle's overlap); the change test
# re-converges after a payload drop (estimators/rls.py). Measured against the shifted-instrument
# IV that was the preset before (the standard benchmark, docs/estimation.md): ten times closer
# under the realistic IMU, and the change test now alarms on the real-vehicle case. On a recorded
# log, identify-log flies its own recipe (results/identify_log.py LOG_RECOMMENDED).
# lag_start: the lag model's unknown starting torque estimated (estimators/regression.py): without
# it the settled-start guess left Ix 0.03-0.24 % low under the lag, narrower than the interval.
# The change test's threshold is 14, not the sections' 16: with lag_start, 16 missed the drop on
# one of 80 drop flights of the standard suite's exciting paths, 14 on none, with 3 alarms on its
# 250 change-free flights (16 without lag_start: 2) and none on the 200 change-free oracle flights
# (tests/test_change_detection.py).
RECOMMENDED = "recommended"
RECOMMENDED_CUSUM_THRESHOLD = 14.0
RECOMMENDED_ESTIMATOR: dict[str, Any] = {"type": "rls", "name": RECOMMENDED, "form": "triangle", "window_s": 0.05,
                                         "torque": "lagged", "com": True, "lag_start": True, "ci_hac": True,
                                         "cusum_threshold": RECOMMENDED_CUSUM_THRESHOLD}


def resolve_preset(entry: Any) -> Any:
    """An estimators entry with ``type: recommended`` as the RLS section it stands for (other
    entries as they are)."""
    if isinstance(entry, Mapping) and entry.get("type") == RECOMMENDED:
        return {**RECOMMENDED_ESTIMATOR, **{k: v for k, v in entry.items() if k != "type"}}
    return entry


def _preset_hint(entry: Any, i: int) -> None:
    """A misspelt preset name gets its did-you-mean (the union's own check only knows the record
    types, since the preset is resolved before it)."""
    tag = entry.get("type") if isinstance(entry, Mapping) else None
    if not isinstance(tag, str) or tag == RECOMMENDED:
        return
    tags = [m.__dataclass_fields__["type"].default for m in ESTIMATOR_TYPES]
    if tag in tags:
        return
    hint = difflib.get_close_matches(tag[:100], [*tags, RECOMMENDED], n=1)
    if hint and hint[0] == RECOMMENDED:
        raise fail(f"must be one of {tags} or the preset {RECOMMENDED!r}, got {short(tag)} (did you mean {RECOMMENDED!r}?)",
                   f"[{i}].type")


def _estimator_list(value: Any) -> Any:
    if value is None:
        return ()
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _preset_hint(v, i)
        return tuple(resolve_preset(v) for v in value)
    raise fail(f"expected a list of estimators (each a mapping with a type:), got {type(value).__name__} {short(value)}")


EstimatorList = Annotated[tuple[EstimatorSection, ...],
                          BeforeValidator(_estimator_list, json_schema_input_type=Optional[list[EstimatorSection]]),
                          AfterValidator(_unique_names)]


# ---------------------------------------------------------------------------- the scenario
@record
class Scenario(_Record):
    name: SafeName = "scenario"
    description: Str(10_000) = ""
    seed: Int(ge=0, le=2**63 - 1) = 0
    vehicle: Section(VehicleSection) = dataclasses.field(default_factory=VehicleSection)
    rotors: Section(RotorsSection) = dataclasses.field(default_factory=RotorsSection)
    controller: Section(ControllerSection) = dataclasses.field(default_factory=ControllerSection)
    trajectory: Section(TrajectorySection) = dataclasses.field(default_factory=TrajectorySection)
    initial_state: Section(InitialStateSection) = dataclasses.field(default_factory=InitialStateSection)
    simulation: Section(SimulationSection) = dataclasses.field(default_factory=SimulationSection)
    logging: Section(LoggingSection) = dataclasses.field(default_factory=LoggingSection)
    expect: Section(ExpectSection) = dataclasses.field(default_factory=ExpectSection)
    sensors: SensorSection = dataclasses.field(default_factory=IdentitySensorSection)
    estimators: EstimatorList = ()
    # realism (issue 11; config/realism.py): none by default
    actuation: Section(realism.ActuationSection) = dataclasses.field(default_factory=realism.ActuationSection)
    wind: Section(realism.WindSection) = dataclasses.field(default_factory=realism.WindSection)
    events: realism.EventList = ()

    @model_validator(mode="before")
    @classmethod
    def _vehicle_model(cls, data: Any) -> Any:
        # After the key check (_Record._keys runs first), before the fields: a model's numbers
        # become the defaults of the keys the scenario leaves out.
        return _model_defaults(data) if isinstance(data, dict) else data

    @model_validator(mode="after")
    def _cross_field(self) -> Scenario:
        problem = self._problem() or realism.realism_problem(self) or self._excitation_problem()
        if problem is not None:
            raise fail(problem[1], problem[0])
        return self

    # ------------------------------------------------------------------ domain objects
    def nominal(self) -> VehicleParams:
        return _vehicle_params(self.vehicle)  # frozen records: one VehicleParams per distinct section

    def perturbation(self) -> Perturbation:
        return Perturbation(**to_plain(self.vehicle.perturbation))

    def rotor_params(self) -> RotorParams:
        return _rotor_params(self.rotors)

    def trajectory_fn(self) -> Trajectory:
        t = self.trajectory
        if t.type == "excitation":
            return Trajectory(type="lissajous", center_m=t.center_m, amplitude_m=(d := self.excitation_design()).amplitude_m,
                              frequency_hz=d.frequency_hz, phase_rad=d.phase_rad,
                              yaw=YawProfile(type="sine", amplitude_rad=d.yaw_amplitude_rad, period_s=d.yaw_period_s))
        kwargs = {k: getattr(t, k) for k in _TRAJECTORY_KEYS[t.type]}
        return Trajectory(type=t.type, yaw=YawProfile(**to_plain(t.yaw)), **kwargs)

    def excitation_design(self):
        """The designed manoeuvre of ``trajectory: {type: excitation}`` for the nominal vehicle
        (see quadadapt.control.excitation); cached, so every caller gets the same one."""
        from quadadapt.control.excitation import design_excitation

        t, nominal = self.trajectory, self.nominal()
        f_max = self.rotor_params().max_thrust_n(nominal)
        if f_max is None:  # ideal rotors: the band of a 2.5 thrust-to-weight vehicle keeps it realistic
            f_max = 2.5 * nominal.hover_thrust_per_rotor_n
        try:
            return design_excitation(t.horizon_s, t.max_tilt_deg, t.thrust_band[0], t.thrust_band[1], t.max_amplitude_m,
                                     t.max_frequency_hz, nominal.mass_kg, nominal.drag_kt_n_s_m, nominal.gravity_m_s2,
                                     tuple(nominal.inertia_kg_m2), nominal.arm_length_m, nominal.yaw_coeff_m, f_max,
                                     t.candidates, t.design_seed)
        except ValueError as exc:
            raise ScenarioError(f"trajectory: {exc}") from None

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.simulation.control_rate_hz

    @property
    def control_updates(self) -> int:
        """Control periods the flight flies: duration_s in whole periods, rounded (the flight,
        the batch, the log's size and the event rules all count them this one way)."""
        return int(round(self.simulation.duration_s / self.control_dt_s))

    @property
    def steps_per_control(self) -> int:
        return int(round(self.control_dt_s / self.simulation.timestep_s))

    @property
    def controls_per_log(self) -> int:
        return max(1, int(round(self.simulation.control_rate_hz / self.logging.rate_hz)))

    def replace(self, changes: dict[str, Any]) -> Scenario:
        """A validated copy with ``{"dotted.key": value}`` changed; errors name the full path.
        (Through the plain form, so that every check runs as it would for a file.)"""
        plain = to_plain(self)
        model = changes.get("vehicle.model", self.vehicle.model)
        if model != self.vehicle.model:
            _forget_model_defaults(plain, self.vehicle.model)
        for dotted, value in changes.items():
            node = plain
            *parents, last = dotted.split(".")
            for part in parents:
                node = node.setdefault(part, {})
            node[last] = value
        return parse_scenario(plain, source="Scenario")

    def with_variant(self, variant: str) -> Scenario:
        """The same scenario flown by another controller variant (for baselines). A baseline
        freezes the controller section's own law, so it steers (``estimator: paper``) whichever
        estimator steers the adaptive flight; the shadows fly beside it as before."""
        changes = {"controller.variant": variant}
        if variant != "adaptive":
            changes["controller.estimator"] = "paper"
        return self.replace(changes)

    def initial_estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """(Ŵ1(0), Ŵ2(0)) with defaults from the nominal vehicle (``fixed-true`` replaces them
        with the truth once the model is compiled)."""
        nominal = np.array(self.vehicle.nominal.inertia_kg_m2)
        est = self.controller.initial_estimate
        w2 = np.array(est.inertia_kg_m2) if est.inertia_kg_m2 is not None else nominal
        if est.w1 is not None:
            w1 = np.array(est.w1)
        else:
            ix, iy, iz = nominal
            w1 = np.array([(iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz])
        return w1, w2

    # ------------------------------------------------------------------ cross-field checks
    def _problem(self) -> tuple[str, str] | None:
        """The first check that needs more than one field, as (dotted path, message)."""
        sim = self.simulation
        chosen = self.controller.estimator
        names = [e.name for e in self.estimators]
        if chosen != CONTROL_ROLE and chosen not in names:
            known = ", ".join([CONTROL_ROLE, *names])
            return ("controller.estimator", f"no estimator named {chosen!r}; known: {known} ({CONTROL_ROLE}: this section's law)")
        if chosen != CONTROL_ROLE and self.controller.variant != "adaptive":
            return ("controller.estimator", f"the {self.controller.variant} baseline freezes the paper's law; "
                                            "it takes estimator: paper")
        dc = self.controller.delay_compensation
        if dc is not None and dc.periods is None and self.actuation.delay_periods == 0:
            return ("controller.delay_compensation.periods", "null takes actuation.delay_periods, which is 0; "
                                                             "give periods or an actuation delay")
        steps = sim.timestep_s * self.steps_per_control
        if self.steps_per_control < 1 or abs(steps - self.control_dt_s) > 1e-9 * self.control_dt_s:
            return ("simulation.control_rate_hz",
                    f"the control period {self.control_dt_s:.6g} s must be a whole number of physics steps "
                    f"of {sim.timestep_s:.6g} s")
        if self.control_updates < 1:
            return ("simulation.duration_s", f"{sim.duration_s:g} s is shorter than one control period "
                                             f"({self.control_dt_s:.6g} s): nothing would fly")
        log_ratio = sim.control_rate_hz / self.logging.rate_hz
        if self.logging.rate_hz > sim.control_rate_hz or abs(log_ratio - round(log_ratio)) > 1e-9:
            return ("logging.rate_hz", f"must divide the control rate {sim.control_rate_hz:g} Hz, got {self.logging.rate_hz:g}")
        p = self.vehicle.perturbation
        nominal = self.vehicle.nominal
        mass = p.mass_kg if p.mass_kg is not None else nominal.mass_kg * p.mass_scale
        if mass < MIN_MASS_KG:
            return ("vehicle.perturbation.mass_scale", f"the true mass {mass:.3g} kg is below {MIN_MASS_KG:g} kg")
        # Plain floats (the same IEEE operations numpy would do): this runs for every flight of a sweep.
        diag = tuple(p.inertia_kg_m2) if p.inertia_kg_m2 is not None else tuple(
            n * k for n, k in zip(nominal.inertia_kg_m2, p.inertia_scale))
        key = "vehicle.perturbation." + ("inertia_kg_m2" if p.inertia_kg_m2 is not None else "inertia_scale")
        if min(diag) < MIN_INERTIA_KG_M2:
            return (key, f"the true inertia {np.round(np.array(diag), 10).tolist()} kg·m² has a moment below {MIN_INERTIA_KG_M2:g} kg·m²")
        try:
            _check_diagonal(diag, key)
            if any(p.products_kg_m2):  # (without products the tensor is the diagonal just checked)
                ixy, ixz, iyz = p.products_kg_m2
                # The tensor Perturbation.inertia_tensor builds.
                tensor = np.array([[diag[0], ixy, ixz], [ixy, diag[1], iyz], [ixz, iyz, diag[2]]])
                check_inertia_tensor(tensor, "vehicle.perturbation.products_kg_m2")
            _rotor_params(self.rotors)
        except ParameterError as exc:
            path, _, message = str(exc).partition(": ")
            return (path, message)
        # Forward-Euler stability of the discrete rate loop: e ← (1 − α·Δt·Î/I)·e (SPEC §4.4).
        est = self.controller.initial_estimate.inertia_kg_m2
        w2 = tuple(est) if est is not None else tuple(nominal.inertia_kg_m2)
        gain = self.controller.alpha * self.control_dt_s
        loop_gain = max(gain * w / d for w, d in zip(w2, diag))
        if loop_gain >= 2.0:
            need_hz = self.controller.alpha * max(w / d for w, d in zip(w2, diag)) / 2.0
            return ("controller.alpha",
                    f"α·Δt·Î/I = {loop_gain:.3g} >= 2: the discrete rate loop is unstable at "
                    f"{sim.control_rate_hz:g} Hz; raise simulation.control_rate_hz above {need_hz:.0f} Hz or lower alpha")
        return self._estimator_problem() or self._log_problem()

    def _estimator_problem(self) -> tuple[str, str] | None:
        """Estimator settings that only make sense against the control period and the flight."""
        dt = self.control_dt_s
        for i, e in enumerate(self.estimators):
            if e.type not in ("rls", "iv"):
                continue
            at = f"estimators[{i}]"
            periods = max(1, int(round(e.window_s / dt)))  # what the regression's window form counts
            if (e.type == "iv" or e.form == "triangle") and periods < 2:
                who = "the IV estimator" if e.type == "iv" else "form 'triangle'"
                return (f"{at}.window_s", f"{who} needs windows of at least two control periods "
                                          f"({2 * dt:g} s at {self.simulation.control_rate_hz:g} Hz), got {e.window_s:g} s")
            span = dt if e.form == "filter" else periods * dt
            what = f"one regression point ({span:g} s, the {'control period' if e.form == 'filter' else 'window'})"
            t_forget = e.forgetting_time_s
            if t_forget is not None and t_forget < span:
                return (f"{at}.forgetting_time_s", f"{t_forget:g} s is shorter than {what}: each point would keep only "
                                                   f"exp(-{span / t_forget:.3g}) of the past; give at least {span:g} s")
            duration = self.simulation.duration_s
            if t_forget is not None and e.cov_trace_max is None and e.cov_eig_max is None and duration > 600 * t_forget:
                return (f"{at}.forgetting_time_s", f"without cov_trace_max or cov_eig_max, forgetting grows P by e^(t/T) in "
                                                   f"directions the flight does not excite: over {duration:g} s with T = "
                                                   f"{t_forget:g} s it overflows; set a covariance limit or a longer "
                                                   "forgetting_time_s")
        return None

    def log_columns(self) -> int:
        """Numbers per logged sample of a single flight (sim/recorder.py's columns, the paper's
        Lyapunov function, 3 per shadow estimator, the realism columns of sim/plant_io.py)."""
        columns = _recorder_columns() + 1 + 3 * len(self.estimators)
        if realism.has_realism(self):
            columns += 7  # true mass, inertia and CoM
            if self.sensors.type != "identity":
                columns += 14 + (3 if self.sensors.gyro.enabled else 0)
            columns += 3 if not self.wind.calm else 0
            columns += 4 if self.actuation.delay_periods > 0 else 0
        return columns

    @property
    def log_samples(self) -> int:
        """Samples the flight's log holds: every controls_per_log-th of its control updates."""
        return -(-self.control_updates // self.controls_per_log)

    def _log_problem(self) -> tuple[str, str] | None:
        samples, columns = self.log_samples, self.log_columns()
        size = samples * columns * 8
        if size <= MAX_LOG_BYTES:
            return None
        rate = self.logging.rate_hz * MAX_LOG_BYTES / size
        return ("logging.rate_hz", f"the log would hold {samples:,} samples x {columns} columns = {size / 1e6:,.0f} MB "
                                   f"(simulation.duration_s x logging.rate_hz x columns), above the {MAX_LOG_BYTES / 1e6:g} MB "
                                   f"a flight may log; lower logging.rate_hz to at most {rate:.4g} Hz or shorten the flight")

    def _excitation_problem(self) -> tuple[str, str] | None:
        """The designed manoeuvre, found now (and cached for the flight): too costly a search, or
        one that finds no feasible candidate, is refused here rather than before take-off."""
        if self.trajectory.type != "excitation":
            return None
        from quadadapt.control.excitation import MAX_DESIGN_EVALUATIONS, time_samples

        t = self.trajectory
        if t.candidates * time_samples(t.horizon_s) > MAX_DESIGN_EVALUATIONS:
            return ("trajectory.candidates", f"{t.candidates:,} candidates on {time_samples(t.horizon_s):,} time samples "
                                             f"(horizon_s {t.horizon_s:g}) are {t.candidates * time_samples(t.horizon_s):,} "
                                             f"evaluations, above the {MAX_DESIGN_EVALUATIONS:,} the design may take (a few "
                                             "seconds); lower candidates or horizon_s")
        try:
            self.excitation_design()
        except ScenarioError as exc:
            return ("trajectory", str(exc).partition(": ")[2])
        return None

    def check(self, path: str = "") -> None:
        """Checks that need more than one field; construction runs them, so on a built Scenario
        this never raises (kept for callers of the old API)."""
        problem = self._problem()
        if problem is not None:
            raise ScenarioError(f"{problem[0]}: {problem[1]}")

    def stability_warnings(self) -> list[str]:
        """Conditions that are legal but likely to go wrong."""
        warnings = []
        periods = self.simulation.duration_s / self.control_dt_s
        if abs(periods - self.control_updates) > 1e-6 * max(1.0, periods):
            warnings.append(f"simulation.duration_s: {self.simulation.duration_s:g} s is not a whole number of control "
                            f"periods ({self.control_dt_s:.6g} s); the flight ends at "
                            f"{self.control_updates * self.control_dt_s:.6g} s")
        if self.controller.projection.enabled:
            nominal = self.nominal()
            true_diag = np.diag(self.perturbation().inertia_tensor(nominal))
            upper = np.array(nominal.inertia_kg_m2) * self.controller.projection.inertia_max_scale
            gain = float(np.max(self.controller.alpha * self.control_dt_s * upper / true_diag))
            if gain >= 2.0:
                warnings.append(
                    f"controller.projection.inertia_max_scale: an estimate at its upper bound gives α·Δt·Î/I = "
                    f"{gain:.3g} >= 2 (unstable rate loop)"
                )
        return warnings


# ---------------------------------------------------------------------------- plain form, I/O
def to_plain(obj: Any) -> Any:
    """A record tree as plain YAML/JSON-ready values (tuples become lists). A record with a
    USED_BY rule gives only the keys its variant reads, so that the output loads back."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        names = list(type(obj).__pydantic_fields__) if hasattr(type(obj), "__pydantic_fields__") else [f.name for f in dataclasses.fields(obj)]
        used_by = getattr(obj, "USED_BY", None)
        if used_by is not None:
            selector, table = used_by
            keep = {selector, *table.get(getattr(obj, selector), names)}
            names = [n for n in names if n in keep]
        return {n: to_plain(getattr(obj, n)) for n in names}
    if isinstance(obj, (tuple, list)):
        return [to_plain(x) for x in obj]
    return obj


_SCENARIO = TypeAdapter(Scenario)


def parse_scenario(raw: Any, source: str = "scenario") -> Scenario:
    """Validate plain data (a YAML document's content) into a :class:`Scenario`; raise
    :class:`ScenarioError` with one line ``<source>: <dotted.path>: <what was wrong>``."""
    if isinstance(raw, Scenario):
        return raw
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: expected a mapping of keys to values, got {type(raw).__name__} {short(raw)}")
    try:
        return _SCENARIO.validate_python(raw)
    except ValidationError as exc:
        raise ScenarioError(f"{source}: {render(exc, Scenario)}") from None
    except RecursionError:  # a nesting the loader's depth bound did not see (data built in Python)
        raise ScenarioError(f"{source}: nested too deeply") from None


# Keys only a sweep file has (config/sweepfile.py): a file holding one is a sweep, not a scenario.
SWEEP_ONLY_KEYS = ("base", "grid", "random", "overrides")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raise :class:`ScenarioError` with a one-line message."""
    path = Path(path)
    raw = read_yaml(path, "scenario")
    if raw is None:
        raw = {}
    if isinstance(raw, dict):
        sweepish = [k for k in SWEEP_ONLY_KEYS if k in raw]
        if sweepish:  # a sweep file given where a scenario goes: say so, not "base: unknown key"
            keys = ", ".join(f"{k}:" for k in sweepish)
            raise ScenarioError(f"{path}: {keys} {'is a sweep key' if len(sweepish) == 1 else 'are sweep keys'}, not a "
                                "scenario's: this looks like a sweep file; fly it with quadadapt sweep")
    named_by_file = isinstance(raw, dict) and "name" not in raw
    if named_by_file:
        raw = {"name": path.stem, **raw}
    if isinstance(raw, dict):
        raw = _class_paths_from(raw, path.parent)
    try:
        return parse_scenario(raw, source=str(path))
    except ScenarioError as exc:
        prefix = f"{path}: name: "
        if named_by_file and str(exc).startswith(prefix):  # the file has no name key: say where it came from
            raise ScenarioError(f"{path}: the file name gives the scenario's name (no name: key), but it "
                                f"{str(exc)[len(prefix):]}; add a name: key") from None
        raise


def dump_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario (every default written out) as YAML."""
    return yaml.safe_dump(to_plain(scenario), sort_keys=False)


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a scenario file, for editors and other tools."""
    schema = require_tags(_SCENARIO.json_schema(mode="validation"))
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": "https://quadadapt/scenario.schema.json",
            "title": "quadadapt scenario", **{k: v for k, v in schema.items() if k != "title"}}


def replace(obj: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` for records: the copy is validated (a :class:`ScenarioError`
    otherwise). pydantic's unvalidated copy (``model_copy``) does not exist on these records."""
    return dataclasses.replace(obj, **changes)

