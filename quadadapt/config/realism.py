"""The realism sections of a scenario (issue 11): realistic sensors, actuation delay, wind and
mid-flight events. Identity / none by default, so a scenario without them flies exactly as before.

Defaults are the sensor and wind models' documented defaults (docs/sensors.md, docs/wind.md):
a BMI088-class IMU (gyro 0.014 °/s/√Hz, accelerometer 190 µg/√Hz, RotorS bias random walks), a
Mahony attitude filter, a 100 Hz mocap with 0.5 mm noise, 10 ms latency and a 10 Hz velocity
low-pass. Everything random is drawn from the scenario seed (quadadapt.seeding).
Each is read from the model's own declaration (its constructor's keyword, fields.declared), so
it is declared once; the few no model declares, or declares otherwise, are the schema's (listed
in tests/test_defaults.py).

Kept in its own module so that schema.py only imports it: ``SENSOR_TYPES`` gets
:class:`RealisticSensorSection`, the scenario gets ``actuation``, ``wind`` and ``events``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from typing import Annotated, Any, ClassVar, Literal, Optional

from pydantic import AfterValidator, BeforeValidator, model_validator

from quadadapt.config.fields import (Bool, Choice, Int, Num, Section, TaggedUnion, Vec3, check_mapping_keys,
                                     check_used_by_values, declared, fail, record, short)
from quadadapt.disturbances.wind import ConstantWind, DiscreteGust, DrydenTurbulence
from quadadapt.plant.vehicle import ROTORS
from quadadapt.sensors.attitude import MahonyFilter, NoisyOrientation
from quadadapt.sensors.imu import Accelerometer, Gyro
from quadadapt.sensors.mocap import Mocap
from quadadapt.sensors.stage import RealisticSensors

DELAY = dict(ge=0, le=10_000)  # control periods
MAX_EVENTS = 64
MAX_GUSTS = 64


class _Record:
    """Unknown keys and the USED_BY rule, as every scenario record (see schema._Record)."""

    @model_validator(mode="before")
    @classmethod
    def _keys(cls, data: Any) -> Any:
        return check_mapping_keys(cls, data)

    @model_validator(mode="after")
    def _used_by(self) -> Any:
        return check_used_by_values(self)


# ---------------------------------------------------------------------------- sensors
@record
class GyroSection(_Record):
    """Rate gyro (quadadapt.sensors.imu.Gyro): y = (1+s)·ω + b + N_w/√dt·n, b a random walk."""

    # enabled, delay_steps: as RealisticSensors.realistic() builds the stage (every part on, no delay).
    enabled: Bool = True
    noise_density_rad_s_sqrt_hz: Num(ge=0, le=10) = declared(Gyro, "noise_density_rad_s_sqrt_hz")
    bias_random_walk_rad_s2_sqrt_hz: Num(ge=0, le=10) = declared(Gyro, "bias_random_walk_rad_s2_sqrt_hz")
    initial_bias_rad_s: Vec3(ge=-10, le=10) = declared(Gyro, "initial_bias_rad_s", vec3=True)
    initial_bias_std_rad_s: Num(ge=0, le=10) = declared(Gyro, "initial_bias_std_rad_s")
    scale_factor_error: Vec3(ge=-0.5, le=0.5) = declared(Gyro, "scale_factor_error", vec3=True)
    delay_steps: Int(**DELAY) = 0


@record
class AccelSection(_Record):
    """Accelerometer (feeds the Mahony filter only)."""

    enabled: Bool = True
    noise_density_m_s2_sqrt_hz: Num(ge=0, le=100) = declared(Accelerometer, "noise_density_m_s2_sqrt_hz")
    bias_random_walk_m_s3_sqrt_hz: Num(ge=0, le=100) = declared(Accelerometer, "bias_random_walk_m_s3_sqrt_hz")
    initial_bias_m_s2: Vec3(ge=-100, le=100) = declared(Accelerometer, "initial_bias_m_s2", vec3=True)
    initial_bias_std_m_s2: Num(ge=0, le=100) = declared(Accelerometer, "initial_bias_std_m_s2")
    scale_factor_error: Vec3(ge=-0.5, le=0.5) = declared(Accelerometer, "scale_factor_error", vec3=True)


@record
class AttitudeSection(_Record):
    """Where the controller's attitude comes from: a Mahony filter on the noisy IMU (with a
    heading from a noisy orientation measurement), the noisy orientation alone, or the truth."""

    source: Choice("mahony", "noisy", "truth") = declared(RealisticSensors, "attitude")
    kp_rad_s: Num(ge=0, le=1e3) = declared(MahonyFilter, "kp_rad_s")
    ki_rad_s2: Num(ge=0, le=1e3) = declared(MahonyFilter, "ki_rad_s2")
    kp_heading_rad_s: Num(ge=0, le=1e3) = declared(MahonyFilter, "kp_heading_rad_s")
    orientation_std_rad: Num(ge=0, le=1) = declared(NoisyOrientation, "std_rad")
    heading: Bool = declared(RealisticSensors, "mahony_heading")
    accel_compensation: Bool = declared(RealisticSensors, "mahony_accel_compensation")
    accel_cutoff_hz: Num(gt=0, le=1e5) | None = declared(RealisticSensors, "mahony_accel_cutoff_hz")
    delay_steps: Int(**DELAY) = 0


@record
class MocapSection(_Record):
    """Motion capture: noisy position at its own rate with latency, velocity by differencing."""

    enabled: Bool = True
    rate_hz: Num(ge=1e-3, le=1e5) = declared(Mocap, "rate_hz")
    noise_std_m: Num(ge=0, le=10) = declared(Mocap, "noise_std_m")
    latency_s: Num(ge=0, le=10) = declared(Mocap, "latency_s")
    velocity_cutoff_hz: Num(gt=0, le=1e5) | None = declared(Mocap, "velocity_cutoff_hz")
    delay_steps: Int(**DELAY) = 0


@record
class RealisticSensorSection(_Record):
    """The sensor stage between plant and controller (quadadapt.sensors.stage.RealisticSensors):
    the controller and every estimator see the measurement; the log keeps the truth beside it."""

    type: Literal["realistic"] = "realistic"
    gyro: Section(GyroSection) = dataclasses.field(default_factory=GyroSection)
    accel: Section(AccelSection) = dataclasses.field(default_factory=AccelSection)
    attitude: Section(AttitudeSection) = dataclasses.field(default_factory=AttitudeSection)
    mocap: Section(MocapSection) = dataclasses.field(default_factory=MocapSection)


# ---------------------------------------------------------------------------- actuation
@record
class ActuationSection(_Record):
    """``delay_periods``: the rotor commands reach the motors k control periods late."""

    delay_periods: Int(**DELAY) = 0


# ---------------------------------------------------------------------------- wind
@record
class DrydenSection(_Record):
    """Dryden turbulence (MIL-F-8785C low-altitude model, quadadapt.disturbances.wind)."""

    # The schema's own (DrydenTurbulence has None for both: give them, or the σ's and L's).
    wind_speed_6m_m_s: Num(gt=0, le=100) = 5.0
    altitude_m: Num(gt=0, le=1e4) = 2.0
    direction_rad: Num(ge=-1e3, le=1e3) = declared(DrydenTurbulence, "direction_rad")
    airspeed_m_s: Num(gt=0, le=1e3) | None = declared(DrydenTurbulence, "airspeed_m_s")


@record
class GustSection(_Record):
    """A discrete "1 − cosine" gust (MIL-F-8785C §3.7.2.4, quadadapt.disturbances.wind.DiscreteGust):
    the speed rises to ``amplitude_m_s`` along ``direction`` (world frame) in ``rise_s`` from
    ``start_s``, then holds (``hold``, the standard's shape) or falls back to zero (``pulse``)."""

    # start_s, amplitude_m_s: DiscreteGust requires them. rise_s, shape: the schema's own, unlike
    # DiscreteGust's (rise_s None: from length_m / airspeed_m_s; shape "hold"): tests/test_defaults.py.
    start_s: Num(ge=0, le=1e5) = 1.0
    rise_s: Num(gt=0, le=1e5) = 0.5
    amplitude_m_s: Num(ge=-100, le=100) = 0.0
    direction: Vec3(ge=-1e3, le=1e3) = declared(DiscreteGust, "direction", vec3=True)
    shape: Choice("hold", "pulse") = "pulse"

    @model_validator(mode="after")
    def _direction(self) -> "GustSection":
        if self.direction == (0.0, 0.0, 0.0):
            raise fail("must not be zero", "direction")
        return self


def _gust_list(value: Any) -> Any:
    if value is None:
        return ()
    if isinstance(value, (list, tuple)):
        if len(value) > MAX_GUSTS:
            raise fail(f"at most {MAX_GUSTS} gusts, got {len(value)}")
        for i, gust in enumerate(value):
            if gust is None:  # not a gust of every default (its amplitude would be 0): say what is missing
                raise fail(f"entry {i} is empty: a gust needs at least its amplitude_m_s")
        return tuple(value)
    raise fail(f"expected a list of gusts, got {type(value).__name__} {short(value)}")


GustList = Annotated[tuple[Section(GustSection), ...],
                     BeforeValidator(_gust_list, json_schema_input_type=Optional[list[GustSection]])]


@record
class WindSection(_Record):
    """Wind through the drag law on the air-relative velocity: constant + turbulence + gusts."""

    constant_m_s: Vec3(ge=-100, le=100) = declared(ConstantWind, "velocity_m_s", vec3=True)
    dryden: Section(DrydenSection, optional=True) | None = None
    gusts: GustList = ()

    @property
    def calm(self) -> bool:
        return self.constant_m_s == (0.0, 0.0, 0.0) and self.dryden is None and not self.gusts


# ---------------------------------------------------------------------------- events
TIME = dict(ge=0, le=1e5)


class _Event(_Record):
    """An event's own words are required in a scenario (its time and what happens): a payload
    event with nothing but its type used to drop 0.1 kg at 1 s, a default nobody chose. The
    dataclass defaults stay for events built in Python."""

    REQUIRED: ClassVar[tuple[str, ...]] = ("t_s",)

    @model_validator(mode="before")
    @classmethod
    def _given(cls, data: Any) -> Any:
        if isinstance(data, dict):
            missing = [k for k in cls.REQUIRED if k not in data]
            if missing:
                raise fail(f"missing: a {cls.__dataclass_fields__['type'].default} event states its "
                           f"{', '.join(cls.REQUIRED)} (none is assumed)", missing[0])
        return data


@record
class PayloadEvent(_Event):
    """A payload attached (``attach``) to or dropped (``drop``) from the vehicle: a rigid body
    of ``mass_kg`` with its own inertia (about its CoM, body axes) at ``com_m`` (body frame).
    A drop removes a payload the true vehicle carries from the start (the scenario's vehicle
    includes it)."""

    REQUIRED: ClassVar[tuple[str, ...]] = ("t_s", "action", "mass_kg")

    type: Literal["payload"] = "payload"
    t_s: Num(**TIME) = 1.0
    action: Choice("attach", "drop") = "drop"
    mass_kg: Num(gt=0, le=1e3) = 0.1
    inertia_kg_m2: Vec3(ge=0, le=1e3) = (0.0, 0.0, 0.0)
    com_m: Vec3(ge=-10, le=10) = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _rigid(self) -> "PayloadEvent":
        from quadadapt.events.plant import payload_problem

        problem = payload_problem(self.inertia_kg_m2)
        if problem is not None:
            raise fail(problem, "inertia_kg_m2")
        return self


@record
class InertiaStepEvent(_Event):
    """The vehicle's principal moments multiplied by ``inertia_scale`` (mass and CoM unchanged)."""

    REQUIRED: ClassVar[tuple[str, ...]] = ("t_s", "inertia_scale")

    type: Literal["inertia_step"] = "inertia_step"
    t_s: Num(**TIME) = 1.0
    inertia_scale: Vec3(ge=1e-3, le=1e3) = (1.0, 1.0, 1.0)


@record
class RotorLossEvent(_Event):
    """Rotor ``rotor`` loses ``fraction`` of its thrust (and of its reaction torque): the actuator's
    gain is scaled by 1 − fraction."""

    REQUIRED: ClassVar[tuple[str, ...]] = ("t_s", "rotor", "fraction")

    type: Literal["rotor_loss"] = "rotor_loss"
    t_s: Num(**TIME) = 1.0
    rotor: Choice(*ROTORS) = "rotor1"
    fraction: Num(ge=0, le=1) = 0.2


@record
class GyroBiasStepEvent(_Event):
    """The gyro's bias jumps by ``bias_rad_s`` (needs ``sensors: {type: realistic}`` with the gyro on)."""

    REQUIRED: ClassVar[tuple[str, ...]] = ("t_s", "bias_rad_s")

    type: Literal["gyro_bias_step"] = "gyro_bias_step"
    t_s: Num(**TIME) = 1.0
    bias_rad_s: Vec3(ge=-100, le=100) = (0.0, 0.0, 0.0)


EVENT_TYPES = (PayloadEvent, InertiaStepEvent, RotorLossEvent, GyroBiasStepEvent)
EventSection = TaggedUnion(EVENT_TYPES)


def _event_list(value: Any) -> Any:
    if value is None:
        return ()
    if isinstance(value, (list, tuple)):
        if len(value) > MAX_EVENTS:
            raise fail(f"at most {MAX_EVENTS} events, got {len(value)}")
        return tuple(value)
    raise fail(f"expected a list of events (each a mapping with a type:), got {type(value).__name__} {short(value)}")


def _time_order(events: tuple) -> tuple:
    for i in range(1, len(events)):
        if events[i].t_s < events[i - 1].t_s:
            raise fail(f"events must be in time order: t_s {events[i].t_s:g} is before {events[i - 1].t_s:g}", f"[{i}].t_s")
    return events


EventList = Annotated[tuple[EventSection, ...],
                      BeforeValidator(_event_list, json_schema_input_type=Optional[list[EventSection]]),
                      AfterValidator(_time_order)]


def realism_problem(scenario: Any) -> tuple[str, str] | None:
    """Cross-field checks of the realism sections, as (dotted path, message), or None."""
    sensors = scenario.sensors
    gyro_on = getattr(sensors, "type", "identity") == "realistic" and sensors.gyro.enabled
    for i, e in enumerate(scenario.events):
        if e.type == "gyro_bias_step" and not gyro_on:
            return (f"events[{i}].type", "a gyro bias step needs sensors: {type: realistic} with the gyro enabled")
        if e.t_s >= scenario.simulation.duration_s:
            return (f"events[{i}].t_s", f"{e.t_s:g} s is not inside the flight (duration {scenario.simulation.duration_s:g} s)")
        # The flight flies whole control periods: an event in the last, unflown fraction of
        # duration_s would never be applied (sim/plant_io.py applies those due before a period's end).
        dt = scenario.control_dt_s
        periods = scenario.control_updates
        if e.t_s >= (periods - 1e-9) * dt:
            return (f"events[{i}].t_s", f"{e.t_s:g} s is after the last control period the flight flies ({periods:,} periods "
                                        f"of {dt:g} s end at {periods * dt:g} s; duration {scenario.simulation.duration_s:g} s)")
    return event_vehicle_problem(scenario)


def event_vehicle_problem(scenario: Any) -> tuple[str, str] | None:
    """The events against the vehicle they act on: every mass-property event is applied, in
    order, to the true vehicle the scenario describes, with the flight's own arithmetic
    (quadadapt.events.plant), and the body after each must be one the model handles (mass and
    principal moments within the schema's bounds, the triangle inequalities), so that a flight
    never finds out mid-air."""
    if not any(e.type in ("payload", "inertia_step") for e in scenario.events):
        return None
    from quadadapt.config.schema import INERTIA, MASS, MIN_INERTIA_KG_M2, MIN_MASS_KG
    from quadadapt.errors import ParameterError
    from quadadapt.events import plant as event_plant
    from quadadapt.plant.vehicle import check_inertia_tensor

    nominal, perturbation = scenario.nominal(), scenario.perturbation()
    props = event_plant.MassProperties(float(perturbation.mass(nominal)), np.array(perturbation.com_offset_m, dtype=float),
                                       np.array(perturbation.inertia_tensor(nominal), dtype=float))
    for i, e in enumerate(scenario.events):
        if e.type == "payload":
            sign = 1 if e.action == "attach" else -1
            remaining = props.mass_kg + sign * e.mass_kg
            if remaining < MIN_MASS_KG:
                return (f"events[{i}].mass_kg", f"dropping {e.mass_kg:g} kg at t = {e.t_s:g} s from a vehicle of "
                                                f"{props.mass_kg:.6g} kg leaves {remaining:.6g} kg (at least {MIN_MASS_KG:g} kg "
                                                "must remain); a drop removes a payload the vehicle carries: attach it "
                                                "first, or lighten the drop")
            what = f"the payload {e.action} at t = {e.t_s:g} s"
            try:
                props = event_plant.with_payload(props, e.mass_kg, e.com_m, e.inertia_kg_m2, sign)
            except (ParameterError, ValueError, np.linalg.LinAlgError) as exc:
                props, failed = None, str(exc).split(": ", 2)[-1]
            key = f"events[{i}]"
        elif e.type == "inertia_step":
            what = f"the inertia step at t = {e.t_s:g} s"
            try:
                props = event_plant.with_inertia_scale(props, e.inertia_scale)
            except (ParameterError, ValueError, np.linalg.LinAlgError) as exc:
                props, failed = None, str(exc).split(": ", 2)[-1]
            key = f"events[{i}].inertia_scale"
        else:
            continue
        problem = f"leaves no rigid body: {failed}" if props is None else event_plant.body_problem(
            props, MIN_MASS_KG, MASS["le"], MIN_INERTIA_KG_M2, INERTIA["le"])
        if problem is None:
            try:
                check_inertia_tensor(props.inertia_kg_m2, "events")
            except ParameterError as exc:
                problem = "leaves no rigid body: " + str(exc).partition(": ")[2]
        if problem is not None:
            return (key, f"{what} {problem}")
    return None


def has_realism(scenario: Any) -> bool:
    """Does the scenario ask for anything beyond today's perfect-state, still-air, fixed plant?"""
    return (getattr(scenario.sensors, "type", "identity") != "identity" or scenario.actuation.delay_periods > 0
            or not scenario.wind.calm or bool(scenario.events))
