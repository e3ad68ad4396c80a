"""Scenario files: strict YAML → frozen, validated dataclasses → the objects a flight needs.

Every key is known (an unknown one is an error with a "did you mean" suggestion), every value is
type- and range-checked, and every error is one line naming the field. Defaults are documented in
the README's schema table and written out in full to each run folder (``scenario.yaml``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from quadadapt.estimators.paper import LAWS
from quadadapt.errors import ParameterError, ScenarioError
from quadadapt.control.reference import Trajectory, YawProfile
from quadadapt.plant.vehicle import INTEGRATORS, Perturbation, RotorParams, VehicleParams, check_inertia_tensor

# ---------------------------------------------------------------------------- field kinds
_NUM, _INT, _BOOL, _STR, _VEC3, _SECTION = "number", "integer", "boolean", "string", "vec3", "section"


def _f(default, kind, *, gt=None, ge=None, le=None, lt=None, choices=None, optional=False, cls=None, doc=""):
    meta = dict(kind=kind, gt=gt, ge=ge, le=le, lt=lt, choices=choices, optional=optional, cls=cls, doc=doc)
    if cls is not None and not optional:
        return field(default_factory=cls, metadata=meta)
    return field(default=default, metadata=meta)


def num(default, **kw):
    return _f(default, _NUM, **kw)


def vec3(default, **kw):
    return _f(default, _VEC3, **kw)


def section(cls, **kw):
    return _f(None, _SECTION, cls=cls, **kw)


def _fail(path: str, message: str) -> ScenarioError:
    return ScenarioError(f"{path}: {message}")


def _check_range(path: str, value: float, meta: dict) -> None:
    for key, ok, word in (
        ("gt", lambda v, b: v > b, ">"),
        ("ge", lambda v, b: v >= b, ">="),
        ("lt", lambda v, b: v < b, "<"),
        ("le", lambda v, b: v <= b, "<="),
    ):
        bound = meta[key]
        if bound is not None and not ok(value, bound):
            raise _fail(path, f"must be {word} {bound}, got {value!r}")


def _as_number(path: str, raw: Any) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise _fail(path, f"expected a number, got {type(raw).__name__} {raw!r}")
    if not math.isfinite(raw):
        raise _fail(path, f"must be finite, got {raw!r}")
    return float(raw)


def _convert(path: str, raw: Any, meta: dict):
    kind = meta["kind"]
    if raw is None:
        if meta["optional"]:
            return None
        raise _fail(path, "may not be empty")
    if kind == _NUM:
        value = _as_number(path, raw)
        _check_range(path, value, meta)
        return value
    if kind == _INT:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise _fail(path, f"expected an integer, got {type(raw).__name__} {raw!r}")
        _check_range(path, raw, meta)
        return raw
    if kind == _BOOL:
        if not isinstance(raw, bool):
            raise _fail(path, f"expected true or false, got {type(raw).__name__} {raw!r}")
        return raw
    if kind == _STR:
        if not isinstance(raw, str):
            raise _fail(path, f"expected a string, got {type(raw).__name__} {raw!r}")
        if meta["choices"] is not None and raw not in meta["choices"]:
            hint = difflib.get_close_matches(raw, meta["choices"], n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise _fail(path, f"must be one of {list(meta['choices'])}, got {raw!r}{extra}")
        return raw
    if kind == _VEC3:
        items = [raw] * 3 if isinstance(raw, (int, float)) and not isinstance(raw, bool) else raw
        if not isinstance(items, list) or len(items) != 3:
            raise _fail(path, f"expected a number or a list of 3 numbers, got {raw!r}")
        values = tuple(_as_number(f"{path}[{i}]", x) for i, x in enumerate(items))
        for i, v in enumerate(values):
            _check_range(f"{path}[{i}]", v, meta)
        return values
    if kind == _SECTION:
        return parse_section(meta["cls"], raw, path)
    raise AssertionError(kind)


def parse_section(cls, raw: Any, path: str):
    """Build dataclass ``cls`` from a YAML mapping, strictly."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise _fail(path, f"expected a mapping of keys to values, got {type(raw).__name__} {raw!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.metadata}
    for key in raw:
        if key not in fields:
            hint = difflib.get_close_matches(str(key), list(fields), n=1, cutoff=0.6)
            extra = f"; did you mean {hint[0]!r}?" if hint else f"; known keys: {', '.join(fields)}"
            raise _fail(f"{path}.{key}" if path else str(key), f"unknown key{extra}")
    used_by = getattr(cls, "USED_BY", None)
    if used_by is not None:
        # Keys that only some variants read (say, motor lag for ideal rotors) are errors where
        # they would be ignored, rather than silently unused.
        selector, table = used_by
        chosen = raw.get(selector, fields[selector].default)
        if chosen in table:
            for key in raw:
                if key != selector and key not in table[chosen]:
                    where = f"{path}.{key}" if path else str(key)
                    uses = ", ".join(table[chosen]) or "no other keys"
                    raise _fail(where, f"not used by {selector} {chosen!r} (it uses {uses})")
    values = {}
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name in raw:
            values[name] = _convert(sub, raw[name], f.metadata)
        elif f.metadata["kind"] == _SECTION and not f.metadata["optional"]:
            values[name] = parse_section(f.metadata["cls"], None, sub)
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        check(path)
    return obj


