"""Sweep files through the same machinery as scenarios: a pydantic record for the file, the
expansion into flights (each a complete, validated :class:`~quadadapt.config.schema.Scenario`),
and the campaign size checked before anything is expanded.

A sweep file names a base scenario, overrides applied to every flight, and what varies: a grid
(every combination) and/or random draws from a generator seeded in the file.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import itertools
import math
import numbers
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator, TypeAdapter, ValidationError, WithJsonSchema

from quadadapt.errors import ScenarioError
from quadadapt.config.fields import MAX_KEY, SafeName, _key_text, Str, fail, record, render, require_tags, short
from quadadapt.config.loading import read_yaml
from quadadapt.config import realism
from quadadapt.config.schema import MAX_LOG_BYTES, SWEEP_ONLY_KEYS, Scenario, _Record, parse_scenario, to_plain

SWEEP_KEYS = ("name", "description", "base", "overrides", "grid", "random", "chunk_size", "threads")
RANDOM_KEYS = ("count", "seed", "vary")
DISTRIBUTIONS = ("uniform", "integers", "choice")

MAX_FLIGHTS = 100_000  # grid combinations × random count: checked before expanding
MAX_CHOICES = 10_000
MAX_UNIFORM = 1e12  # |low|, |high| of uniform draws: high - low stays finite
MAX_INTEGER = 2**62  # |low|, |high| of integer draws: high + 1 stays an int64


def _positive_int(limit: int) -> Any:
    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise fail(f"expected a positive integer, got {short(value)}")
        if value > limit:
            raise fail(f"at most {limit:,}, got {short(value)}")
        return int(value)

    return Annotated[int, BeforeValidator(check), WithJsonSchema({"type": "integer", "minimum": 1, "maximum": limit})]


def _seed(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise fail(f"expected a non-negative integer, got {short(value)}")
    if value >= 2**63:
        raise fail(f"at most 2**63 - 1, got {short(value)}")
    return int(value)


def _dotted(key: Any) -> str:
    if not isinstance(key, str) or not key or len(key) > 200 or any(not p or not p.isprintable() or " " in p for p in key.split(".")):
        raise fail(f"expected a dotted scenario key like controller.alpha, got {short(key)}")
    return key


DottedKey = Annotated[str, BeforeValidator(_dotted)]


def _grid(value: Any) -> Any:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(v, list) and v for v in value.values()):
        raise fail("expected a mapping of dotted scenario keys to non-empty lists of values")
    return value


def _mapping(what: str) -> Any:
    def check(value: Any) -> Any:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise fail(f"expected a mapping{what}, got {type(value).__name__} {short(value)}")
        return value

    return check


def _bound_values(value: Any, kind: str, where: str) -> Any:
    items = value if isinstance(value, list) else [value]
    if isinstance(value, list) and not 1 <= len(value) <= 1000:
        raise fail("expected a number or a list of 1 to 1000 numbers", where)
    for i, x in enumerate(items):
        at = f"{where}[{i}]" if isinstance(value, list) else where
        if kind == "integers":
            if isinstance(x, bool) or not isinstance(x, numbers.Integral):
                raise fail(f"expected an integer, got {type(x).__name__} {short(x)}", at)
            if abs(x) > MAX_INTEGER:
                raise fail(f"must be within ±2**62, got {short(x)}", at)
        else:
            if isinstance(x, bool) or not isinstance(x, numbers.Real):
                raise fail(f"expected a number, got {type(x).__name__} {short(x)}", at)
            if not math.isfinite(float(x)) or abs(float(x)) > MAX_UNIFORM:
                raise fail(f"must be a finite number within ±{MAX_UNIFORM:g}, got {short(x)}", at)
    return value


def _distribution(spec: Any) -> Any:
    """One of ``{uniform: {low, high}}``, ``{integers: {low, high}}``, ``{choice: [...]}``, with
    bounds that draw without overflow."""
    if not isinstance(spec, dict) or len(spec) != 1:
        raise fail(f"expected one of {list(DISTRIBUTIONS)} with its parameters, got {short(spec)}")
    (kind, params), = spec.items()
    if kind not in DISTRIBUTIONS:
        hint = difflib.get_close_matches(str(kind)[:MAX_KEY], DISTRIBUTIONS, n=1)
        raise fail(f"unknown distribution {short(kind)}" + (f"; did you mean {hint[0]!r}?" if hint else ""))
    if kind == "choice":
        if not isinstance(params, list) or not params:
            raise fail("expected a non-empty list", "choice")
        if len(params) > MAX_CHOICES:
            raise fail(f"at most {MAX_CHOICES:,} choices, got {len(params):,}", "choice")
        return spec
    if not isinstance(params, dict) or set(params) != {"low", "high"}:
        raise fail("expected {low: ..., high: ...}", kind)
    low = _bound_values(params["low"], kind, f"{kind}.low")
    high = _bound_values(params["high"], kind, f"{kind}.high")
    lo, hi = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    if lo.shape != hi.shape or np.any(hi < lo):
        raise fail(f"need low <= high of the same shape, got {short(low)} and {short(high)}", kind)
    return spec


_NUMBERS = {"anyOf": [{"type": "number"}, {"type": "array", "items": {"type": "number"}, "minItems": 1}]}
Distribution = Annotated[dict, BeforeValidator(_distribution), WithJsonSchema({"oneOf": [
    {"type": "object", "additionalProperties": False, "required": ["uniform"], "properties": {"uniform": {
        "type": "object", "additionalProperties": False, "required": ["low", "high"], "properties": {"low": _NUMBERS, "high": _NUMBERS}}}},
    {"type": "object", "additionalProperties": False, "required": ["integers"], "properties": {"integers": {
        "type": "object", "additionalProperties": False, "required": ["low", "high"], "properties": {
            "low": {"anyOf": [{"type": "integer"}, {"type": "array", "items": {"type": "integer"}}]},
            "high": {"anyOf": [{"type": "integer"}, {"type": "array", "items": {"type": "integer"}}]}}}}},
    {"type": "object", "additionalProperties": False, "required": ["choice"], "properties": {"choice": {"type": "array", "minItems": 1}}},
]})]


def _vary(value: Any) -> Any:
    if not isinstance(value, dict) or not value:
        raise fail("expected a mapping of dotted scenario keys to distributions")
    return value


@record
class RandomSection(_Record):
    """``count`` flights, each with every ``vary`` key drawn from its distribution."""

    count: _positive_int(MAX_FLIGHTS)
    vary: Annotated[dict[DottedKey, Distribution], BeforeValidator(_vary)]
    seed: Annotated[int, BeforeValidator(_seed), WithJsonSchema({"type": "integer", "minimum": 0})] = 0


def _random_section(value: Any) -> Any:
    if isinstance(value, dict):
        for key, what in (("count", "the number of flights to draw"), ("vary", "the keys to draw and their distributions")):
            if key not in value:
                raise fail(f"missing: {what}", key)
    elif value is not None and not dataclasses.is_dataclass(value):
        raise fail(f"expected a mapping, got {type(value).__name__} {short(value)}")
    return value


@record
class SweepFile(_Record):
    """A sweep file: the base scenario, overrides, and what varies."""

    base: Str(4096)
    name: SafeName | None = None  # default: the file name
    description: Str(10_000) = ""
    overrides: Annotated[dict[str, Any], BeforeValidator(_mapping(" of scenario keys to values"))] = dataclasses.field(default_factory=dict)
    grid: Annotated[dict[DottedKey, list], BeforeValidator(_grid)] = dataclasses.field(default_factory=dict)
    random: Annotated[RandomSection | None, BeforeValidator(_random_section)] = None
    chunk_size: _positive_int(MAX_FLIGHTS) = 250
    threads: _positive_int(1024) = 1

    @property
    def flight_count(self) -> int:
        """Grid combinations × random count, without expanding anything."""
        combos = 1
        for values in self.grid.values():
            combos *= len(values)
            if combos > MAX_FLIGHTS:
                break
        return combos * (self.random.count if self.random is not None else 1)


_SWEEP = TypeAdapter(SweepFile)


@dataclasses.dataclass
class ExpandedSweep:
    """A sweep's flights: raw (plain data, what a chunk is sent), parsed (each validated) and the
    parameters that vary."""

    file: SweepFile
    name: str
    flights: list[dict]
    scenarios: list[Scenario]
    parameters: list[dict]


def _set_path(raw: dict, dotted: str, value: Any) -> None:
    node = raw
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"{dotted}: {part!r} is not a section")
    node[parts[-1]] = value


def _merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in extra.items():
        out[key] = _merge(out.get(key, {}), value) if isinstance(value, dict) and isinstance(out.get(key), dict) else copy.deepcopy(value)
    return out


def _draw(spec: dict, rng: np.random.Generator) -> Any:
    """One draw; the sequence of generator calls is the one sweeps have always made, so a sweep
    file gives the same flights as before."""
    return _drawer(spec)(rng)


def _drawer(spec: dict) -> Any:
    """``rng -> value`` for one distribution, its bounds converted once (validate draws for
    every flight of a sweep; the generator calls are :func:`_draw`'s)."""
    (kind, params), = spec.items()
    if kind == "choice":
        return lambda rng: copy.deepcopy(params[int(rng.integers(len(params)))])
    if kind == "integers":
        low, high = np.asarray(params["low"], dtype=np.int64), np.asarray(params["high"], dtype=np.int64)
        top = high + 1
        if low.ndim:
            return lambda rng: np.asarray(rng.integers(low, top)).tolist()
        return lambda rng: int(np.asarray(rng.integers(low, top)))
    low, high = np.asarray(params["low"], dtype=float), np.asarray(params["high"], dtype=float)
    if low.ndim:
        return lambda rng: np.asarray(rng.uniform(low, high)).tolist()
    return lambda rng: float(np.asarray(rng.uniform(low, high)))


def parse_sweep_file(raw: Any, source: str = "sweep") -> SweepFile:
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: expected a mapping")
    try:
        scenario_keys = _scenario_keys()
        for key in raw:  # unknown keys before a missing base, as before
            if key not in SWEEP_KEYS:
                if key in scenario_keys and "base" not in raw:
                    raise ScenarioError(f"{_key_text(key)}: a scenario's key, not a sweep's: this looks like a scenario "
                                        "file; fly it with quadadapt run (a sweep names its scenario in base:)")
                hint = difflib.get_close_matches(str(key)[:MAX_KEY], SWEEP_KEYS, n=1)
                extra = f"; did you mean {hint[0]!r}?" if hint else f"; known keys: {', '.join(SWEEP_KEYS)}"
                raise ScenarioError(f"{_key_text(key)}: unknown key{extra}")
        if "base" not in raw:
            raise ScenarioError("base: missing: the scenario file every flight starts from")
        parsed = _SWEEP.validate_python(raw)
    except ValidationError as exc:
        raise ScenarioError(f"{source}: {render(exc, SweepFile)}") from None
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    total = parsed.flight_count
    if total > MAX_FLIGHTS:
        where = "random.count" if parsed.random is not None else "grid"
        raise ScenarioError(f"{source}: {where}: the sweep would have more than {MAX_FLIGHTS:,} flights "
                            f"(grid combinations × random count); split it")
    return parsed


def load_sweep(path: str | Path) -> ExpandedSweep:
    """Read a sweep file, check its size, and expand it into validated flights; every failure is
    one :class:`ScenarioError` line starting with the file's path."""
    path = Path(path)
    raw = read_yaml(path, "sweep")
    parsed = parse_sweep_file({} if raw is None else raw, str(path))
    try:
        return expand(parsed, path)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def _base(sweep: SweepFile, path: Path) -> dict:
    """The base scenario's plain data with the overrides merged (every flight starts from it)."""
    base_path = (path.parent / sweep.base).resolve()
    if not base_path.exists():
        raise ScenarioError(f"base: no such scenario file {base_path}")
    try:
        base = read_yaml(base_path, "scenario")
    except ScenarioError as exc:
        raise ScenarioError(f"base: {exc}") from None
    if base is None:
        base = {}
    if not isinstance(base, dict):
        raise ScenarioError(f"base: {base_path}: expected a mapping of keys to values, got {type(base).__name__} {short(base)}")
    base.setdefault("name", base_path.stem)
    return _merge(base, sweep.overrides)


@functools.lru_cache(maxsize=1)
def _summary_columns() -> int:
    from quadadapt.config.log_layout import SUMMARY_COLUMNS

    return sum(SUMMARY_COLUMNS.values())


def _batch_log_columns(scenario: Scenario) -> int:
    """Numbers per logged sample and flight of a batch (sim/batch.py: what summaries need)."""
    columns = _summary_columns() + 3 * len(scenario.estimators)
    if realism.has_realism(scenario):
        columns += 7 + (6 if scenario.events else 0)
    return columns


def _chunk_log_problem(sweep: SweepFile, flights: int, per_flight_values: int) -> str | None:
    """A chunk is one batch whose log is held in memory for all its flights at once: bounded as
    a single flight's log is (schema.MAX_LOG_BYTES)."""
    per_chunk = min(sweep.chunk_size, flights)
    size = per_chunk * per_flight_values * 8
    if size <= MAX_LOG_BYTES:
        return None
    fits = max(1, MAX_LOG_BYTES // max(1, per_flight_values * 8))
    return (f"chunk_size: a chunk of {per_chunk:,} flights would log {per_chunk:,} x {per_flight_values:,} numbers = "
            f"{size / 1e6:,.0f} MB at once, above the {MAX_LOG_BYTES / 1e6:g} MB a batch may log; lower chunk_size to "
            f"at most {fits:,} (or logging.rate_hz, or the duration)")


def expand(sweep: SweepFile, path: Path) -> ExpandedSweep:
    base = _base(sweep, path)

    grid = sweep.grid
    combos = [dict(zip(grid, values)) for values in itertools.product(*grid.values())] or [{}]
    draws: list[dict] = [{}]
    if sweep.random is not None:
        rng = np.random.default_rng(sweep.random.seed)
        vary = sweep.random.vary
        draws = [{k: _draw(spec, rng) for k, spec in vary.items()} for _ in range(sweep.random.count)]

    flights: list[dict] = []
    scenarios: list[Scenario] = []
    parameters: list[dict] = []
    for combo in combos:
        for draw in draws:
            params = {**combo, **draw}
            flight = copy.deepcopy(base)
            for key, value in params.items():
                _set_path(flight, key, value)
            index = len(flights)
            flight["name"] = f"{base['name']}-{index:05d}"
            try:
                scenarios.append(parse_scenario(flight, source=f"flight {index}"))
            except ScenarioError as exc:
                raise ScenarioError(f"{exc} (parameters {short(params)})") from None
            flights.append(flight)
            parameters.append(params)
    largest = max(s.log_samples * _batch_log_columns(s) for s in scenarios)
    problem = _chunk_log_problem(sweep, len(scenarios), largest)
    if problem is not None:
        raise ScenarioError(problem)
    return ExpandedSweep(sweep, sweep.name or path.stem, flights, scenarios, parameters)


def _params(sweep: SweepFile):
    """Each flight's varied values, in flight order, generated as needed (the draws are made
    again for each grid combination from the file's seed: the same values as expand's)."""
    grid = sweep.grid
    for values in itertools.product(*grid.values()):
        combo = dict(zip(grid, values))
        if sweep.random is None:
            yield combo
            continue
        rng = np.random.default_rng(sweep.random.seed)
        drawers = [(k, _drawer(spec)) for k, spec in sweep.random.vary.items()]
        for _ in range(sweep.random.count):
            yield {**combo, **{k: draw(rng) for k, draw in drawers}}


def _with_path(raw: dict, dotted: str, value: Any) -> None:
    """``_set_path`` on a flight that shares its untouched sections with the base: each section
    on the way is copied before it is changed."""
    node = raw
    parts = dotted.split(".")
    for part in parts[:-1]:
        child = node.get(part, {})
        if not isinstance(child, dict):  # (None included, as in _set_path)
            raise ScenarioError(f"{dotted}: {part!r} is not a section")
        child = dict(child)
        node[part] = child
        node = child
    node[parts[-1]] = value


def _with_records(raw: dict, record: Any, varied: set[tuple[str, ...]], prefix: tuple[str, ...] = ()) -> dict:
    """``raw`` with every section that no varied key reaches replaced by the record the base's
    validation built for it (records are accepted as they are: revalidate_instances="never"),
    so that a flight validates only the sections its varied values are in, and their parents."""
    out = dict(raw)
    for key, value in raw.items():
        here = (*prefix, key)
        built = getattr(record, key, None) if isinstance(key, str) else None
        reached = any(v[:len(here)] == here for v in varied)
        if reached:
            if isinstance(value, dict) and dataclasses.is_dataclass(built):
                out[key] = _with_records(value, built, varied, here)
            continue
        if _is_built(built):
            out[key] = built
    if getattr(type(record), "USED_BY", None) is None:  # (where key presence matters, absent stays absent)
        for key in type(record).__pydantic_fields__:
            here = (*prefix, key)
            if key not in out and _is_built(getattr(record, key)) and not any(v[:len(here)] == here for v in varied):
                out[key] = getattr(record, key)  # the default the base got: not built again per flight
    return out


def _is_built(value: Any) -> bool:
    return dataclasses.is_dataclass(value) or (isinstance(value, tuple) and bool(value)
                                               and all(dataclasses.is_dataclass(v) for v in value))


def validate_sweep(path: str | Path) -> tuple[str, int]:
    """What ``quadadapt sweep`` checks before it flies (every flight validated, then the batch
    rules of :meth:`quadadapt.campaign.sweep.Sweep.check_batchable`), with the same first error,
    without holding the flights: each is built, validated and dropped, with the sections no
    varied key touches validated once (a section's validation reads only the section; the
    scenario's cross-field checks still run for every flight). Returns (name, flights)."""
    from quadadapt.config.batching import PER_FLIGHT, first_difference, shared_part

    path = Path(path)
    raw_file = read_yaml(path, "sweep")
    parsed = parse_sweep_file({} if raw_file is None else raw_file, str(path))
    try:
        base = _base(parsed, path)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    keys = list(parsed.grid) + (list(parsed.random.vary) if parsed.random is not None else [])
    touched = [k for k in Scenario.__pydantic_fields__ if k in {key.split(".")[0] for key in keys}]
    try:  # the base's sections, validated once (no cache if the base alone is invalid: exact either way)
        reference = parse_scenario({**base, "name": f"{base['name']}-00000"}, source="base")
        template = _with_records(base, reference, {tuple(k.split(".")) for k in keys})
    except ScenarioError:
        template = base
    total, chunk = parsed.flight_count, parsed.chunk_size
    # Keys at or under a per-flight path change nothing a batch shares (a record's fields are
    # what it was given): then no flight can differ from its chunk's first in a shared field.
    shared_varies = any(not any(tuple(k.split("."))[:len(p)] == p for p in PER_FLIGHT) for k in keys)
    batch_error: str | None = None
    first_plain: Any = None
    chunk_diff = chunk_products = None
    largest = 0
    for index, params in enumerate(_params(parsed)):
        flight = dict(template)
        try:
            for key, value in params.items():
                _with_path(flight, key, value)
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: {exc}") from None
        flight["name"] = f"{base['name']}-{index:05d}"
        try:
            scenario = parse_scenario(flight, source=f"flight {index}")
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: {exc} (parameters {short(params)})") from None
        largest = max(largest, scenario.log_samples * _batch_log_columns(scenario))
        if batch_error is not None:
            continue
        j = index % chunk
        # Only the touched sections can differ between flights (the others are one record).
        plain = shared_part({k: to_plain(getattr(scenario, k)) for k in touched}) if shared_varies else None
        if j == 0:
            first_plain, chunk_diff, chunk_products = plain, None, None
        elif chunk_diff is None and plain != first_plain:
            field = first_difference(first_plain, plain)
            chunk_diff = f"sweep: flight {j} differs from flight 0 in {field}, which one batch must share"
        p = scenario.vehicle.perturbation
        if chunk_products is None and (any(p.products_kg_m2) or any(p.com_offset_m)):
            chunk_products = f"sweep: flight {index}: products of inertia and CoM offsets are not batched; fly it alone"
        if j == chunk - 1 or index == total - 1:
            batch_error = chunk_diff or chunk_products
    problem = _chunk_log_problem(parsed, total, largest)
    if problem is not None:
        raise ScenarioError(f"{path}: {problem}")
    if batch_error is not None:
        raise ScenarioError(f"{path}: {batch_error}")
    return parsed.name or path.stem, total


def _scenario_keys() -> frozenset[str]:
    import dataclasses

    return frozenset(f.name for f in dataclasses.fields(Scenario))


def is_sweep_file(path: str | Path) -> bool:
    """A YAML mapping with a ``base``, ``grid``, ``random`` or ``overrides`` key is a sweep file
    (scenarios have none of them; a sweep whose ``base:`` is misspelt or missing is still one,
    and is told so as a sweep)."""
    try:
        raw = read_yaml(path, "scenario")
    except ScenarioError:
        return False
    return isinstance(raw, dict) and any(k in raw for k in SWEEP_ONLY_KEYS)


def sweep_json_schema() -> dict[str, Any]:
    schema = require_tags(_SWEEP.json_schema(mode="validation"))
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": "https://quadadapt/sweep.schema.json",
            "title": "quadadapt sweep", **{k: v for k, v in schema.items() if k != "title"}}
