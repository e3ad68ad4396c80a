"""``quadadapt benchmark [SUITE]``: the online inertia-identification benchmark.

A suite file (``benchmarks/standard.yaml`` is the shipped one) names a base scenario, *paths*
and *conditions* (each a named mapping of scenario overrides, merged into the base in that
order: a new condition is one entry), *seeds* (each flight of a case differs in ``seed`` and
``initial_state.random_body_rates_rad_s``) and the *estimators*. Every flight of a case carries
every estimator in the shadow role while the paper's law flies the vehicle (so all estimators
see identical flights; the paper's law is scored as the control-role entry ``paper``), each
case and seed is flown once more by the ``fixed-true`` baseline (the same controller knowing the
true inertia) for the tracking cost, and once more per ``control_role`` estimator with that
estimator promoted to the control role (``controller.estimator: NAME``), for the closed-loop
tables: position and rate-error RMS as ratios to the baseline of the same case and seed. The
suite's ``first`` names the estimator row shown first (default ``paper``); its
``quick.seeds_per_condition`` cuts a condition to fewer seeds in ``--quick``.

``--base NAME|FILE`` flies a suite on another scenario (a shipped one by name): the base gives
the vehicle and the controller, a path's trajectory replaces the base's, and with
``scale: {reference: MODEL}`` the suite's sizes (payload mass and inertia, CoM offsets, the
estimators' absolute torque weights; path sizes with ``paths: arm``) are multiplied by the base
vehicle's over the reference's (ratios of 1.0 exactly on the reference itself).

Flights are grouped into batches of flights that share what one ``mujoco.batch`` must share
(:func:`quadadapt.sim.batch.check_batchable`), cut into chunks of ``chunk_size``, and flown in
this process or as Dask tasks; the chunks do not depend on where they run, so the scoreboard is
the same locally and on Dask. Scores are computed by :mod:`quadadapt.results.scores` from the
per-flight summaries and error series. Output folder::

    scoreboard.json   every score, per case and estimator, and the overall numbers
    scoreboard.md     the results tables (the closed-loop ones among them)
    scoreboard.csv    one row per case and estimator (with its closed-loop numbers where it steered)
    report.html       the result on one self-contained page: the headline (overall rows, best
                      estimator per condition), the figures, the tables (sortable)
    figures/          errors.png (error against time, every case as small multiples, one line
                      per estimator), heatmap.png (case x estimator)
    suite.yaml        the suite as resolved (after --quick and --estimators)
    flights/NAME/     summary.json and scenario.yaml of every flight (quadadapt compare reads them)

The folder is written whole and renamed into place, replacing an earlier benchmark folder (one
with quadadapt's marker, :mod:`quadadapt.results.outputs`); any other existing folder is refused
before anything flies. The scores are computed from the summaries and error series already in
memory, and the scoreboard files written first; then the figures are drawn in a forked worker
process while this one writes the flight folders (on Linux with a second CPU; elsewhere after
them, in this process: :class:`FigureWorker`); without matplotlib
(``pip install 'quadadapt[figures]'``) the figures are left out with a note and the scores and the
report kept. After the flying, a bar on a terminal shows the remaining steps.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import difflib
import json
import multiprocessing
import os
import signal
import sys
import time
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import BeforeValidator, TypeAdapter, ValidationError

from quadadapt.campaign.sweep import FlightBar, ScenarioYaml, _write_flight
from quadadapt.config.fields import Choice, Int, Num, SafeName, Section, Str, fail, record, render, short
from quadadapt.config.loading import read_yaml
from quadadapt.config.schema import MAX_ESTIMATORS, MODELS, _Record, parse_scenario, to_plain
from quadadapt.config.sweepfile import MAX_FLIGHTS
from quadadapt.errors import ScenarioError
from quadadapt.results.outputs import building_folder, keep_earlier
from quadadapt.results import scores
from quadadapt.results.report import best_closed_loop, loop_cell

SERIES_HZ = 10.0  # error-against-time series kept per flight (figures, re-convergence)


def suite_dir() -> Path:
    """Folder of the shipped suites (package data ``quadadapt.benchmarks``; in a checkout whose
    installed mapping points elsewhere, the repository's ``benchmarks/``)."""
    try:
        return Path(str(resources.files("quadadapt.benchmarks")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent.parent / "benchmarks"


def find_suite(name_or_path: str | None) -> Path:
    if name_or_path is None:
        return suite_dir() / "standard.yaml"
    path = Path(name_or_path)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return path
    return suite_dir() / f"{name_or_path}.yaml"


# ---------------------------------------------------------------------------- the suite file
def _mapping(what: str):
    def check(value: Any) -> Any:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise fail(f"expected a mapping{what}, got {type(value).__name__} {short(value)}")
        return value

    return check


def _named_overrides(value: Any) -> Any:
    if not isinstance(value, dict) or not value:
        raise fail("expected a non-empty mapping of names to scenario overrides")
    for k, v in value.items():
        if not isinstance(v, dict):
            raise fail(f"expected a mapping of scenario overrides, got {type(v).__name__} {short(v)}", str(k))
    return value


def _base(value: Any) -> Any:
    if not isinstance(value, (str, dict)):
        raise fail(f"expected a scenario file (relative to the suite file) or a scenario mapping, got {short(value)}")
    return value


def _estimator_entries(value: Any) -> Any:
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(e, (str, dict)) for e in value):
        raise fail("expected a list of estimators: names (rls, iv, ...), module:Class, or scenario estimator entries")
    return value


@record
class SeedsSection(_Record):
    count: Int(ge=1, le=10_000) = 10
    first: Int(ge=0, le=2**62) = 0
    random_body_rates_rad_s: tuple[Num(ge=0, le=100), Num(ge=0, le=100)] = (0.1, 0.5)  # spread over the seeds


@record
class QuickSection(_Record):
    seeds: Int(ge=1, le=10_000) = 3
    duration_s: Num(gt=0, le=1e5) = 2.0
    # conditions flown with fewer seeds in --quick (at most ``seeds``): condition name -> seeds
    seeds_per_condition: dict[SafeName, Int(ge=1, le=10_000)] = dataclasses.field(default_factory=dict)


@record
class ScaleSection(_Record):
    """How the suite's sizes follow the base vehicle: they are written for the vehicle model
    ``reference`` and scale by the base's nominal mass, arm length and hover torque scale
    m·g·arm over the reference's (None: every number as written, on every base)."""

    reference: Choice(*MODELS) | None = None
    # path sizes: "fixed" keeps them as written (a path's tilt follows amplitude x frequency^2,
    # not the vehicle's size), "arm" scales amplitudes and radii by the arm-length ratio
    paths: Choice("fixed", "arm") = "fixed"


@record
class SuiteFile(_Record):
    """A benchmark suite: base x paths x conditions x seeds, and the estimators."""

    name: SafeName | None = None
    description: Str(10_000) = ""
    base: Annotated[Any, BeforeValidator(_base)] = dataclasses.field(default_factory=dict)
    overrides: Annotated[dict[str, Any], BeforeValidator(_mapping(" of scenario keys to values"))] = dataclasses.field(default_factory=dict)
    paths: Annotated[dict[SafeName, dict[str, Any]], BeforeValidator(_named_overrides)] = dataclasses.field(default_factory=dict)
    conditions: Annotated[dict[SafeName, dict[str, Any]], BeforeValidator(_named_overrides)] = dataclasses.field(default_factory=dict)
    seeds: Section(SeedsSection) = dataclasses.field(default_factory=SeedsSection)
    scale: Section(ScaleSection) = dataclasses.field(default_factory=ScaleSection)
    estimators: Annotated[list, BeforeValidator(_estimator_entries)] = dataclasses.field(default_factory=list)
    # the estimator row shown first (tables, overall, report): paper or an estimator's name;
    # None: paper, then the estimators in their order
    first: SafeName | None = None
    # estimators flown again in the control role (controller.estimator promotes them), scored for
    # tracking against the baseline; None: the suite's rls, iv and composite entries (and first)
    control_role: list[SafeName] | None = None
    baseline: Choice("fixed-true", "none") = "fixed-true"
    quick: Section(QuickSection) = dataclasses.field(default_factory=QuickSection)
    chunk_size: Int(ge=1, le=100_000) = 50
    threads: Int(ge=1, le=1024) = 1


_SUITE = TypeAdapter(SuiteFile)


# Keys that say which kind a mapping is: a mapping that names another kind than the base's
# replaces it whole (sensors, a trajectory's yaw; ideal rotors over limited ones), because
# another kind has other keys; the same kind merges.
KIND_KEYS = ("type", "mode")


def _merge(base: dict, extra: dict) -> dict:
    """``extra`` over ``base``, mapping by mapping (:data:`KIND_KEYS`: another kind replaces)."""
    out = copy.deepcopy(base)
    for key, value in extra.items():
        nested = isinstance(value, dict) and isinstance(out.get(key), dict) \
            and not any(k in value and value[k] != out[key].get(k) for k in KIND_KEYS)
        out[key] = _merge(out[key], value) if nested else copy.deepcopy(value)
    return out


# ---------------------------------------------------------------------------- sizes per base
# Trajectory keys that are lengths (m) or speeds (m/s) and scale with the path scale.
PATH_LENGTH_KEYS = ("amplitude_m", "radius_m", "step_m", "max_amplitude_m", "climb_rate_m_s")
# Zoo estimator options that are absolute torques (N·m), scaled with m·g·arm wherever an entry
# type's scenario section has them (today rls's and iv's row_std_nm; the zoo's bias_prior_std_nm,
# composite's pe_floor_nm and concurrent's floor_nm are constructor defaults the schema does not
# expose yet, and are scaled as soon as it does).
TORQUE_OPTIONS = ("row_std_nm", "bias_prior_std_nm", "pe_floor_nm", "floor_nm")


def torque_keys(type_name: Any) -> tuple[str, ...]:
    """The :data:`TORQUE_OPTIONS` the scenario section of estimator type ``type_name`` has."""
    from quadadapt.config.schema import ESTIMATOR_TYPES

    for section in ESTIMATOR_TYPES:
        if section.__dataclass_fields__["type"].default == type_name and type_name != "custom":
            return tuple(k for k in TORQUE_OPTIONS if k in section.__dataclass_fields__)
    return ()


@dataclasses.dataclass(frozen=True)
class Scales:
    """Base over reference: nominal mass, arm length, and hover torque scale m·g·arm (1.0
    exactly where the base is the reference vehicle, so its numbers stay as written)."""

    reference: str | None
    mass: float = 1.0
    length: float = 1.0
    torque: float = 1.0
    paths: float = 1.0

    @property
    def identity(self) -> bool:
        return self.mass == 1.0 and self.length == 1.0 and self.torque == 1.0 and self.paths == 1.0


def base_scales(scale: ScaleSection, base: dict, source: str = "base") -> Scales:
    """The ratios of the base's nominal vehicle (its ``vehicle`` section) to ``scale.reference``;
    a bad vehicle is one line starting with ``source``."""
    if scale.reference is None:
        return Scales(None)
    own = parse_scenario({"vehicle": base.get("vehicle", {})}, source=source).nominal()
    ref = parse_scenario({"vehicle": {"model": scale.reference}}).nominal()
    # x / x is 1.0 exactly: on the reference vehicle every number stays as written, bit for bit
    mass, length = own.mass_kg / ref.mass_kg, own.arm_length_m / ref.arm_length_m
    torque = (own.mass_kg * own.gravity_m_s2 * own.arm_length_m) / (ref.mass_kg * ref.gravity_m_s2 * ref.arm_length_m)
    return Scales(scale.reference, mass, length, torque, length if scale.paths == "arm" else 1.0)


def _times(value: Any, k: float) -> Any:
    if isinstance(value, bool) or k == 1.0:
        return value
    if isinstance(value, (int, float)):
        return value * k
    if isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return [v * k for v in value]
    return value  # not a number: the scenario's check reports it as written


def scale_path(over: dict, s: Scales) -> dict:
    """A path's overrides with its trajectory's lengths times ``s.paths`` (the centre, an
    altitude, stays)."""
    traj = over.get("trajectory")
    if s.paths == 1.0 or not isinstance(traj, dict):
        return over
    out = copy.deepcopy(over)
    for key in PATH_LENGTH_KEYS:
        if key in traj:
            out["trajectory"][key] = _times(traj[key], s.paths)
    return out


def scale_condition(over: dict, s: Scales) -> dict:
    """A condition's overrides with its sizes scaled to the base: the CoM offset and a payload's
    CoM by the arm length, a payload's mass by the mass, its inertia by mass·arm²."""
    if s.identity:
        return over
    out = copy.deepcopy(over)
    pert = out.get("vehicle", {}).get("perturbation") if isinstance(out.get("vehicle"), dict) else None
    if isinstance(pert, dict) and "com_offset_m" in pert:
        pert["com_offset_m"] = _times(pert["com_offset_m"], s.length)
    for event in out.get("events", []) if isinstance(out.get("events"), list) else []:
        if isinstance(event, dict) and event.get("type") == "payload":
            for key, k in (("mass_kg", s.mass), ("inertia_kg_m2", s.mass * s.length**2), ("com_m", s.length)):
                if key in event:
                    event[key] = _times(event[key], k)
    return out


def scale_estimators(entries: list[dict], s: Scales) -> list[dict]:
    """Estimator entries with their absolute torque options (:func:`torque_keys`, given or the
    zoo's default) times the torque scale m·g·arm; a user's class is left as given."""
    if s.torque == 1.0:
        return entries
    out = []
    for e in entries:
        e = copy.deepcopy(e)
        for key in torque_keys(e.get("type")):
            if key not in e:
                e[key] = getattr(parse_scenario({"estimators": [{"type": e["type"]}]}).estimators[0], key)
            e[key] = _times(e[key], s.torque)
        out.append(e)
    return out


# Zoo options that are the paper's tracking-law gains (the composite law shares that law): an
# entry that leaves them out takes the base controller's, which are tuned to its vehicle.
CONTROLLER_GAINS = {"composite": ("gamma1", "gamma2")}


def follow_controller(entries: list[dict], base: dict) -> list[dict]:
    """Estimator entries with the tracking-law gains they leave out taken from ``base``'s
    controller (where it gives them)."""
    controller = base.get("controller") if isinstance(base.get("controller"), dict) else {}
    out = []
    for e in entries:
        e = copy.deepcopy(e)
        for key in CONTROLLER_GAINS.get(e.get("type"), ()):
            if key not in e and key in controller:
                e[key] = copy.deepcopy(controller[key])
        out.append(e)
    return out


def find_base(name_or_path: str) -> Path:
    """A base scenario given as a file, or a shipped scenario by name; an unknown name is one
    line with a close match and the shipped names."""
    from quadadapt.assets import find_scenario, shipped_scenarios

    path = find_scenario(name_or_path)
    if not path.is_file():
        shipped = list(shipped_scenarios())
        if Path(name_or_path).suffix or len(Path(name_or_path).parts) > 1:
            raise ScenarioError(f"--base: no such scenario file {name_or_path}")
        raise _unknown("--base", name_or_path, shipped, "scenario")
    return path


def _check_entry_types(entries: list[dict]) -> None:
    """Each suite entry's ``type`` one the scenario schema knows, or the schema's own line naming
    the entry (with its did-you-mean); the entries' other keys are checked with the flights."""
    probe = [{"type": e.get("type"), "name": f"entry{j}"} for j, e in enumerate(entries)]
    try:
        parse_scenario({"estimators": probe}, source="suite")
    except ScenarioError as exc:
        raise ScenarioError(str(exc).removeprefix("suite: ")) from None


def resolve_estimators(entries: list, chosen: list[str] | None = None) -> list[dict]:
    """Scenario ``estimators:`` entries from the suite's list, or from ``--estimators`` names:
    a name of a suite entry, a zoo type (``rls``: its defaults), or ``module:Class`` /
    ``file.py:Class`` (a user's class, entry type ``custom``). ``paper`` is always the control-role
    entry, so it is not listed here."""
    from quadadapt.estimators.zoo import ZOO

    def entry(item: Any) -> dict:
        if isinstance(item, dict):
            return copy.deepcopy(item)
        if ":" in item:
            return {"type": "custom", "name": item.rpartition(":")[2].lower(), "class_path": item}
        if item in ZOO:
            return {"type": item}
        raise ScenarioError(f"estimators: unknown estimator {item!r}; give a suite entry's name, one of "
                            f"{', '.join(sorted(ZOO))}, or module:Class")

    suite = [entry(e) for e in entries]
    by_name = {n: e for e in suite if isinstance(n := e.get("name", e.get("type")), str)}
    if chosen is None:
        out = suite
    else:
        out = [copy.deepcopy(by_name[c]) if c in by_name else entry(c) for c in chosen if c != "paper"]
    names = [e.get("name", e.get("type")) for e in out]
    seen: set = set()
    for n in names:
        key = n if isinstance(n, str) else repr(n)  # a malformed entry's name is refused by the scenario later
        if n == "paper" or key in seen:
            raise ScenarioError(f"estimators: {n!r} {'is the control-role entry' if n == 'paper' else 'is given twice'}; "
                                "give each estimator a unique name")
        seen.add(key)
    return out


@dataclasses.dataclass
class Suite:
    """A parsed suite and its flights (each a validated scenario, plain data for a chunk)."""

    file: SuiteFile
    name: str
    path: Path
    quick: bool
    estimators: list[dict]  # the scenario entries every flight carries
    resolved: dict  # the suite as resolved (suite.yaml)
    # {"name", "case", "path", "condition", "seed", "kind": flight|baseline|control, "raw"}; a
    # control-role flight also names its "estimator"
    flights: list[dict]
    control_role: list[str] = dataclasses.field(default_factory=list)  # estimators flown in the control role
    first: str | None = None  # the row shown first

    @property
    def cases(self) -> list[tuple[str, str]]:
        return [(p, c) for p in self.file.paths for c in self.file.conditions]

    @property
    def estimator_names(self) -> list[str]:
        """The estimator rows in their order: ``first`` (where set), then paper and the
        estimators in the suite's order."""
        names = ["paper", *[e.get("name", e.get("type")) for e in self.estimators]]
        return order_rows(names, self.first)


def order_rows(names: list[str], first: str | None) -> list[str]:
    """``names`` with ``first`` moved to the front (unchanged where ``first`` is None or absent)."""
    if first is None or first not in names:
        return list(names)
    return [first, *[n for n in names if n != first]]


def _unknown(field: str, value: str, known: list[str], what: str = "estimator") -> ScenarioError:
    """One line naming the field, the unknown value, a close match where there is one, and the
    known names."""
    hint = difflib.get_close_matches(value, known, n=1)
    extra = f" (did you mean {hint[0]!r}?)" if hint else ""
    return ScenarioError(f"{field}: unknown {what} {value!r}{extra}; known: {', '.join(known) or 'none'}")


DEFAULT_CONTROL_ROLE = ("rls", "iv", "composite")


def control_role_names(suite: SuiteFile, entries: list[dict] | None = None) -> list[str]:
    """The estimators the suite flies again in the control role: its ``control_role`` list (each
    the name of one of its estimators), or by default those of its estimators named rls, iv or
    composite and ``first`` (none with ``baseline: none``: there is nothing to score them
    against); :class:`ScenarioError` naming the field for an unknown name."""
    entries = resolve_estimators(suite.estimators) if entries is None else entries
    known = [e.get("name", e.get("type")) for e in entries]
    known = [n for n in known if isinstance(n, str)]
    if suite.baseline == "none":  # the control-role flights are scored against the baseline
        if suite.control_role:
            raise ScenarioError("control_role: the control-role flights are scored against the baseline; "
                                "with baseline: none give control_role: [] (or leave it out)")
        return []
    if suite.control_role is None:
        chosen = [n for n in known if n in DEFAULT_CONTROL_ROLE or n == suite.first]
    else:
        chosen = list(suite.control_role)
    for i, name in enumerate(chosen):
        if name == "paper":
            raise ScenarioError(f"control_role[{i}]: 'paper' flies every flight already (the control-role entry); "
                                "name the estimators to promote")
        if name not in known:
            _check_entry_types(entries)  # a misspelt entry's type is the fault, not the name that misses it
            raise _unknown(f"control_role[{i}]", name, known)
        if chosen.index(name) != i:
            raise ScenarioError(f"control_role[{i}]: {name!r} is given twice")
    return chosen


def quick_seeds(suite: SuiteFile, quick: bool) -> dict[str, int]:
    """Seeds per condition: ``seeds.count``, or in --quick ``quick.seeds`` cut to
    ``quick.seeds_per_condition`` where that names the condition; an unknown condition name is
    one line naming the field."""
    per = suite.quick.seeds_per_condition
    for name in per:
        if name not in suite.conditions:
            raise _unknown(f"quick.seeds_per_condition.{name}", name, list(suite.conditions), "condition")
    if not quick:
        return {c: suite.seeds.count for c in suite.conditions}
    return {c: min(suite.quick.seeds, per.get(c, suite.quick.seeds)) for c in suite.conditions}


def parse_suite(raw: Any, source: str = "suite") -> SuiteFile:
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: expected a mapping")
    try:
        return _SUITE.validate_python(raw)
    except ValidationError as exc:
        raise ScenarioError(f"{source}: {render(exc, SuiteFile)}") from None


def load_suite(name_or_path: str | None = None, *, quick: bool = False, estimators: list[str] | None = None,
               base: str | None = None) -> Suite:
    """Read, resolve and expand a suite; every failure is one :class:`ScenarioError` line.
    ``base``: a scenario file or a shipped scenario's name flown instead of the suite's base."""
    base_path = find_base(base) if base is not None else None
    path = find_suite(name_or_path)
    if not path.is_file():
        raise ScenarioError(f"benchmark: no such suite file {path} (shipped: "
                            f"{', '.join(p.stem for p in sorted(suite_dir().glob('*.yaml')))})")
    raw = read_yaml(path, "suite")
    suite = parse_suite({} if raw is None else raw, str(path))
    try:
        expanded = expand(suite, path, quick=quick, estimators=estimators, base=base_path)
        expanded.resolved["resolved"]["base"] = base  # --base as given (None: the suite's own)
        return expanded
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def flight_count(suite: SuiteFile, quick: bool = False, control: int | None = None) -> int:
    """Paths × (seeds summed over the conditions) × (1, +1 with a baseline, +1 per control-role
    estimator): the suite's flights, counted from its axes without expanding anything.
    ``control``: how many estimators fly in the control role (None: the suite's, resolved)."""
    seeds = sum(quick_seeds(suite, quick).values())
    control = len(control_role_names(suite)) if control is None else control
    return len(suite.paths) * seeds * (1 + (suite.baseline != "none") + control)


def check_size(suite: SuiteFile, quick: bool = False) -> None:
    """At most :data:`MAX_FLIGHTS` flights (the sweep's bound) and :data:`MAX_ESTIMATORS`
    estimators; one line naming the fields otherwise, before anything is expanded."""
    control = len(control_role_names(suite))
    total = flight_count(suite, quick, control)
    if total > MAX_FLIGHTS:
        seeds_field = "quick.seeds" if quick else "seeds.count"
        seeds = suite.quick.seeds if quick else suite.seeds.count
        raise ScenarioError(f"paths × conditions × {seeds_field}: the suite would have {total:,} flights "
                            f"({len(suite.paths):,} paths × {len(suite.conditions):,} conditions × {seeds:,} seeds"
                            + f" × {1 + (suite.baseline != 'none') + control} (the flight"
                            + ("" if suite.baseline == "none" else f", the {suite.baseline} baseline")
                            + (f", {control} in the control role" if control else "")
                            + f")); at most {MAX_FLIGHTS:,}: split it")
    if len(suite.estimators) > MAX_ESTIMATORS:
        raise ScenarioError(f"estimators: at most {MAX_ESTIMATORS} (a flight carries every one), got {len(suite.estimators):,}")


# What a base scenario file brings that the suite does not fly: its own checks and estimators
# (the suite's list replaces them), its name and description, and its wind and events (the
# conditions' business: a condition without them flies without them).
BASE_DROPPED = ("name", "description", "expect", "estimators", "wind", "events")


def expand(suite: SuiteFile, path: Path, *, quick: bool = False, estimators: list[str] | None = None,
           base: Path | None = None) -> Suite:
    """The suite's flights. ``base``: a scenario file flown instead of the suite's ``base``."""
    if not suite.paths or not suite.conditions:
        raise ScenarioError("a suite needs at least one path and one condition")
    check_size(suite, quick)
    if estimators is not None and len(estimators) > MAX_ESTIMATORS:
        raise ScenarioError(f"--estimators: at most {MAX_ESTIMATORS}, got {len(estimators):,}")
    source, field = "base", "--base" if base is not None else "base"
    if base is not None or isinstance(suite.base, str):
        base_path = base.resolve() if base is not None else (path.parent / suite.base).resolve()
        base = read_yaml(base_path, "scenario") if base_path.is_file() else None
        if not isinstance(base, dict):
            raise ScenarioError(f"{field}: {base_path}: not a scenario file")
        source = f"{field} {base_path}"
        base = {k: v for k, v in base.items() if k not in BASE_DROPPED}
    else:
        base = copy.deepcopy(suite.base)
    scales = base_scales(suite.scale, base, source)
    base = _merge(base, suite.overrides)
    # the suite's own entries (before --estimators), sized for the base and with its controller's gains
    every = follow_controller(scale_estimators(resolve_estimators(suite.estimators), scales), base)
    entries = follow_controller(scale_estimators(resolve_estimators(suite.estimators, estimators), scales), base)
    every_names = [e.get("name", e.get("type")) for e in every]
    if suite.first is not None and suite.first != "paper" and suite.first not in every_names:
        raise _unknown("first", suite.first, ["paper", *[n for n in every_names if isinstance(n, str)]])
    names = [e.get("name", e.get("type")) for e in entries]
    control = [n for n in control_role_names(suite, every) if estimators is None or n in names]
    by_name = {n: e for n, e in zip(every_names, every) if isinstance(n, str)}
    by_name.update({n: e for n, e in zip(names, entries) if isinstance(n, str)})  # --estimators' own entries win
    for e in entries:  # a user's class: import it now, so that a wrong path fails before any flight
        if e.get("type") == "custom" and isinstance(e.get("class_path"), str):
            from quadadapt.estimators.zoo import load_estimator_class

            load_estimator_class(e["class_path"])
    per_condition = quick_seeds(suite, quick)
    count = suite.quick.seeds if quick else suite.seeds.count
    lo, hi = suite.seeds.random_body_rates_rad_s
    rates = [lo] if count == 1 else [lo + (hi - lo) * i / (count - 1) for i in range(count)]
    name = suite.name or path.stem
    flights: list[dict] = []
    for path_name, path_over in suite.paths.items():
        for cond_name, cond_over in suite.conditions.items():
            case = f"{path_name}/{cond_name}"
            on_path = scale_path(path_over, scales)
            # a path's trajectory replaces the base's whole (another type has other keys)
            path_base = {k: v for k, v in base.items() if not (k == "trajectory" and "trajectory" in on_path)}
            case_raw = _merge(_merge(path_base, on_path), scale_condition(cond_over, scales))
            for k in range(per_condition[cond_name]):  # the first seeds where a condition has fewer
                seed = suite.seeds.first + k
                raw = _merge(case_raw, {"seed": seed, "initial_state": {"random_body_rates_rad_s": rates[k]},
                                        "logging": {"rerun": False}})
                if quick:
                    raw = _merge(raw, {"simulation": {"duration_s": suite.quick.duration_s}})
                # (kind, overrides, estimators carried, name suffix, what a message calls it, steering estimator)
                kinds = [("flight", {"controller": {"estimator": "paper", "variant": "adaptive"}}, entries, "", "", None)]
                if suite.baseline != "none":
                    kinds.append(("baseline", {"controller": {"estimator": "paper", "variant": suite.baseline}}, [],
                                  "-" + suite.baseline, f" ({suite.baseline})", None))
                for n in control:  # the estimator alone, promoted to the control role
                    kinds.append(("control", {"controller": {"estimator": n, "variant": "adaptive"}}, [by_name[n]],
                                  f"-control-{n}", f" ({n} in the control role)", n))
                for kind, over, ests, suffix, what, steering in kinds:
                    r = _merge(raw, over)
                    r["estimators"] = copy.deepcopy(ests)
                    r["name"] = f"{path_name}-{cond_name}-s{seed}{suffix}"
                    try:
                        parse_scenario(r, source=f"case {case}, seed {seed}{what}")
                    except ScenarioError as exc:
                        raise ScenarioError(str(exc)) from None
                    flight = {"name": r["name"], "case": case, "path": path_name, "condition": cond_name,
                              "seed": seed, "kind": kind, "raw": r}
                    if steering is not None:
                        flight["estimator"] = steering
                    flights.append(flight)
    first = suite.first if suite.first in ("paper", *names) else None  # cut by --estimators: paper leads
    resolved = {**to_plain(suite), "name": name, "estimators": entries, "base": base, "control_role": control, "first": first}
    resolved["seeds"] = {**resolved["seeds"], "count": count}
    if quick:
        resolved["overrides"] = _merge(resolved["overrides"], {"simulation": {"duration_s": suite.quick.duration_s}})
    resolved["resolved"] = {"quick": quick, "seeds": [suite.seeds.first + k for k in range(count)],
                            "seeds_per_condition": per_condition,
                            "random_body_rates_rad_s": rates, "flights": len(flights),
                            "scale": {"reference": scales.reference, "mass": scales.mass, "length": scales.length,
                                      "torque": scales.torque, "paths": scales.paths}}
    return Suite(suite, name, path, quick, entries, resolved, flights, control, first)


# ---------------------------------------------------------------------------- flying
def chunks(suite: Suite) -> list[list[int]]:
    """Flight indices grouped by what one batch must share (in order of first appearance), cut
    into chunks of ``chunk_size``: the same chunks wherever they are flown."""
    from quadadapt.config.batching import shared_part

    groups: dict[str, list[int]] = {}
    for i, f in enumerate(suite.flights):
        key = json.dumps(shared_part(to_plain(parse_scenario(f["raw"], source=f["name"]))), sort_keys=True, default=str)
        groups.setdefault(key, []).append(i)
    size = suite.file.chunk_size
    return [ids[j:j + size] for ids in groups.values() for j in range(0, len(ids), size)]


def flight_series(result, step: int) -> dict[str, Any]:
    """A flight's error against time, every ``step``-th logged sample: ``t_s`` (T,) and per
    estimator ``error_pct`` (T, 3), against the truth at each sample (the logged
    ``true_inertia_kg_m2`` where the plant changes during the flight). With such a change also
    ``time_within_2pct_s``: per estimator and axis the time after which the estimate stays
    within ±2 % of the truth in force to the end (s, None: never), from the full-rate log (the
    summary's own times are against the truth at the end over the whole log)."""
    from quadadapt.results.analysis import time_inside_band

    log = result.log
    t_full = np.asarray(log["t_s"])
    truth_full = result.vehicle.truth.diag_kg_m2
    changes = "true_inertia_kg_m2" in log
    if changes:  # a plant that changes during the flight (events): the truth at each sample
        truth_full = np.asarray(log["true_inertia_kg_m2"])
    truth = truth_full[::step] if changes else truth_full
    out, within = {}, {}
    for name, e in result.estimators.items():
        col = log.get(e["log_column"])
        if col is not None:
            out[name] = ((np.asarray(col)[::step] - truth) / truth * 100.0).tolist()
            if changes:
                with np.errstate(invalid="ignore", over="ignore"):
                    err = (np.asarray(col) - truth_full) / truth_full * 100.0
                within[name] = [time_inside_band(t_full, err[:, i], scores.BAND_PCT) for i in range(3)]
    series: dict[str, Any] = {"t_s": t_full[::step].tolist(), "error_pct": out}
    if changes:
        series["time_within_2pct_s"] = within
    return series


def fly_chunk(flights: list[dict], threads: int = 1, series_hz: float = SERIES_HZ) -> list[dict]:
    """Fly one chunk of raw scenarios as one batch (alone, one by one, where a batch refuses
    them); per flight its summary and error series. Plain data in and out (Dask tasks)."""
    from quadadapt.results.summary import build_summary
    from quadadapt.sim.batch import BatchFlight
    from quadadapt.sim.flight import Flight, Interrupted

    scenarios = [parse_scenario(f, source=f["name"]) for f in flights]
    try:
        results = BatchFlight(scenarios, nthread=threads).run()
    except ScenarioError:  # something a batch does not fly (products of inertia, ...)
        results = []
        for s in scenarios:
            results.append(Flight(s).run())
            if results[-1].interrupted:  # a flight alone keeps a signal to itself: the campaign stops
                raise Interrupted(results[-1].interrupted, 143 if results[-1].interrupted == "SIGTERM" else 130)
    out = []
    for s, r in zip(scenarios, results):
        step = max(1, int(round(s.logging.rate_hz / series_hz)))
        summary = build_summary(r)
        summary["wall_time_s"] = None  # a flight in a batch has no wall time of its own
        out.append({"summary": summary, "series": flight_series(r, step)})
    return out


def fly(suite: Suite, client=None, progress: bool = True) -> tuple[list[dict | None], dict[str, Any]]:
    """Every flight's {"summary", "series"} in the suite's order, and timings. Interrupted
    (SIGINT, SIGTERM), the flights not flown are None and ``timing["interrupted"]`` names the
    signal."""
    from quadadapt.sim.flight import Interrupted

    groups = chunks(suite)
    payloads = [[suite.flights[i]["raw"] for i in ids] for ids in groups]
    results: list[dict | None] = [None] * len(suite.flights)
    started = time.perf_counter()
    bar = FlightBar(len(suite.flights), progress)  # percentage and ETA, only on a terminal

    if client is None:
        completed = ((ids, fly_chunk(p, suite.file.threads)) for ids, p in zip(groups, payloads))
    else:
        from distributed import as_completed

        futures = client.map(fly_chunk, payloads, [suite.file.threads] * len(payloads), pure=False, retries=3)
        where = {f.key: ids for f, ids in zip(futures, groups)}
        completed = ((where[f.key], f.result()) for f in as_completed(futures))
    interrupted = None
    try:
        for ids, out in completed:
            for i, r in zip(ids, out):
                results[i] = r
            bar.finished(len(ids))
    except (KeyboardInterrupt, Interrupted) as exc:  # keep the flights flown; the caller reports it
        interrupted = getattr(exc, "signal_name", None) or "SIGINT"
    finally:
        bar.close()
    return results, {"flying_wall_time_s": time.perf_counter() - started, "chunks": len(groups), "interrupted": interrupted}


# ---------------------------------------------------------------------------- scoring
def scoreboard(suite: Suite, results: list[dict]) -> dict[str, Any]:
    """Every score, from the flights' summaries and series (quadadapt.results.scores)."""
    names = suite.estimator_names
    cases: dict[str, dict] = {}
    for path_name, cond_name in suite.cases:
        case = f"{path_name}/{cond_name}"
        idx = [i for i, f in enumerate(suite.flights) if f["case"] == case and f["kind"] == "flight"]
        base = {suite.flights[i]["seed"]: results[i]["summary"] for i, f in enumerate(suite.flights)
                if f["case"] == case and f["kind"] == "baseline"}
        summaries = [results[i]["summary"] for i in idx]
        baselines = [base.get(suite.flights[i]["seed"]) for i in idx]
        series = [results[i]["series"] for i in idx]
        cases[case] = {"path": path_name, "condition": cond_name,
                       **scores.score_case(summaries, baselines, names, series)}
    return scores.finite_or_none({
        "suite": suite.name,
        "quick": suite.quick,
        "estimators": names,
        "control_role": "paper",
        "first": names[0],
        "baseline": suite.file.baseline,
        "seeds": suite.resolved["resolved"]["seeds"],
        "seeds_per_condition": suite.resolved["resolved"]["seeds_per_condition"],
        "duration_s": parse_scenario(suite.flights[0]["raw"]).simulation.duration_s,
        "cases": cases,
        "overall": scores.overall(cases, names),
        "closed_loop": closed_loop_board(suite, results, cases),
    })


def closed_loop_board(suite: Suite, results: list[dict], cases: dict[str, dict]) -> dict[str, Any] | None:
    """What adaptation with a good estimator buys: per case and per condition (its paths and
    seeds pooled), how each controller flies (:func:`quadadapt.results.scores.closed_loop`):
    ``paper`` (the paper's law steering, the benchmark's every flight), each control-role
    estimator (its own flights, the estimator promoted to the control role) and the baseline
    itself (``fixed-true``: ratios 1); per case, each control-role estimator's row also holds its
    usual scores (``scores``: final error, time to 2 %, coverage, re-convergence, tracking) on the
    flights it steered. None without a baseline."""
    if suite.file.baseline == "none":
        return None
    rows = ["paper", *order_rows(suite.control_role, suite.first), suite.file.baseline]
    per_case: dict[str, dict[str, list]] = {}
    for i, f in enumerate(suite.flights):
        per_case.setdefault(f["case"], {r: [] for r in rows})
    base = {(f["case"], f["seed"]): results[i]["summary"] for i, f in enumerate(suite.flights) if f["kind"] == "baseline"}
    for i, f in enumerate(suite.flights):
        row = {"flight": "paper", "control": f.get("estimator"), "baseline": suite.file.baseline}[f["kind"]]
        mask = [a in cases[f["case"]]["identifiable_axes"] for a in scores.AXES]
        per_case[f["case"]][row].append((results[i]["summary"], base.get((f["case"], f["seed"])), mask))
    steering = {"paper": "paper", suite.file.baseline: None, **{n: n for n in suite.control_role}}
    out_cases = {case: {"path": cases[case]["path"], "condition": cases[case]["condition"],
                        "rows": {r: scores.closed_loop(v, steering[r]) for r, v in by_row.items()}}
                 for case, by_row in per_case.items()}
    for case, c in out_cases.items():  # each control-role estimator's usual scores, on the flights it steered
        for n in suite.control_role:
            idx = [i for i, f in enumerate(suite.flights) if f["case"] == case and f["kind"] == "control" and f["estimator"] == n]
            summaries = [results[i]["summary"] for i in idx]
            scored = scores.score_case(summaries, [base.get((case, suite.flights[i]["seed"])) for i in idx], [n],
                                       [results[i]["series"] for i in idx])
            c["rows"][n]["scores"] = {**scored["estimators"][n], "not_identifiable_axes": scored["not_identifiable_axes"]}
    conditions: dict[str, dict[str, Any]] = {}
    for cond in suite.file.conditions:
        pooled = {r: [x for case, by_row in per_case.items() if cases[case]["condition"] == cond for x in by_row[r]] for r in rows}
        conditions[cond] = {"rows": {r: scores.closed_loop(v, steering[r]) for r, v in pooled.items()}}
    return {"rows": rows, "estimators": list(suite.control_role), "baseline": suite.file.baseline,
            "cases": out_cases, "conditions": conditions}


# ---------------------------------------------------------------------------- output
def _fmt(v: Any, spec: str = ".2f", none: str = "—") -> str:
    return none if v is None else format(v, spec)


def markdown(board: dict[str, Any]) -> str:
    names = board["estimators"]
    head = "| case | not identifiable | " + " | ".join(names) + " |"
    rule = "|---|---|" + "---|" * len(names)
    fewer = {c: k for c, k in (board.get("seeds_per_condition") or {}).items() if k != len(board["seeds"])}
    control = (board.get("closed_loop") or {}).get("estimators") or []
    lines = [f"### Scoreboard: suite {board['suite']}{' (--quick)' if board['quick'] else ''}", "",
             f"{len(board['cases'])} cases × {len(board['seeds'])} seeds"
             + "".join(f" ({c}: {k})" for c, k in fewer.items()) + f", {board['duration_s']:g} s flights; the paper's law "
             "flies every flight (control role), the others run in shadow on the same flights"
             + (f"; {', '.join(control)} also fly each case and seed in the control role (closed-loop tables)." if control else "."),
             "",
             "**Final error, worst identifiable axis, % — median (90th percentile) over seeds**", "", head, rule]

    def ni(c: dict) -> str:
        return ",".join("I" + a for a in c["not_identifiable_axes"]) or "–"

    for case, c in board["cases"].items():
        cells = []
        for n in names:
            e = c["estimators"][n]["final_error_pct"]
            cells.append("n.i." if e["worst_median"] is None else f"{e['worst_median']:.2f} ({e['worst_p90']:.2f})")
        lines.append(f"| {case} | {ni(c)} | " + " | ".join(cells) + " |")
    lines += ["", "**Time to stay within 2 %, worst identifiable axis, s — median over seeds (— never)**", "", head, rule]
    for case, c in board["cases"].items():
        cells = []
        for n in names:
            t = c["estimators"][n]["time_within_2pct_s"]
            cells.append("n.i." if not c["identifiable_axes"] else _fmt(t["worst_median"], ".2f"))
        lines.append(f"| {case} | {ni(c)} | " + " | ".join(cells) + " |")
    with_ci = [n for n in names if any(c["estimators"][n]["coverage_95"] is not None for c in board["cases"].values())]
    if with_ci:
        lines += ["", "**95 % interval coverage: fraction of seeds whose interval holds the truth, identifiable axes pooled "
                  "(in parentheses the binomial 95 % interval of the coverage from this many axis-flights: a calibrated "
                  "interval is consistent with the row when it holds 0.95; not identifiable axes in brackets)**", "",
                  "| case | " + " | ".join(with_ci) + " |", "|---|" + "---|" * len(with_ci)]
        for case, c in board["cases"].items():
            cells = []
            for n in with_ci:
                cov, cni = c["estimators"][n]["coverage_95"], c["estimators"][n]["coverage_95_not_identifiable"]
                text = "—" if cov is None else _fmt(cov.get("pooled"), ".2f")
                if cov is not None and cov.get("pooled_ci95") is not None:
                    lo, hi = cov["pooled_ci95"]
                    text += f" ({lo:.2f}–{hi:.2f})"
                if cni is not None and cni.get("pooled") is not None:
                    text += f" [{cni['pooled']:.2f}]"
                cells.append(text)
            lines.append(f"| {case} | " + " | ".join(cells) + " |")
    lines += ["", f"**Tracking cost of the control-role law: position RMSE against the {board['baseline']} baseline "
              "(same case and seed), median over seeds**", "",
              "| case | RMSE m | baseline RMSE m | excess m (p90) | ratio | statuses |", "|---|---|---|---|---|---|"]
    for case, c in board["cases"].items():
        t = c["tracking"]
        lines.append(f"| {case} | {_fmt(t['rmse_m_median'], '.4f')} | {_fmt(t['baseline_rmse_m_median'], '.4f')} | "
                     f"{_fmt(t['excess_m_median'], '+.4f')} ({_fmt(t['excess_m_p90'], '+.4f')}) | {_fmt(t['ratio_median'], '.2f')} | "
                     + ", ".join(f"{k} {v}" for k, v in c["statuses"].items()) + " |")
    lines += closed_loop_markdown(board)
    events = [case for case, c in board["cases"].items() if c["has_events"]]
    if not events:
        lines += ["", "Re-convergence after events: no case of this suite has events."]
    else:
        lines += ["", "**Re-convergence after each event, worst axis, s — median over seeds (— never)**", "",
                  "| case | event | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
        for case in events:
            c = board["cases"][case]
            n_ev = max((len((c["estimators"][n]["reconvergence"] or {}).get("events", [])) for n in names), default=0)
            for k in range(n_ev):
                cells = []
                for n in names:
                    rec = c["estimators"][n]["reconvergence"]
                    ev = rec["events"][k] if rec and k < len(rec["events"]) else None
                    cells.append("n/a" if ev is None else _fmt(ev["worst_median_s"], ".2f"))
                lines.append(f"| {case} | {k + 1} | " + " | ".join(cells) + " |")
    lines += ["", "**Overall (over cases)**", "", "| estimator | median worst-axis error % | cases within 2 % | median time to 2 % s | coverage |",
              "|---|---|---|---|---|"]
    for n in names:
        o = board["overall"][n]
        lines.append(f"| {n} | {_fmt(o['worst_error_pct_median_over_cases'])} | {o['cases_within_2pct']}/{o['cases_scored']} | "
                     f"{_fmt(o['time_within_2pct_s_median_over_cases'])} | {_fmt(o['coverage_95_mean'])} |")
    return "\n".join(lines) + "\n"


def closed_loop_markdown(board: dict[str, Any]) -> list[str]:
    """The closed-loop tables (per condition, then per case) as markdown lines; [] without them."""
    loop = board.get("closed_loop")
    if not loop:
        return []
    rows, base = loop["rows"], loop["baseline"]
    steer = [r for r in rows if r != base]
    head = " | ".join(steer) + f" | {base} (position RMS · rate-error RMS)"
    lines = ["", f"**What adaptation with a good estimator buys: the closed loop against the {base} baseline (same case and "
             "seed).** Each estimator in the control role (controller.estimator promotes it; the paper's law steers the "
             "benchmark's every flight) — position-RMS ratio · body-rate-error-RMS ratio to the baseline (median; "
             "below 1: better than knowing the true inertia) · its worst identifiable axis's final error (median). "
             "Diverged flights count as infinite ratios and are named.", "",
             "Per condition (its paths and seeds pooled):", "",
             f"| condition | {head} | best closed loop |", "|---|" + "---|" * (len(rows) + 1)]
    for cond, c in loop["conditions"].items():
        best = best_closed_loop(c["rows"], steer)
        lines.append(f"| {cond} | " + " | ".join(loop_cell(c["rows"][r], r == base) for r in rows) + f" | {best or '—'} |")
    lines += ["", "Per case (median over seeds):", "", f"| case | {head} |", "|---|" + "---|" * len(rows)]
    for case, c in loop["cases"].items():
        lines.append(f"| {case} | " + " | ".join(loop_cell(c["rows"][r], r == base) for r in rows) + " |")
    return lines


def csv_rows(board: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for case, c in board["cases"].items():
        for n in board["estimators"]:
            e = c["estimators"][n]
            row: dict[str, Any] = {"case": case, "path": c["path"], "condition": c["condition"], "estimator": n, "role": e["role"],
                                   "seeds": c["seeds"], "not_identifiable": "".join(c["not_identifiable_axes"])}
            for i, a in enumerate(scores.AXES):
                row[f"error_pct_median_{a}"] = e["final_error_pct"]["median"][i]
                row[f"error_pct_p90_{a}"] = e["final_error_pct"]["p90"][i]
            row["worst_error_pct_median"] = e["final_error_pct"]["worst_median"]
            row["worst_error_pct_p90"] = e["final_error_pct"]["worst_p90"]
            for i, a in enumerate(scores.AXES):
                row[f"time_within_2pct_s_median_{a}"] = e["time_within_2pct_s"]["median"][i]
                row[f"converged_fraction_{a}"] = e["time_within_2pct_s"]["converged_fraction"][i]
            cov = e["coverage_95"]
            for i, a in enumerate(scores.AXES):
                row[f"coverage_95_{a}"] = None if cov is None else cov["per_axis"][i]
            t = e["tracking"] or {}
            row["rmse_m_median"] = t.get("rmse_m_median")
            row["baseline_rmse_m_median"] = t.get("baseline_rmse_m_median")
            row["tracking_excess_m_median"] = t.get("excess_m_median")
            row["diverged"] = e["diverged"]
            loop = ((board.get("closed_loop") or {}).get("cases", {}).get(case) or {}).get("rows", {}).get(n)
            row["closed_loop_flights"] = None if loop is None else loop["flights"]
            row["closed_loop_diverged"] = None if loop is None else loop["diverged"]
            row["closed_loop_position_ratio_median"] = None if loop is None else loop["position"]["ratio_median"]
            row["closed_loop_rate_ratio_median"] = None if loop is None else loop["rate"]["ratio_median"]
            row["closed_loop_error_pct_worst_median"] = (None if loop is None or loop["identification"] is None
                                                         else loop["identification"]["worst_median"])
            rows.append(row)
    return rows


def error_curves(suite: Suite, results: list[dict], board: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per case, what its error-against-time panel draws: ``t_s`` (T,), per estimator the median
    over seeds of the worst identifiable axis's |error| (%) at each sample (all axes where none
    is identifiable), and the times of the mid-flight events (s). Vectorised over the seeds."""
    out: dict[str, dict[str, Any]] = {}
    for case, c in board["cases"].items():
        idx = [i for i, f in enumerate(suite.flights) if f["case"] == case and f["kind"] == "flight"]
        mask = np.array([a not in c["not_identifiable_axes"] for a in scores.AXES])
        mask = mask if mask.any() else ~mask
        curves: dict[str, np.ndarray] = {}
        t = np.zeros(0)
        for name in suite.estimator_names:
            series = [results[i]["series"] for i in idx if name in results[i]["series"]["error_pct"]]
            if not series:
                continue
            n = min(len(s["t_s"]) for s in series)
            t = np.asarray(series[0]["t_s"][:n], dtype=float)
            err = np.abs(np.array([np.asarray(s["error_pct"][name][:n], dtype=float).reshape(n, 3) for s in series]))  # (seeds, T, 3)
            err = np.clip(np.nan_to_num(err, nan=1e4, posinf=1e4), 1e-4, 1e4)
            curves[name] = np.median(err[:, :, mask].max(axis=2), axis=0)
        events = sorted({t_e for i in idx for t_e in scores.event_times(results[i]["summary"]) if t_e > 0})
        out[case] = {"t_s": t, "curves": curves, "events_s": events, "identifiable": bool(c["identifiable_axes"]),
                     "path": c["path"], "condition": c["condition"]}
    return out


def figure_data(suite: Suite, results: list[dict], board: dict[str, Any]) -> dict[str, Any]:
    """What the two figures draw, as small plain data (a few hundred kB at most, whatever the
    number of flights): the error curves per case (:func:`error_curves`), the case x estimator
    grid of worst-axis median final errors (NaN: not identifiable), the rows' names and the title
    parts. Computed from the scoreboard and the series in memory; drawing needs nothing else."""
    names = suite.estimator_names
    cases = list(board["cases"])
    grid = np.full((len(cases), len(names)), np.nan)
    for r, case in enumerate(cases):
        for c, name in enumerate(names):
            v = board["cases"][case]["estimators"][name]["final_error_pct"]["worst_median"]
            grid[r, c] = np.nan if v is None else v
    return {"suite": board["suite"], "seeds": len(board["seeds"]), "names": names, "cases": cases, "grid": grid,
            "curves": error_curves(suite, results, board)}


def figures(suite: Suite, results: list[dict], board: dict[str, Any], folder: Path) -> dict[str, bytes]:
    """Two figures, written to ``folder`` and returned as PNG bytes (for report.html):
    ``errors.png``, every case's error against time as small multiples (rows: paths, columns:
    conditions; one line per estimator), and ``heatmap.png``, the case x estimator heat map of
    the worst-axis median final error (:func:`draw_data`)."""
    return draw_data(figure_data(suite, results, board), folder)


def draw_data(data: dict[str, Any], folder: Path) -> dict[str, bytes]:
    """The two figures of :func:`figure_data`'s ``data``, written to ``folder``; their PNG bytes.
    Drawn cheaply, every panel's content kept: the small multiples on one canvas without axes
    (35 matplotlib axes, shared, cost most of a second in ticks, sibling walks and layout), their
    log scale drawn as log10 in panel units; the heat map with fixed margins; a modest dpi."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Rectangle
    from matplotlib.ticker import MaxNLocator, ScalarFormatter
    from matplotlib.transforms import Bbox, TransformedBbox

    from quadadapt.results import style

    folder.mkdir(parents=True, exist_ok=True)
    names = data["names"]
    hue = {n: style.mpl(style.RUN_RGB[k % len(style.RUN_RGB)]) for k, n in enumerate(names)}
    images: dict[str, bytes] = {}

    def save(fig, name: str, dpi: float) -> None:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        plt.close(fig)
        images[name] = buf.getvalue()
        (folder / name).write_bytes(images[name])

    # Error against time, small multiples, all drawn on one axes-less canvas in panel units
    # (panel (r, c) is the unit square at x = c (1 + ws), y = (rows - 1 - r) (1 + hs)): 35 real
    # axes cost a second of ticks, spines and layout, this costs a tenth of that. y is log10 of
    # the |error| in % on [0.01, 1000] (ticks 0.01, 1, 100), x the time with a 5 % margin.
    curves = data["curves"]
    paths = list(dict.fromkeys(v["path"] for v in curves.values()))
    conds = list(dict.fromkeys(v["condition"] for v in curves.values()))
    rows, cols = len(paths), len(conds)
    spans = [(float(v["t_s"][0]), float(v["t_s"][-1])) for v in curves.values() if len(v["t_s"])]
    t0, t1 = (min(a for a, _ in spans), max(b for _, b in spans)) if spans else (0.0, 1.0)
    x_lim = (t0 - 0.05 * (t1 - t0), t1 + 0.05 * (t1 - t0)) if t1 > t0 else (t0 - 0.5, t0 + 0.5)
    x_ticks = [x for x in MaxNLocator(5).tick_values(*x_lim) if x_lim[0] - 1e-9 <= x <= x_lim[1] + 1e-9]
    x_text = ScalarFormatter()
    x_text.create_dummy_axis()
    x_text.axis.set_view_interval(*x_lim)
    x_labels = x_text.format_ticks(x_ticks)
    y_lim, y_ticks, y_labels = (-2.0, 3.0), (-2.0, 0.0, 2.0), ("0.01", "1", "100")
    ws, hs = 0.06, 0.1
    w, h = 2.35 * cols + 0.9, 1.55 * rows + 1.1
    left, right, bottom, top = 0.75, 0.1, 0.5, 0.75  # margins, inches
    pw, ph = (w - left - right) / (cols + (cols - 1) * ws), (h - bottom - top) / (rows + (rows - 1) * hs)  # panel, inches
    ptx, pty = 1.0 / (72.0 * pw), 1.0 / (72.0 * ph)  # one point in panel units
    fig = plt.figure(figsize=(w, h))
    ax = fig.add_axes((left / w, bottom / h, 1 - (left + right) / w, 1 - (bottom + top) / h))
    ax.set_axis_off()
    ax.set_xlim(0.0, cols + (cols - 1) * ws)
    ax.set_ylim(0.0, rows + (rows - 1) * hs)

    def px(c: int, t) -> np.ndarray:
        return c * (1 + ws) + (np.asarray(t, dtype=float) - x_lim[0]) / (x_lim[1] - x_lim[0])

    def py(r: int, log_y) -> np.ndarray:
        return (rows - 1 - r) * (1 + hs) + (np.asarray(log_y, dtype=float) - y_lim[0]) / (y_lim[1] - y_lim[0])

    tick_len, tick_pad = 2.5, 3.5  # points, matplotlib's tick length here and its label pad
    frames, ticks = [], []
    for r in range(rows):
        for c in range(cols):
            x0, y0 = c * (1 + ws), (rows - 1 - r) * (1 + hs)
            frames.append(Rectangle((x0, y0), 1.0, 1.0))
            ticks += [[(x0, float(py(r, v))), (x0 - tick_len * ptx, float(py(r, v)))] for v in y_ticks]
            ticks += [[(float(px(c, v)), y0), (float(px(c, v)), y0 - tick_len * pty)] for v in x_ticks]
            if c == 0:
                for v, label in zip(y_ticks, y_labels):
                    ax.text(x0 - (tick_len + tick_pad) * ptx, float(py(r, v)), label, fontsize=7, ha="right", va="center")
                ax.text(x0 - (tick_len + tick_pad + 18.0) * ptx, y0 + 0.5, f"{paths[r]}\n|error| (%)", fontsize=7.5,
                        rotation=90, ha="right", va="center", ma="center")
            if r == 0:
                ax.text(x0 + 0.5, y0 + 1 + 6.0 * pty, conds[c], fontsize=8.5, ha="center", va="baseline")
            if r == rows - 1:
                for v, label in zip(x_ticks, x_labels):
                    ax.text(float(px(c, v)), y0 - (tick_len + tick_pad) * pty, label, fontsize=7, ha="center", va="top")
                ax.text(x0 + 0.5, y0 - (tick_len + tick_pad + 12.0) * pty, "t (s)", fontsize=7.5, ha="center", va="top")
    ax.add_collection(PatchCollection(frames, facecolor="none", edgecolor="black", linewidth=0.8, zorder=2.5))
    ax.add_collection(LineCollection(ticks, colors="black", linewidths=0.8, zorder=2.5))
    band = float(np.log10(scores.BAND_PCT))
    for case, v in curves.items():
        r, c = paths.index(v["path"]), conds.index(v["condition"])
        x0, y0 = c * (1 + ws), (rows - 1 - r) * (1 + hs)
        clip = TransformedBbox(Bbox([[x0, y0], [x0 + 1, y0 + 1]]), ax.transData)  # what leaves the panel is cut, as by an axes
        x = px(c, v["t_s"])
        segments = [np.column_stack([x, py(r, np.log10(y))]) for y in v["curves"].values()]
        alpha = 1.0 if v["identifiable"] else 0.35
        lines = LineCollection(segments, colors=[(*hue[n], alpha) for n in v["curves"]], linewidths=1.1, zorder=2)
        ax.add_collection(lines)
        lines.set_clip_box(clip)  # after add_collection, which clips to the whole canvas
        ax.plot([x0, x0 + 1], [py(r, band)] * 2, color="0.35", linestyle="--", linewidth=0.7, zorder=2)
        for te in v["events_s"]:
            if x_lim[0] <= te <= x_lim[1]:
                ax.plot([px(c, te)] * 2, [y0, y0 + 1], color="0.2", linestyle=":", linewidth=0.9, zorder=2)
                ax.text(float(px(c, te)), float(py(r, np.log10(3e2))), " event", fontsize=6.5, color="0.2", va="center", zorder=3)
        if not v["identifiable"]:
            ax.text(x0 + 0.5, y0 + 0.92, "no identifiable axis", ha="center", va="top", fontsize=7, color="0.3", zorder=3)
    handles = [plt.Line2D([], [], color=hue[n], linewidth=2) for n in names]
    fig.legend(handles, names, loc="upper center", ncol=len(names), fontsize=8, frameon=False, bbox_to_anchor=(0.5, 1 - 0.3 / h))
    fig.suptitle(f"suite {data['suite']}: worst identifiable axis |error| (%), median over {data['seeds']} seeds",
                 fontsize=9.5, y=1 - 0.08 / h, va="top")
    save(fig, "errors.png", 80)

    # heat map
    cases, grid = data["cases"], data["grid"]
    # fixed margins from the label lengths (tight_layout took a third of the drawing time)
    left_in = 0.3 + 0.075 * max(len(c) for c in cases)
    bottom_in = 0.35 + 0.055 * max(len(n) for n in names)
    w, h = 1.0 * len(names) + left_in + 1.4, 0.3 * len(cases) + bottom_in + 0.45
    fig, ax = plt.subplots(figsize=(w, h))
    fig.subplots_adjust(left=left_in / w, right=1 - 1.3 / w, bottom=bottom_in / h, top=1 - 0.35 / h)
    cax = fig.add_axes((1 - 1.15 / w, bottom_in / h, 0.2 / w, 1 - (bottom_in + 0.35) / h))  # room for ticks and label
    shown = np.ma.masked_invalid(np.clip(grid, 1e-3, 1e3))
    cmap = matplotlib.colormaps["RdYlGn_r"].with_extremes(bad="0.85")  # not identifiable: grey
    im = ax.imshow(shown, norm=LogNorm(vmin=1e-2, vmax=1e2), cmap=cmap, aspect="auto")
    for r in range(len(cases)):
        for c in range(len(names)):
            ax.text(c, r, "n.i." if np.isnan(grid[r, c]) else f"{grid[r, c]:.2g}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
    ax.set_yticks(range(len(cases)), cases)
    fig.colorbar(im, ax=ax, cax=cax, label="worst identifiable axis |error| (%), median over seeds")
    ax.set_title(f"suite {data['suite']}: final error", fontsize=10)
    save(fig, "heatmap.png", 90)
    return images


FIGURES_INSTALL = "pip install 'quadadapt[figures]'"


def draw_figures(suite: Suite, results: list[dict], board: dict[str, Any], folder: Path) -> tuple[dict[str, bytes], str | None]:
    """:func:`figures`, guarded: the PNG bytes drawn and None, or what was drawn and one line
    saying why not (matplotlib not installed: what to install; a figure that fails to draw: its
    error). Never raises for a figure, so the scores already written are kept."""
    try:
        return figures(suite, results, board, folder), None
    except ImportError as exc:
        if (exc.name or "").split(".")[0] == "matplotlib" or "matplotlib" in str(exc):
            return {}, f"figures not drawn: matplotlib is not installed ({FIGURES_INSTALL})"
        return {}, f"figures not drawn: {short_error(exc)}"
    except Exception as exc:  # noqa: BLE001 - a plotting failure must not lose the scores
        return {}, f"figures not drawn: {short_error(exc)}"


def short_error(exc: BaseException) -> str:
    """An exception as one short line: its type and the first line of its message."""
    text = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


_WORKER_BLOCKED = {signal.SIGINT, signal.SIGTERM}
FIGURE_WORKER_TIMEOUT_S = 600.0  # a worker that has sent nothing by then is stopped (a hung worker must not hang the campaign)


def _worker_helps(client) -> bool:
    """Whether drawing in a forked worker can overlap the flight folders: Linux (fork is safe
    there for a process that only draws), more than one CPU for this process, and no Dask
    client (its threads are best not forked)."""
    if client is not None or not sys.platform.startswith("linux"):
        return False
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return cpus > 1 and "fork" in multiprocessing.get_all_start_methods()


def _draw_in_worker(conn, suite: Suite, results: list[dict], board: dict[str, Any], folder: Path) -> None:
    """The worker's whole life: draw (:func:`draw_figures`), send the PNG bytes and the note back."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a ^C reaches the whole group: the campaign stops the worker itself
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # (not the campaign's handler, inherited through fork)
    # The parent forked with both blocked (FigureWorker): a stop sent before this point waited,
    # and now ends the worker quietly instead of raising the campaign's Interrupted in the child.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _WORKER_BLOCKED)
    try:
        out = draw_figures(suite, results, board, folder)
    except BaseException as exc:  # noqa: BLE001 - whatever happens, the campaign gets one line
        out = ({}, f"figures not drawn: {short_error(exc)}")
    conn.send(out)
    conn.close()


class FigureWorker:
    """The figures (:func:`draw_figures`) drawn in a forked worker process while this process
    writes the flight folders, where that helps (:func:`_worker_helps`); elsewhere drawn here,
    when :meth:`result` is called. The worker inherits the suite, the flights' results and the
    scoreboard through fork (nothing is copied), writes ``figures/`` itself and sends the PNG
    bytes back for the report. Always :meth:`close` it (a ``with`` block does)."""

    def __init__(self, suite: Suite, results: list[dict], board: dict[str, Any], folder: Path, client=None) -> None:
        self._args = (suite, results, board, folder)
        self._proc = self._conn = None
        self.forked = False  # whether a worker draws (else result() draws here)
        if not _worker_helps(client):
            return
        ctx = multiprocessing.get_context("fork")
        recv, send = ctx.Pipe(duplex=False)
        sys.stdout.flush()  # what is buffered here would otherwise be written twice
        sys.stderr.flush()
        proc = ctx.Process(target=_draw_in_worker, args=(send, *self._args), daemon=True, name="quadadapt-figures")
        # A stop (close() on a failed write, a SIGTERM) can reach the child before it has set its
        # own handlers: the campaign's SIGTERM handler, inherited through fork, then raised in the
        # child's start-up and printed a traceback. Forked with both signals blocked, the child
        # unblocks them after setting its handlers (_draw_in_worker).
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _WORKER_BLOCKED)
        try:
            proc.start()
        except OSError:  # no process to be had: draw here
            recv.close()
            send.close()
            return
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        send.close()
        self._proc, self._conn, self.forked = proc, recv, True

    def result(self) -> tuple[dict[str, bytes], str | None]:
        """The PNG bytes drawn and None, or what was drawn and one line saying why not (as
        :func:`draw_figures`); waits for the worker. Interruptible (SIGINT, SIGTERM)."""
        if self._proc is None:
            return draw_figures(*self._args)
        try:
            if not self._conn.poll(FIGURE_WORKER_TIMEOUT_S):
                return {}, f"figures not drawn: the figure worker sent nothing in {FIGURE_WORKER_TIMEOUT_S:g} s"
            return self._conn.recv()
        except (EOFError, OSError):
            self._proc.join(5.0)
            return {}, f"figures not drawn: the figure worker stopped (exit status {self._proc.exitcode})"
        finally:
            self.close()

    def close(self) -> None:
        """Stop the worker if it still runs (an interrupted or failed campaign) and reap it."""
        if self._proc is None:
            return
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join()
        self._conn.close()
        self._proc = self._conn = None

    def __enter__(self) -> "FigureWorker":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_benchmark(suite: Suite, out_dir: str | Path, *, client=None, progress: bool = True, make_figures: bool = True,
                  staged: Path | None = None) -> dict[str, Any]:
    """Fly the suite, score it, write the output folder; returns the scoreboard (with a ``run``
    entry: timings and where it ran, the only part that differs between a local and a Dask run;
    ``run["notes"]``: figures that were not drawn, and why).

    The folder is written whole (in ``staged``, the temporary folder of
    :func:`~quadadapt.results.outputs.stage_folder`, made here when not given) and renamed onto
    ``out_dir``, replacing an earlier benchmark folder entirely. The scoreboard files come before
    the figures, so a figure that cannot be drawn loses nothing. Interrupted (SIGINT, SIGTERM),
    the folder keeps the flights flown and a ``scoreboard.json`` with ``status: interrupted`` and
    no scores; ``run["interrupted"]`` names the signal."""
    out = Path(out_dir)
    with building_folder(out, "benchmark", staged) as tmp:
        board = _run_into(suite, tmp, client, progress, make_figures)
    return board


class StageBar:
    """The campaign's steps after the flying (scores, flight folders, figures, report) as a
    tqdm bar on stderr, only on a terminal (silent when piped), with each step's wall time."""

    STEPS = ("scores", "flight folders", "figures", "report")

    def __init__(self, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=len(self.STEPS), file=sys.stderr, leave=False, disable=not (enabled and sys.stderr.isatty()),
                        bar_format="{desc}: {n}/{total} steps |{bar}| [{elapsed}]", desc="benchmark")
        self.times: dict[str, float] = {}
        self._step: str | None = None
        self._t0 = 0.0

    def start(self, step: str) -> None:
        self.done()
        self._step, self._t0 = step, time.perf_counter()
        self.bar.set_description(f"benchmark: {step}")

    def done(self) -> None:
        if self._step is not None:
            self.times[self._step] = time.perf_counter() - self._t0
            self.bar.update(1)
            self._step = None

    def close(self) -> None:
        self.done()
        self.bar.close()


def _write_flights(suite: Suite, results: list[dict | None], out: Path) -> None:
    """Every flown flight's summary folder under ``out/flights`` (summary.json, scenario.yaml and
    the run marker); the scenarios' YAML shares its repeated sections (:class:`ScenarioYaml`)."""
    scenario_yaml = ScenarioYaml()
    (out / "flights").mkdir(parents=True, exist_ok=True)
    for f, r in zip(suite.flights, results):
        if r is not None:
            _write_flight(out / "flights" / f["name"], r["summary"], parse_scenario(f["raw"], source=f["name"]), scenario_yaml)


def _write_scoreboard(board: dict[str, Any], out: Path) -> None:
    """scoreboard.json, .md and .csv of a complete campaign."""
    (out / "scoreboard.json").write_text(json.dumps(board, indent=2) + "\n")
    (out / "scoreboard.md").write_text(markdown(board))
    rows = csv_rows(board)
    with open(out / "scoreboard.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        writer.writeheader()
        writer.writerows(rows)


def _run_into(suite: Suite, out: Path, client, progress: bool, make_figures: bool) -> dict[str, Any]:
    from quadadapt.results.report import write_report

    started = time.perf_counter()
    results, timing = fly(suite, client=client, progress=progress)
    interrupted = timing.pop("interrupted")
    run = {**timing, "flights": len(suite.flights), "distributed": client is not None}
    if interrupted is not None:
        keep_earlier(out)  # a stopped rerun goes beside an earlier benchmark folder, not over it
        _write_flights(suite, results, out)
        (out / "suite.yaml").write_text(yaml.safe_dump(suite.resolved, sort_keys=False))
        done = sum(r is not None for r in results)
        board: dict[str, Any] = {"suite": suite.name, "quick": suite.quick, "status": "interrupted",
                                 "estimators": suite.estimator_names, "flights_done": done, "flights": len(suite.flights)}
        board["run"] = {**run, "wall_time_s": time.perf_counter() - started, "interrupted": interrupted}
        (out / "scoreboard.json").write_text(json.dumps(board, indent=2) + "\n")
        return board
    bar = StageBar(progress)
    notes: list[str] = []
    worker: FigureWorker | None = None
    try:
        bar.start("scores")  # from the summaries and series already in memory
        board = {**scoreboard(suite, results), "status": "complete"}
        bar.done()
        board["run"] = {**run, "scoring_wall_time_s": bar.times["scores"],
                        "wall_time_s": time.perf_counter() - started}  # flying and scores, then the files
        _write_scoreboard(board, out)
        images: dict[str, bytes] = {}
        figure_note = None if make_figures else "figures not drawn (asked for none)"
        if make_figures:  # after the scoreboard; in a worker, drawing while the flight folders are written
            drawing = time.perf_counter()
            worker = FigureWorker(suite, results, board, out / "figures", client)
        bar.start("flight folders")
        _write_flights(suite, results, out)
        (out / "suite.yaml").write_text(yaml.safe_dump(suite.resolved, sort_keys=False))
        bar.done()
        board["run"].update(writing_wall_time_s=bar.times["flight folders"], wall_time_s=time.perf_counter() - started)
        # Again with the writing's time (the folder is hidden until it is complete, so no reader
        # sees the first one); the figures' times are in the returned board only, as before.
        (out / "scoreboard.json").write_text(json.dumps(board, indent=2) + "\n")
        if worker is not None:
            from quadadapt.sim.flight import Interrupted

            bar.start("figures")
            try:
                images, figure_note = worker.result()
            except (KeyboardInterrupt, Interrupted) as exc:  # the scores are complete: keep them
                figure_note = "figures interrupted; the scores are complete"
                board["run"]["interrupted"] = getattr(exc, "signal_name", None) or "SIGINT"
                keep_earlier(out)  # stopped: beside an earlier benchmark folder (with its figures), not over it
            finally:
                worker.close()
            bar.done()
            # returned only (scoreboard.json was written before): the wait after the flight folders,
            # and the drawing's whole wall time (overlapping them where a worker drew)
            board["run"]["figures_wall_time_s"] = bar.times["figures"]
            board["run"]["figures_drawing_wall_time_s"] = time.perf_counter() - drawing
            board["run"]["figures_in_worker"] = worker.forked
            if figure_note is not None:
                notes.append(figure_note)
        bar.start("report")
        write_report(out, board, images, figure_note)
        bar.done()
        board["run"]["report_wall_time_s"] = bar.times["report"]
    finally:
        bar.close()
        if worker is not None:
            worker.close()
    board["run"]["notes"] = notes
    return board