def to_plain(obj) -> Any:
    """A dataclass tree as plain YAML/JSON-ready values (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        names = [f.name for f in dataclasses.fields(obj) if f.metadata]
        used_by = getattr(obj, "USED_BY", None)
        if used_by is not None:  # only the keys its variant reads, so the output loads back
            selector, table = used_by
            keep = {selector, *table.get(getattr(obj, selector), names)}
            names = [n for n in names if n in keep]
        return {n: to_plain(getattr(obj, n)) for n in names}
    if isinstance(obj, tuple):
        return [to_plain(x) for x in obj]
    return obj


# ---------------------------------------------------------------------------- schema
_TABLE1 = VehicleParams()
# adaptive: Theorem 3.1. fixed-nominal: the same controller with the estimates frozen at their
# initial values (the nominal, wrong inertia by default). fixed-true: frozen at the true values
# read from the compiled model (the best this controller structure can do with known inertia).
VARIANTS = ("adaptive", "fixed-nominal", "fixed-true")


@dataclass(frozen=True)
class NominalSection:
    """The vehicle the controller believes in (default: paper Table 1)."""

    mass_kg: float = num(_TABLE1.mass_kg, gt=0)
    gravity_m_s2: float = num(_TABLE1.gravity_m_s2, gt=0)
    drag_kt_n_s_m: float = num(_TABLE1.drag_kt_n_s_m, ge=0)
    arm_length_m: float = num(_TABLE1.arm_length_m, gt=0)
    rotor_drag_factor_d: float = num(_TABLE1.rotor_drag_factor_d, gt=0)
    thrust_factor_b: float = num(_TABLE1.thrust_factor_b, gt=0)
    inertia_kg_m2: tuple = vec3(_TABLE1.inertia_kg_m2, gt=0)


@dataclass(frozen=True)
class PerturbationSection:
    """How the simulated vehicle differs from the nominal one."""

    inertia_scale: tuple = vec3((1.0, 1.0, 1.0), gt=0)
    inertia_kg_m2: tuple | None = vec3(None, gt=0, optional=True)
    products_kg_m2: tuple = vec3((0.0, 0.0, 0.0))
    com_offset_m: tuple = vec3((0.0, 0.0, 0.0))
    mass_scale: float = num(1.0, gt=0)
    mass_kg: float | None = num(None, gt=0, optional=True)


@dataclass(frozen=True)
class VehicleSection:
    nominal: NominalSection = section(NominalSection)
    perturbation: PerturbationSection = section(PerturbationSection)


@dataclass(frozen=True)
class RotorsSection:
    USED_BY = ("mode", {"ideal": (), "limited": ("thrust_to_weight", "f_max_n", "tau_m_s")})

    mode: str = _f("limited", _STR, choices=("ideal", "limited"))
    thrust_to_weight: float = num(2.5, gt=1)
    f_max_n: float | None = num(None, gt=0, optional=True)
    tau_m_s: float = num(0.02, ge=0)


@dataclass(frozen=True)
class FilterSection:
    wn_rad_s: float = num(40.0, gt=0)
    zeta: float = num(1.0, gt=0)


@dataclass(frozen=True)
class EstimateSection:
    """Initial estimates; empty = the nominal vehicle's inertia and W1."""

    inertia_kg_m2: tuple | None = vec3(None, gt=0, optional=True)
    w1: tuple | None = vec3(None, optional=True)


@dataclass(frozen=True)
class ProjectionSection:
    enabled: bool = _f(True, _BOOL)
    inertia_min_scale: float = num(0.25, gt=0)
    inertia_max_scale: float = num(4.0, gt=0)
    w1_bound: float = num(1.0, gt=0)

    def check(self, path: str) -> None:
        if not self.inertia_max_scale > self.inertia_min_scale:
            raise _fail(f"{path}.inertia_max_scale", f"must exceed inertia_min_scale ({self.inertia_min_scale})")


@dataclass(frozen=True)
class ControllerSection:
    kp: tuple = vec3((4.0, 4.0, 6.0), gt=0)
    kd: tuple = vec3((3.0, 3.0, 4.0), gt=0)
    k_eta: tuple = vec3((8.0, 8.0, 6.0), gt=0)
    angle_filter: FilterSection = section(FilterSection)
    rate_filter: FilterSection = section(FilterSection)
    alpha: float = num(30.0, gt=0)
    gamma1: float = num(0.1, gt=0)
    gamma2: float = num(0.01, gt=0)
    law: str = _f("corrected", _STR, choices=LAWS)
    variant: str = _f("adaptive", _STR, choices=VARIANTS)
    pause_on_saturation: bool = _f(True, _BOOL)
    tilt_limit_deg: float | None = num(None, gt=0, lt=90, optional=True)
    initial_estimate: EstimateSection = section(EstimateSection)
    projection: ProjectionSection = section(ProjectionSection)


@dataclass(frozen=True)
class YawSection:
    USED_BY = ("type", {"constant": ("value_rad",), "sine": ("value_rad", "amplitude_rad", "period_s"),
                        "rate": ("value_rad", "rate_rad_s")})

    type: str = _f("constant", _STR, choices=("constant", "sine", "rate"))
    value_rad: float = num(0.0)
    amplitude_rad: float = num(0.0)
    period_s: float = num(5.0, gt=0)
    rate_rad_s: float = num(0.0)


_TRAJECTORY_KEYS = {
    "hover": ("center_m",),
    "step": ("center_m", "step_m", "step_time_s"),
    "circle": ("center_m", "radius_m", "period_s"),
    "helix": ("center_m", "radius_m", "period_s", "climb_rate_m_s"),
    "lissajous": ("center_m", "amplitude_m", "frequency_hz", "phase_rad"),
    "figure8": ("center_m", "amplitude_m", "period_s"),
}


@dataclass(frozen=True)
class TrajectorySection:
    USED_BY = ("type", {k: (*v, "yaw") for k, v in _TRAJECTORY_KEYS.items()})

    type: str = _f("hover", _STR, choices=tuple(_TRAJECTORY_KEYS))
    center_m: tuple = vec3((0.0, 0.0, 1.0))
    step_m: tuple = vec3((0.0, 0.0, 0.0))
    step_time_s: float = num(1.0, ge=0)
    radius_m: float = num(1.0, gt=0)
    period_s: float = num(5.0, gt=0)
    climb_rate_m_s: float = num(0.0)
    amplitude_m: tuple = vec3((0.0, 0.0, 0.0))
    frequency_hz: tuple = vec3((0.0, 0.0, 0.0), ge=0)
    phase_rad: tuple = vec3((0.0, 0.0, 0.0))
    yaw: YawSection = section(YawSection)


@dataclass(frozen=True)
class InitialStateSection:
    """Empty position/velocity = the trajectory's at t = 0; attitude ``trajectory`` = the
    attitude the outer loop asks for at t = 0 (a start consistent with the reference)."""

    position_m: tuple | None = vec3(None, optional=True)
    velocity_m_s: tuple | None = vec3(None, optional=True)
    attitude: str = _f("trajectory", _STR, choices=("trajectory", "level", "euler"))
    euler_rad: tuple = vec3((0.0, 0.0, 0.0))
    body_rates_rad_s: tuple = vec3((0.0, 0.0, 0.0))
    random_body_rates_rad_s: float = num(0.0, ge=0)


@dataclass(frozen=True)
class SimulationSection:
    integrator: str = _f("rk4", _STR, choices=tuple(INTEGRATORS))
    timestep_s: float = num(2e-4, gt=0, le=0.01)
    control_rate_hz: float = num(1000.0, gt=0)
    duration_s: float = num(10.0, gt=0)
    max_position_error_m: float = num(5.0, gt=0)
    max_body_rate_rad_s: float = num(60.0, gt=0)
    max_tilt_deg: float = num(85.0, gt=0, le=180)


@dataclass(frozen=True)
class LoggingSection:
    rate_hz: float = num(100.0, gt=0)
    rerun: bool = _f(True, _BOOL)


@dataclass(frozen=True)
class Bound:
    """Limits on a summary metric; per-axis metrics take one number or three."""

    max: tuple | None = vec3(None, optional=True)
    min: tuple | None = vec3(None, optional=True)

    def check(self, path: str) -> None:
        if self.max is None and self.min is None:
            raise _fail(path, "give max, min, or both")


@dataclass(frozen=True)
class ExpectSection:
    """What must hold. Each given bound becomes one named expectation in the summary."""

    diverged: bool = _f(False, _BOOL, doc="expected divergence status (default: it must not diverge)")
    inertia_error_pct: Bound | None = _f(None, _SECTION, cls=Bound, optional=True)
    position_rmse_m: Bound | None = _f(None, _SECTION, cls=Bound, optional=True)
    position_error_final_m: Bound | None = _f(None, _SECTION, cls=Bound, optional=True)
    rate_error_rms_rad_s: Bound | None = _f(None, _SECTION, cls=Bound, optional=True)
    saturated_fraction: Bound | None = _f(None, _SECTION, cls=Bound, optional=True)
    w1_error: Bound | None = _f(None, _SECTION, cls=Bound, optional=True)


@dataclass(frozen=True)
class Scenario:
    name: str = _f("scenario", _STR)
    description: str = _f("", _STR)
    seed: int = _f(0, _INT, ge=0)
    vehicle: VehicleSection = section(VehicleSection)
    rotors: RotorsSection = section(RotorsSection)
    controller: ControllerSection = section(ControllerSection)
    trajectory: TrajectorySection = section(TrajectorySection)
    initial_state: InitialStateSection = section(InitialStateSection)
    simulation: SimulationSection = section(SimulationSection)
    logging: LoggingSection = section(LoggingSection)
    expect: ExpectSection = section(ExpectSection)

    # ------------------------------------------------------------------ domain objects
    def nominal(self) -> VehicleParams:
        n = self.vehicle.nominal
        return VehicleParams(**to_plain(n))

    def perturbation(self) -> Perturbation:
        return Perturbation(**to_plain(self.vehicle.perturbation))

    def rotor_params(self) -> RotorParams:
        return RotorParams(**to_plain(self.rotors))

    def trajectory_fn(self) -> Trajectory:
        t = self.trajectory
        kwargs = {k: getattr(t, k) for k in _TRAJECTORY_KEYS[t.type]}
        y = self.trajectory.yaw
        return Trajectory(type=t.type, yaw=YawProfile(**to_plain(y)), **kwargs)

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.simulation.control_rate_hz

    @property
    def steps_per_control(self) -> int:
        return int(round(self.control_dt_s / self.simulation.timestep_s))

    @property
    def controls_per_log(self) -> int:
        return max(1, int(round(self.simulation.control_rate_hz / self.logging.rate_hz)))

    def with_variant(self, variant: str) -> Scenario:
        """The same scenario flown by another controller variant (for baselines)."""
        controller = dataclasses.replace(self.controller, variant=variant)
        return dataclasses.replace(self, controller=controller)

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
    def check(self, path: str) -> None:
        """Checks that need more than one field (``path`` is the file's prefix)."""
        sim = self.simulation
        steps = sim.timestep_s * self.steps_per_control
        if self.steps_per_control < 1 or abs(steps - self.control_dt_s) > 1e-9 * self.control_dt_s:
            raise _fail(
                "simulation.control_rate_hz",
                f"the control period {self.control_dt_s:.6g} s must be a whole number of physics steps "
                f"of {sim.timestep_s:.6g} s",
            )
        log_ratio = sim.control_rate_hz / self.logging.rate_hz
        if self.logging.rate_hz > sim.control_rate_hz or abs(log_ratio - round(log_ratio)) > 1e-9:
            raise _fail("logging.rate_hz", f"must divide the control rate {sim.control_rate_hz:g} Hz, got {self.logging.rate_hz:g}")
        try:
            self.rotor_params()
            tensor = self.perturbation().inertia_tensor(self.nominal())
            check_inertia_tensor(tensor, "vehicle.perturbation.inertia_kg_m2")
        except ParameterError as exc:
            raise ScenarioError(str(exc)) from None
        # Forward-Euler stability of the discrete rate loop: e ← (1 − α·Δt·Î/I)·e (SPEC §4.4).
        _, w2 = self.initial_estimates()
        true_diag = np.diag(tensor)
        loop_gain = float(np.max(self.controller.alpha * self.control_dt_s * w2 / true_diag))
        if loop_gain >= 2.0:
            need_hz = self.controller.alpha * float(np.max(w2 / true_diag)) / 2.0
            raise _fail(
                "controller.alpha",
                f"α·Δt·Î/I = {loop_gain:.3g} >= 2: the discrete rate loop is unstable at "
                f"{sim.control_rate_hz:g} Hz; raise simulation.control_rate_hz above {need_hz:.0f} Hz or lower alpha",
            )

    def stability_warnings(self) -> list[str]:
        """Conditions that are legal but likely to go wrong."""
        warnings = []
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


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raise :class:`ScenarioError` with a one-line message."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ScenarioError(f"{path}: not valid YAML{where}: {problem}") from None
    if raw is None:
        raw = {}
    if isinstance(raw, dict) and "name" not in raw:
        raw = {"name": path.stem, **raw}
    return parse_scenario(raw, source=str(path))


def parse_scenario(raw: Any, source: str = "scenario") -> Scenario:
    try:
        return parse_section(Scenario, raw, "")
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def dump_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario (every default written out) as YAML."""
    return yaml.safe_dump(to_plain(scenario), sort_keys=False)
