"""The scenario and sweep schemas (quadadapt.config): the same values as the hand-written parser
they replace, validation on construction from Python, one-line errors for every bad input,
bounded loading, the JSON Schema, and a property-based fuzz of all of it."""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import re
import subprocess
import sys
import time
import tracemalloc
import types
from pathlib import Path
from typing import Any, Literal

import pytest
import yaml

from quadadapt.cli import main
from quadadapt.config import (Bound, ControllerSection, IdentitySensorSection, PaperEstimatorSection, ProjectionSection,
                              Scenario, SimulationSection, TrajectorySection, dump_scenario, load_scenario, parse_scenario,
                              replace, scenario_json_schema, to_plain)
from quadadapt.config import sweepfile
from quadadapt.config.fields import Num, TaggedUnion, record
from quadadapt.config.loading import MAX_FILE_BYTES, parse_yaml
from quadadapt.config.schema import _Record
from quadadapt.errors import ScenarioError

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
SWEEPS = sorted((ROOT / "sweeps").glob("*.yaml"))
OLD_COMMIT = "3a508ef"  # the last commit with the hand-written parser
MAX_LINE = 600  # an error line: the file's path plus a bounded message


def one_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text and len(text) <= MAX_LINE, text[:2000]
    return text


# ---------------------------------------------------------------------------- same values as before
_OLD: dict[str, Path] = {}


def _old_module(name: str):
    """A module of the old flat package (commit OLD_COMMIT), imported from a copy of that tree as
    the package ``quadadapt_old`` (its relative imports then resolve inside the copy)."""
    import importlib
    import tarfile
    import tempfile

    if "root" not in _OLD:
        target = Path(tempfile.mkdtemp(prefix="quadadapt-old-"))
        try:
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", OLD_COMMIT], capture_output=True, check=True).stdout
        except (OSError, subprocess.CalledProcessError):
            pytest.skip(f"the old implementation ({OLD_COMMIT}) is not in this checkout's history")
        with tarfile.open(fileobj=__import__("io").BytesIO(archive)) as tar:
            tar.extractall(target)
        (target / "quadadapt").rename(target / "quadadapt_old")
        (target / "quadadapt_old" / "__init__.py").write_text("")  # skip the old top-level re-exports
        sys.path.insert(0, str(target))
        _OLD["root"] = target
    module = importlib.import_module(f"quadadapt_old.{name}")
    # The old vehicle module finds the model next to the package, as the copy has it.
    return module


# The realism scenarios (issue 11) use sections the old parser never had.
OLD_SCENARIOS = [p for p in SCENARIOS if p.stem in ("circle", "hover", "identify", "paper")]  # what the old parser read


@pytest.mark.parametrize("path", OLD_SCENARIOS, ids=[p.stem for p in OLD_SCENARIOS])
def test_shipped_scenarios_load_to_the_values_of_the_old_parser(path):
    old = _old_module("scenario")
    before, after = old.load_scenario(path), load_scenario(path)
    plain = to_plain(after)
    assert plain.pop("sensors") == {"type": "identity"} and plain.pop("estimators") == []  # the new, default sections
    # New controller keys, at their defaults: the paper's law as before.
    controller = plain["controller"]
    assert controller.pop("robust") == {"sigma_1_s": 0.0, "e_mod_gain": 0.0, "dead_zone_rad_s": 0.0}
    assert controller.pop("estimator") == "paper" and controller["projection"].pop("consistent") is False
    assert controller.pop("delay_compensation") is None  # off (issue 19)
    assert controller.pop("trust_gate") == {"enabled": True, "ci95_rel_max": 0.1}  # not used by the paper's law
    assert (plain.pop("actuation"), plain.pop("wind"), plain.pop("events")) == (  # realism (issue 11): none
        {"delay_periods": 0}, {"constant_m_s": [0.0, 0.0, 0.0], "dryden": None, "gusts": []}, [])
    # The vehicle model (issue 20): the Table 1 quadrotor, its yaw coefficient d/b as before.
    assert plain["vehicle"].pop("model") == "quadrotor" and plain["vehicle"]["nominal"].pop("torque_to_thrust_m") is None
    assert plain == old.to_plain(before)
    for line in old.dump_scenario(before).splitlines():
        assert line in dump_scenario(after).splitlines()
    for method in ("perturbation", "rotor_params", "stability_warnings"):
        assert repr(getattr(after, method)()) == repr(getattr(before, method)())  # classes of two packages
    nominal = after.nominal()  # the old fields as before; the model's (issue 20) at the quadrotor's
    assert repr(before.nominal()) == repr(nominal).split(", torque_to_thrust_m=")[0] + ")"
    assert (nominal.torque_to_thrust_m, nominal.model, nominal.rotor_positions_m) == (None, "quadrotor", None)
    assert (after.control_dt_s, after.steps_per_control, after.controls_per_log) == (
        before.control_dt_s, before.steps_per_control, before.controls_per_log)
    w1, w2 = after.initial_estimates()
    assert (w1 == before.initial_estimates()[0]).all() and (w2 == before.initial_estimates()[1]).all()
    # The bridge to the objects (control law and estimator parameters) gives the old gains.
    from quadadapt.config import build

    old_gains, law, paper = before.gains(), build.law_gains([after]), build.paper_params([after])
    for name in ("kp", "kd", "k_eta"):
        assert tuple(getattr(old_gains, name)) == getattr(law, name)
    for name in ("angle_filter_wn_rad_s", "angle_filter_zeta", "rate_filter_wn_rad_s", "rate_filter_zeta", "alpha",
                 "tilt_limit_rad"):
        assert getattr(old_gains, name) == getattr(law, name), name
    for name in ("gamma1", "gamma2", "law", "adapt", "projection", "w1_bound", "pause_on_saturation"):
        assert getattr(old_gains, name) == getattr(paper, name), name
    assert tuple(old_gains.inertia_min_kg_m2) == paper.inertia_min_kg_m2
    assert tuple(old_gains.inertia_max_kg_m2) == paper.inertia_max_kg_m2
    assert repr(after.trajectory_fn()) == repr(before.trajectory_fn())


def test_shipped_sweeps_expand_to_the_flights_of_the_old_parser():
    old = _old_module("sweep")
    from quadadapt.campaign.sweep import Sweep

    for path in SWEEPS:
        before, after = old.Sweep(path), Sweep(path)
        assert after.flights == before.flights and after.parameters == before.parameters
        assert (after.name, after.chunk_size, after.threads) == (before.name, before.chunk_size, before.threads)


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_dump_loads_back_equal(path, tmp_path):
    base = load_scenario(path)
    extra = {"type": "paper", "name": "slow", "gamma1": 1.0}
    scenario = base.replace({"estimators": [*(to_plain(e) for e in base.estimators), extra]})
    copy = tmp_path / "resolved.yaml"
    copy.write_text(dump_scenario(scenario))
    assert load_scenario(copy) == scenario
    assert scenario.estimators[-1].gamma1 == 1.0 and scenario.estimators[-1].projection == ProjectionSection()


# ---------------------------------------------------------------------------- one-line errors
BAD_SCENARIOS = {
    "list_index": ("controller: {kp: [1, -2, 3]}\n", "controller.kp[1]: must be > 0, got -2.0"),
    "yaml_1_1_float": ("simulation: {timestep_s: 1e-4}\n", "write 1.0e-4"),
    "estimator_typo": ("estimators:\n  - {type: paper}\n  - {type: paper, name: b, gama1: 3}\n",
                       "estimators[1].gama1: unknown key; did you mean 'gamma1'?"),
    "estimator_type": ("estimators:\n  - {type: papr}\n", "estimators[0].type: must be one of ['paper', 'rls', 'iv', 'composite', 'concurrent', 'drem', 'custom'], got 'papr' (did you mean 'paper'?)"),
    "estimator_no_type": ("estimators:\n  - {name: x}\n", "estimators[0].type: missing"),
    "estimator_names": ("estimators:\n  - {type: paper, name: a}\n  - {type: paper, name: a}\n", "estimators[1].name: 'a' is already the name of estimators[0]"),
    "estimator_control_role_name": ("estimators:\n  - {type: paper}\n",
                                    "estimators[0].name: 'paper' is the control role's name (the controller section's law)"),
    "rls_named_paper": ("estimators:\n  - {type: rls, name: paper}\n", "estimators[0].name: 'paper' is the control role's name"),
    "estimator_bound": ("estimators:\n  - {type: paper, gamma2: 0}\n", "estimators[0].gamma2: must be > 0, got 0.0"),
    "estimator_law": ("estimators:\n  - {type: paper, law: corected}\n", "estimators[0].law: must be one of ['corrected', 'printed']"),
    "estimator_projection": ("estimators:\n  - {type: paper, projection: {inertia_max_scale: 0.1}}\n",
                             "estimators[0].projection.inertia_max_scale: must exceed inertia_min_scale"),
    "estimators_not_list": ("estimators: {type: paper}\n", "estimators: expected a list of estimators"),
    "sensor_type": ("sensors: {type: kalman}\n", "sensors.type: must be one of ['identity', 'realistic'], got 'kalman'"),
    "sensor_key": ("sensors: {type: identity, noise: 1.0}\n", "sensors.noise: unknown key"),
    "scale_and_inertia": ("vehicle:\n  perturbation: {inertia_scale: 1.2, inertia_kg_m2: [0.01, 0.01, 0.01]}\n",
                          "vehicle.perturbation.inertia_scale: not used when inertia_kg_m2 is given"),
    "scale_and_mass": ("vehicle:\n  perturbation: {mass_scale: 1.2, mass_kg: 1.0}\n", "vehicle.perturbation.mass_scale: not used when mass_kg is given"),
    "euler_unused": ("initial_state: {euler_rad: [0.1, 0, 0]}\n", "initial_state.euler_rad: not used by attitude 'trajectory'"),
    "min_above_max": ("expect: {position_rmse_m: {min: 2.0, max: 1.0}}\n", "expect.position_rmse_m.min: min 2 exceeds max 1"),
    "min_above_max_axis": ("expect: {inertia_error_pct: {min: [0, 3, 0], max: 2}}\n", "expect.inertia_error_pct.min[1]: min 3 exceeds max 2"),
    "name_path": ("name: ../../x\n", "name: must be usable as a folder name"),
    "name_dots": ("name: ..\n", "name: must be usable as a folder name"),
    "name_long": ("name: " + "x" * 300 + "\n", "name: at most 128"),
    "rate_tiny": ("logging: {rate_hz: 1.0e-308}\n", "logging.rate_hz: must be >= 0.001, got 1e-308"),
    "control_rate_huge": ("simulation: {control_rate_hz: 1.0e+308}\n", "simulation.control_rate_hz: must be <= 1000000, got 1e+308"),
    "timestep_tiny": ("simulation: {timestep_s: 1.0e-301}\n", "simulation.timestep_s: must be >= 1e-06"),
    "filter_huge": ("controller: {rate_filter: {wn_rad_s: 1.0e+308}}\n", "controller.rate_filter.wn_rad_s: must be <= 100000"),
    "period_tiny": ("trajectory: {type: circle, period_s: 1.0e-308}\n", "trajectory.period_s: must be >= 0.001"),
    "duration_huge": ("simulation: {duration_s: 1.0e+6}\n", "simulation.duration_s: must be <= 100000"),
    "mass_tiny": ("vehicle: {nominal: {mass_kg: 1.0e-9}}\n", "vehicle.nominal.mass_kg: must be >= 0.001"),
    "true_mass_tiny": ("vehicle: {perturbation: {mass_scale: 0.001}}\n", "vehicle.perturbation.mass_scale: the true mass"),
    "inertia_tiny": ("vehicle: {perturbation: {inertia_kg_m2: 1.0e-12}}\n", "vehicle.perturbation.inertia_kg_m2[0]: must be >= 1e-07"),
    "nominal_triangle": ("vehicle: {nominal: {inertia_kg_m2: [0.003, 0.003, 0.0129]}}\n", "vehicle.nominal.inertia_kg_m2: breaks the triangle"),
    "products": ("vehicle: {perturbation: {products_kg_m2: [0.01, 0, 0]}}\n", "vehicle.perturbation.products_kg_m2: tensor is not positive definite"),
    "tau_tiny": ("rotors: {tau_m_s: 1.0e-300}\n", "rotors.tau_m_s: must be 0 (no lag) or at least 1e-06 s"),
    "seed_huge": ("seed: 100000000000000000000000000000\n", "seed: must be <= 9223372036854775807"),
    "infinite": ("controller: {alpha: .inf}\n", "controller.alpha: must be finite, got inf"),
    "nan": ("controller: {alpha: .nan}\n", "controller.alpha: must be finite, got nan"),
    "duplicate_key": ("controller: {alpha: 10}\nseed: 1\ncontroller: {alpha: 20}\n", "duplicate key 'controller'"),
    "duplicate_nested": ("controller:\n  alpha: 1\n  alpha: 2\n", "at line 3, column 3: duplicate key 'alpha'"),
    "python_tag": ("!!python/object/apply:os.system ['true']\n", "could not determine a constructor"),
    "long_key": ("controller:\n  ? " + "k" * 5000 + "\n  : 1\n", "unknown key; known keys: kp, kd"),
    "newline_key": ('controller:\n  "a\\nb": 1\n', "controller.'a\\nb': unknown key"),
    "deep": ("controller: {kp: " + "[" * 200 + "]" * 200 + "}\n", "nested deeper than 32 levels"),
    "self_alias": ("a: &a [*a]\n", "an alias refers to a node that contains it"),
    "huge_integer": ("seed: " + "9" * 5000 + "\n", "an integer with more than 4300 digits"),
    "unhashable_key": ("? [1, 2]\n: 3\n", "found unhashable key"),
    "top_level_list": ("- 1\n- 2\n", "expected a mapping of keys to values, got list [1, 2]"),
    "huge_value_echo": ("controller: {law: " + "x" * 100_000 + "}\n", "controller.law: must be one of"),
    "bound_empty": ("expect: {w1_error: {}}\n", "expect.w1_error: give max, min, or both"),
}


def alias_bomb(levels: int) -> str:
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


BAD_SCENARIOS["alias_bomb"] = (alias_bomb(9), "more than 100,000 values once aliases are expanded")


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenario_is_one_line_exit_2(case, tmp_path, capsys):
    text, expected = BAD_SCENARIOS[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    start = time.perf_counter()
    assert main(["validate", str(path)]) == 2
    assert time.perf_counter() - start < 5
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and len(err) <= MAX_LINE, err[:2000]
    assert err.startswith(f"error: {path}: ")
    assert expected in err


def test_a_message_never_echoes_an_unbounded_value(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("controller: {law: " + "x" * 100_000 + "}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert len(one_line(info.value)) < 300


def test_alias_bomb_is_refused_fast_in_bounded_memory():
    text = alias_bomb(12)  # 9**12 values if expanded
    tracemalloc.start()
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match="once aliases are expanded"):
        parse_yaml(text)
    elapsed = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert elapsed < 1.0 and peak < 20 * 2**20


def _bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    files = {}
    (tmp_path / "adir").mkdir()
    files["directory"] = (tmp_path / "adir", "is a directory, not a scenario file")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    files["fifo"] = (fifo, "is not a regular file")
    big = tmp_path / "big.yaml"
    big.write_bytes(b"# padding\n" * (MAX_FILE_BYTES // 10 + 1))
    files["too_large"] = (big, "scenario files are limited to 1,048,576 bytes")
    utf16 = tmp_path / "utf16.yaml"
    utf16.write_text("seed: 1\n", encoding="utf-16")
    files["utf16"] = (utf16, "is UTF-16 text; save it as UTF-8")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)))
    files["binary"] = (binary, "is a binary file")
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes("description: Gr\xfc\xdfe\n".encode("latin-1"))
    files["latin1"] = (latin1, "is not UTF-8 text (byte 0xfc at offset 15)")
    files["missing"] = (tmp_path / "nope.yaml", "no such scenario file")
    return files


def test_bad_files_are_one_line_exit_2(tmp_path, capsys):
    for name, (path, expected) in _bad_files(tmp_path).items():
        start = time.perf_counter()
        assert main(["validate", str(path)]) == 2, name
        assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2, name
        assert time.perf_counter() - start < 5, name
        for line in capsys.readouterr().err.strip().splitlines():
            assert line.startswith(f"error: {path}: ") and expected in line, (name, line)
    assert not (tmp_path / "out").exists()


def test_a_name_from_an_unusable_file_name_says_so(tmp_path):
    path = tmp_path / ".hidden.yaml"
    path.write_text("seed: 1\n")
    with pytest.raises(ScenarioError, match=r"the file name gives the scenario's name \(no name: key\), but it must be usable"):
        load_scenario(path)
    path.write_text("name: ok\n")
    assert load_scenario(path).name == "ok"


def test_utf8_with_bom_and_non_ascii_text_load(tmp_path):
    path = tmp_path / "bom.yaml"
    path.write_bytes("\ufeffdescription: Schwebeflug über dem Boden\n".encode("utf-8"))
    assert load_scenario(path).description == "Schwebeflug über dem Boden"


# ---------------------------------------------------------------------------- records from Python
PYTHON_VS_YAML = [
    (lambda: Scenario(simulation=SimulationSection(timestep_s=3e-4)), "simulation: {timestep_s: 0.0003}\n"),
    (lambda: Scenario(controller=ControllerSection(alpha=1e4)), "controller: {alpha: 10000}\n"),
    (lambda: Scenario().replace({"logging.rate_hz": 300.0}), "logging: {rate_hz: 300}\n"),
    (lambda: Scenario().with_variant("fixed-nomial"), "controller: {variant: fixed-nomial}\n"),
    (lambda: Scenario().replace({"vehicle.perturbation.inertia_kg_m2": [0.003, 0.003, 0.0129]}),
     "vehicle: {perturbation: {inertia_kg_m2: [0.003, 0.003, 0.0129]}}\n"),
    (lambda: Scenario(estimators=(PaperEstimatorSection(), PaperEstimatorSection())),
     "estimators: [{type: paper}, {type: paper}]\n"),
]


@pytest.mark.parametrize("case", range(len(PYTHON_VS_YAML)))
def test_records_built_in_python_give_the_yaml_errors(case):
    build, text = PYTHON_VS_YAML[case]
    with pytest.raises(ScenarioError) as from_python:
        build()
    with pytest.raises(ScenarioError) as from_yaml:
        parse_scenario(yaml.safe_load(text), source="file.yaml")
    python, yaml_ = one_line(from_python.value), one_line(from_yaml.value)
    assert python.split(": ", 1)[1] == yaml_.split(": ", 1)[1]
    assert python.startswith("Scenario: ") and yaml_.startswith("file.yaml: ")


@pytest.mark.parametrize("build,expected", [
    (lambda: dataclasses.replace(Scenario().simulation, duration_s=-1), "SimulationSection: duration_s: must be > 0, got -1.0"),
    (lambda: replace(Scenario().simulation, duration_s=0), "SimulationSection: duration_s: must be > 0, got 0.0"),
    (lambda: SimulationSection(duration_s="10"), "SimulationSection: duration_s: expected a number, got str '10'"),
    (lambda: ControllerSection(alpah=3), "ControllerSection: alpah: unknown key; did you mean 'alpha'?"),
    (lambda: ControllerSection(kp=(1, 2)), "ControllerSection: kp: expected a number or a list of 3 numbers"),
    (lambda: TrajectorySection(type="hover", radius_m=3), "TrajectorySection: radius_m: not used by type 'hover'"),
    (lambda: ProjectionSection(True, 0.5, 0.4), "ProjectionSection: inertia_max_scale: must exceed inertia_min_scale (0.5)"),
    (lambda: Bound(min=3, max=2), "Bound: min: min 3 exceeds max 2"),
    (lambda: PaperEstimatorSection(name="a/b"), "PaperEstimatorSection: name: must be usable as a folder name"),
    (lambda: dataclasses.replace(Scenario(), sensors={"type": "gps"}), "Scenario: sensors.type: must be one of ['identity', 'realistic']"),
])
def test_every_construction_path_validates(build, expected):
    with pytest.raises(ScenarioError) as info:
        build()
    assert one_line(info.value).startswith(expected)


def test_copies_are_validated_and_there_is_no_unvalidated_copy():
    s = load_scenario(ROOT / "scenarios" / "identify.yaml")
    assert not hasattr(s, "model_copy") and not hasattr(s.simulation, "model_copy")
    baseline = s.with_variant("fixed-true")
    assert baseline.controller.variant == "fixed-true" and baseline.name == s.name
    with pytest.raises(ScenarioError, match="discrete rate loop is unstable"):
        dataclasses.replace(s, controller=dataclasses.replace(s.controller, alpha=2000.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.simulation.duration_s = -1  # type: ignore[misc]


def test_bench_duration_zero_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:  # refused by the argument parser, before any flight
        main(["bench", str(ROOT / "scenarios" / "hover.yaml"), "--duration", "0", "--json", str(tmp_path / "b.json")])
    assert info.value.code == 2
    assert capsys.readouterr().err.strip() == "error: argument --duration: expected a finite number > 0, got '0'"


def test_a_new_union_member_is_one_class_and_one_line():
    """How the next issues add an estimator: a record with ``type: Literal[...]``, named in the
    members tuple; the union's dispatch, errors and schema follow."""
    from pydantic import TypeAdapter

    @record
    class LeastSquares(_Record):
        type: Literal["least-squares"] = "least-squares"
        forgetting: Num(gt=0, le=1) = 0.99

    adapter = TypeAdapter(tuple[TaggedUnion((PaperEstimatorSection, LeastSquares)), ...])
    got = adapter.validate_python([{"type": "paper"}, {"type": "least-squares", "forgetting": 0.9}])
    assert isinstance(got[0], PaperEstimatorSection) and got[1].forgetting == 0.9
    schema = adapter.json_schema()
    assert set(schema["items"]["discriminator"]["mapping"]) == {"paper", "least-squares"}


def test_sensors_and_estimators_defaults():
    s = Scenario()
    assert s.sensors == IdentitySensorSection() and s.estimators == ()
    assert parse_scenario({"sensors": None, "estimators": None}) == s
    assert parse_scenario({"sensors": {}}) == s


# ---------------------------------------------------------------------------- sweeps
IDENTIFY = ROOT / "scenarios" / "identify.yaml"
B = f"base: {IDENTIFY}\n"
BAD_SWEEPS = {
    "count_huge": (B + "random: {count: 1000000000, vary: {seed: {integers: {low: 0, high: 10}}}}\n", "random.count: at most 100,000, got 1000000000"),
    "grid_huge": (B + "grid:\n" + "".join(f"  controller.k{k}: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n" for k in ("p", "d", "_eta"))
                  + "  controller.alpha: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n  seed: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n"
                  + "  controller.gamma1: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n", "grid: the sweep would have more than 100,000 flights"),
    "grid_times_count": (B + "grid: {seed: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}\nrandom: {count: 20000, vary: {controller.alpha: {choice: [1]}}}\n",
                         "random.count: the sweep would have more than 100,000 flights"),
    "string_bound": (B + "random: {count: 2, vary: {controller.alpha: {uniform: {low: a, high: 3}}}}\n",
                     "random.vary.controller.alpha.uniform.low: expected a number, got str 'a'"),
    "nan_bound": (B + "random: {count: 2, vary: {controller.alpha: {uniform: {low: .nan, high: 3}}}}\n", "uniform.low: must be a finite number"),
    "int_bound_huge": (B + "random: {count: 2, vary: {seed: {integers: {low: 0, high: 1000000000000000000000000000000}}}}\n",
                       "random.vary.seed.integers.high: must be within ±2**62"),
    "int_bound_float": (B + "random: {count: 2, vary: {seed: {integers: {low: 0, high: 1.5}}}}\n", "integers.high: expected an integer, got float 1.5"),
    "int_bound_1e30_float": (B + "random: {count: 2, vary: {seed: {integers: {low: 0, high: 1.0e+30}}}}\n", "integers.high: expected an integer"),
    "low_above_high": (B + "random: {count: 2, vary: {seed: {integers: {low: 5, high: 1}}}}\n", "need low <= high of the same shape"),
    "distribution": (B + "random: {count: 2, vary: {seed: {gauss: 1}}}\n", "random.vary.seed: unknown distribution 'gauss'"),
    "no_count": (B + "random: {vary: {seed: {choice: [1]}}}\n", "random.count: missing"),
    "count_bool": (B + "random: {count: true, vary: {seed: {choice: [1]}}}\n", "random.count: expected a positive integer, got True"),
    "count_string": (B + "random: {count: '10', vary: {seed: {choice: [1]}}}\n", "random.count: expected a positive integer, got '10'"),
    "random_key": (B + "random: {count: 2, sed: 1, vary: {seed: {choice: [1]}}}\n", "random.sed: unknown key; did you mean 'seed'?"),
    "empty_choice": (B + "random: {count: 2, vary: {seed: {choice: []}}}\n", "random.vary.seed.choice: expected a non-empty list"),
    "grid_empty": (B + "grid: {controller.alpha: []}\n", "grid: expected a mapping of dotted scenario keys to non-empty lists"),
    "grid_key": (B + "grid: {controller..alpha: [1]}\n", "expected a dotted scenario key"),
    "not_a_section": (B + "grid: {controller.alpha.x: [1]}\n", "controller.alpha.x: 'alpha' is not a section"),
    "overrides": (B + "overrides: [1]\n", "overrides: expected a mapping"),
    "threads": (B + "threads: 0\n", "threads: expected a positive integer, got 0"),
    "name": (B + "name: ../x\n", "name: must be usable as a folder name"),
    "base_invalid": ("base: base.yaml\n", "base: "),
    "base_list": ("base: list.yaml\n", "expected a mapping of keys to values, got list"),
    "base_dir": ("base: adir\n", "is a directory, not a scenario file"),
    "flight": (B + "grid: {controller.alpha: [-1.0]}\n", "flight 0: controller.alpha: must be > 0, got -1.0 (parameters {'controller.alpha': -1.0})"),
    "batch_rule": (B + "grid: {simulation.duration_s: [1.0, 2.0]}\n", "flight 1 differs from flight 0 in simulation.duration_s"),
    "products": (B + "grid: {vehicle.perturbation.products_kg_m2: [[0.0001, 0, 0]]}\n", "products of inertia and CoM offsets are not batched"),
    "duplicate": (B + B, "duplicate key 'base'"),
}


@pytest.mark.parametrize("case", sorted(BAD_SWEEPS))
def test_bad_sweep_is_one_line_exit_2_in_validate_as_in_sweep(case, tmp_path, capsys):
    text, expected = BAD_SWEEPS[case]
    (tmp_path / "base.yaml").write_text("controller: {alpha: [\n")
    (tmp_path / "list.yaml").write_text("- 1\n")
    (tmp_path / "adir").mkdir()
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    commands = [["validate", str(path)]]
    if case not in ("batch_rule", "products"):  # these two would fly first and fail at the batch
        commands.append(["sweep", str(path), "--out", str(tmp_path / "out")])
    for command in commands:
        start = time.perf_counter()
        assert main(command) == 2
        assert time.perf_counter() - start < 5
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and len(err) <= MAX_LINE, err[:2000]
        assert err.startswith(f"error: {path}: ") and expected in err, err
    assert not (tmp_path / "out").exists()


def test_validate_accepts_the_shipped_sweeps(capsys):
    assert main(["validate", *map(str, SWEEPS)]) == 0
    out = capsys.readouterr().out
    assert "(sweep inertia-1000, 1000 flights)" in out and "(sweep small, 6 flights)" in out


# ---------------------------------------------------------------------------- JSON Schema
def check_json_schema(value: Any, schema: dict, root: dict, path: str = "$") -> list[str]:
    """The subset of JSON Schema 2020-12 that the exported schemas use (no jsonschema
    dependency): enough to show that a document conforms."""
    if "$ref" in schema:
        ref = schema["$ref"]
        assert ref.startswith("#/$defs/"), ref
        return check_json_schema(value, root["$defs"][ref.split("/")[-1]], root, path)
    problems: list[str] = []
    kinds = {"null": lambda v: v is None, "boolean": lambda v: isinstance(v, bool),
             "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
             "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
             "string": lambda v: isinstance(v, str), "array": lambda v: isinstance(v, list),
             "object": lambda v: isinstance(v, dict)}
    if "type" in schema:
        allowed = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(kinds[t](value) for t in allowed):
            return [f"{path}: not {allowed}"]
    if "const" in schema and value != schema["const"]:
        problems.append(f"{path}: not {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        problems.append(f"{path}: not in {schema['enum']}")
    for key, ok in (("minimum", lambda v, b: v >= b), ("maximum", lambda v, b: v <= b),
                    ("exclusiveMinimum", lambda v, b: v > b), ("exclusiveMaximum", lambda v, b: v < b)):
        if key in schema and kinds["number"](value) and not ok(value, schema[key]):
            problems.append(f"{path}: {key} {schema[key]}")
    if isinstance(value, str):
        if len(value) > schema.get("maxLength", len(value)) or len(value) < schema.get("minLength", 0):
            problems.append(f"{path}: length")
        if "pattern" in schema and not re.search(schema["pattern"], value):
            problems.append(f"{path}: pattern")
    if isinstance(value, list):
        if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", len(value)):
            problems.append(f"{path}: item count")
        prefix = schema.get("prefixItems", [])
        for i, item in enumerate(value):
            sub = prefix[i] if i < len(prefix) else schema.get("items")
            if isinstance(sub, dict):
                problems += check_json_schema(item, sub, root, f"{path}[{i}]")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for key in schema.get("required", []):
            if key not in value:
                problems.append(f"{path}.{key}: required")
        for key, item in value.items():
            if key in props:
                problems += check_json_schema(item, props[key], root, f"{path}.{key}")
            elif schema.get("additionalProperties") is False:
                problems.append(f"{path}.{key}: not allowed")
            elif isinstance(schema.get("additionalProperties"), dict):
                problems += check_json_schema(item, schema["additionalProperties"], root, f"{path}.{key}")
    for key in ("anyOf", "oneOf"):
        if key in schema:
            passing = sum(not check_json_schema(value, s, root, path) for s in schema[key])
            if passing == 0 or (key == "oneOf" and passing > 1):
                problems.append(f"{path}: {key} ({passing} match)")
    for sub in schema.get("allOf", []):
        problems += check_json_schema(value, sub, root, path)
    return problems


def _structurally_valid(schema: Any, root: dict) -> None:
    """Every keyword is one this subset knows and every reference resolves."""
    known = {"$schema", "$id", "$defs", "$ref", "title", "description", "type", "properties", "additionalProperties",
             "required", "default", "enum", "const", "anyOf", "oneOf", "allOf", "items", "prefixItems", "minItems",
             "maxItems", "minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum", "minLength", "maxLength",
             "pattern", "discriminator"}
    if isinstance(schema, dict):
        assert set(schema) <= known, set(schema) - known
        if "$ref" in schema:
            assert schema["$ref"].split("/")[-1] in root["$defs"]
        for key, value in schema.items():
            if key in ("properties", "$defs"):
                for sub in value.values():
                    _structurally_valid(sub, root)
            elif key not in ("default", "enum", "const", "discriminator"):
                _structurally_valid(value, root)
    elif isinstance(schema, list):
        for sub in schema:
            _structurally_valid(sub, root)


def test_schema_command_prints_a_schema_that_validates_every_shipped_file(capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema == scenario_json_schema() and schema["$schema"].endswith("2020-12/schema")
    _structurally_valid(schema, schema)
    for path in SCENARIOS:
        raw = yaml.safe_load(path.read_text())
        assert check_json_schema(raw, schema, schema) == [], path
        assert check_json_schema(to_plain(load_scenario(path)), schema, schema) == [], path
    for text, _ in (BAD_SCENARIOS["estimator_typo"], BAD_SCENARIOS["sensor_type"], BAD_SCENARIOS["rate_tiny"]):
        assert check_json_schema(yaml.safe_load(text), schema, schema), text
    assert main(["schema", "--sweep"]) == 0
    sweep_schema = json.loads(capsys.readouterr().out)
    _structurally_valid(sweep_schema, sweep_schema)
    for path in SWEEPS:
        assert check_json_schema(yaml.safe_load(path.read_text()), sweep_schema, sweep_schema) == [], path


# ---------------------------------------------------------------------------- fuzz
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

OUTCOMES: collections.Counter = collections.Counter()
KNOWN_KEYS = sorted({name for cls in (Scenario, ControllerSection, SimulationSection, TrajectorySection)
                     for name in cls.__pydantic_fields__} | {"base", "grid", "random", "count", "vary", "uniform", "low", "high"})
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e3, max_value=1e3),
    st.sampled_from([0, 1, -1, 0.0, 1e-308, 1e308, -1e308, 5e-324, 1e-300, 1e300, 2**63, 2**64, 10**30, 1e-7, 1e-6, 1e6]),
    st.integers(),
    st.integers(min_value=-10, max_value=10**6),
)
LEAVES = st.one_of(NUMBERS, st.booleans(), st.none(), st.text(max_size=20), st.sampled_from(KNOWN_KEYS))
VALUES = st.recursive(LEAVES, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                      st.dictionaries(st.one_of(st.sampled_from(KNOWN_KEYS), st.text(max_size=8)), inner, max_size=3)),
                      max_leaves=8)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _mutate(doc: Any, data: st.DataObject, rounds: int) -> Any:
    for _ in range(rounds):
        paths = _paths(doc)
        path = data.draw(st.sampled_from(paths))
        op = data.draw(st.sampled_from(["delete", "replace", "insert", "rename", "number"]))
        if not path:
            if op == "replace":
                doc = data.draw(VALUES)
            continue
        parent = doc
        for step in path[:-1]:
            parent = parent[step]
        last = path[-1]
        if op == "delete":
            del parent[last]
        elif op == "replace":
            parent[last] = data.draw(VALUES)
        elif op == "number":
            parent[last] = data.draw(NUMBERS)
        elif op == "insert" and isinstance(parent[last], dict):
            parent[last][data.draw(st.one_of(st.sampled_from(KNOWN_KEYS), st.text(max_size=12)))] = data.draw(VALUES)
        elif op == "insert" and isinstance(parent[last], list):
            parent[last].insert(data.draw(st.integers(0, len(parent[last]))), data.draw(VALUES))
        elif op == "rename" and isinstance(parent, dict):
            key = str(last)
            new = key[:-1] if len(key) > 1 and data.draw(st.booleans()) else key + data.draw(st.text(max_size=2))
            parent[new] = parent.pop(last)
    return doc


def _outcome(test: str, build) -> Any:
    """Run ``build``; a valid result or a one-line ScenarioError are fine, anything else fails."""
    try:
        result = build()
    except ScenarioError as exc:
        one_line(exc)
        OUTCOMES[(test, "refused with one line")] += 1
        return None
    OUTCOMES[(test, "valid")] += 1
    return result


def _check_valid_scenario(s: Scenario, through_text: bool = True) -> None:
    """A valid scenario must also survive what a run does first: its domain objects, its
    resolved file loading back, and the JSON Schema accepting it."""
    from quadadapt.config import build

    s.nominal(), s.perturbation(), s.rotor_params(), s.stability_warnings()
    build.law_gains([s]), build.paper_params([s])
    ref = s.trajectory_fn()
    ref(0.0), ref(s.simulation.duration_s)
    assert parse_scenario(yaml.safe_load(dump_scenario(s)) if through_text else to_plain(s)) == s
    schema = _SCHEMA()
    assert check_json_schema(to_plain(s), schema, schema) == []


_schema_cache: dict = {}


def _SCHEMA() -> dict:
    if not _schema_cache:
        _schema_cache.update(scenario_json_schema())
    return _schema_cache


SHIPPED_RAW = [yaml.safe_load(p.read_text()) for p in SCENARIOS]
FULL_RAW = [to_plain(load_scenario(p)) for p in SCENARIOS]  # every key present, so every number is a target
SWEEP_RAW = [{**yaml.safe_load(p.read_text()), "base": str(IDENTIFY)} for p in SWEEPS]
FUZZ = dict(deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
SMALL_SWEEP_LIMIT = 40  # the fuzz expands sweeps with this bound instead of 100,000 (same code path)


def _fuzz_scenarios(data: st.DataObject, label: str) -> None:
    import copy

    base = copy.deepcopy(data.draw(st.sampled_from(SHIPPED_RAW + FULL_RAW)))
    doc = _mutate(base, data, data.draw(st.integers(1, 4)))
    via_text = data.draw(st.booleans())

    def build():
        raw = doc
        if via_text:
            try:
                raw = parse_yaml(yaml.safe_dump(doc, allow_unicode=data.draw(st.booleans())), "fuzz: ")
            except yaml.YAMLError:  # the fuzz made something PyYAML cannot write: not our input
                raise ScenarioError("fuzz: not representable")
        return parse_scenario(raw, source="fuzz")

    s = _outcome(label, build)
    if s is not None:
        _check_valid_scenario(s)
        schema = _SCHEMA()
        if doc is not None:  # (an empty document means every default; the schema describes a mapping)
            assert check_json_schema(doc, schema, schema) == []  # the editor accepts what the parser accepts


def _fuzz_bytes(data: st.DataObject, tmp: Path, label: str) -> None:
    raw = data.draw(st.one_of(st.binary(max_size=300), st.text(max_size=300).map(lambda t: t.encode("utf-8")),
                              st.sampled_from([p.read_bytes() for p in SCENARIOS]).flatmap(
                                  lambda b: st.integers(0, len(b)).map(lambda i: b[:i] + b"\x00\xff\xfe"[: i % 3] + b[i:]))))
    path = tmp / "fuzz.yaml"
    path.write_bytes(raw)
    s = _outcome(label, lambda: load_scenario(path))
    if s is not None:
        _check_valid_scenario(s)


def _fuzz_sweep(data: st.DataObject, tmp: Path, label: str) -> None:
    import copy

    doc = _mutate(copy.deepcopy(data.draw(st.sampled_from(SWEEP_RAW))), data, data.draw(st.integers(1, 4)))
    path = tmp / "fuzz-sweep.yaml"

    def build():
        try:
            text = yaml.safe_dump(doc)
        except yaml.YAMLError:
            raise ScenarioError("fuzz: not representable")
        path.write_text(text)
        expanded = sweepfile.load_sweep(path)
        from quadadapt.sim.batch import check_batchable

        check_batchable(expanded.scenarios)  # what `sweep` checks next, as `validate` does
        return expanded

    _outcome(label, build)


def _run_fuzz(kind: str, examples: int, tmp_path_factory, monkeypatch) -> None:
    tmp = tmp_path_factory.mktemp("fuzz")
    monkeypatch.setattr(sweepfile, "MAX_FLIGHTS", SMALL_SWEEP_LIMIT)

    @settings(max_examples=examples, **FUZZ)
    @given(st.data())
    def run(data):
        if kind == "scenario":
            _fuzz_scenarios(data, kind)
        elif kind == "bytes":
            _fuzz_bytes(data, tmp, kind)
        else:
            _fuzz_sweep(data, tmp, kind)

    before = {k: OUTCOMES[(kind, k)] for k in ("valid", "refused with one line")}
    run()
    # Not degenerate: the mutations reached both sides (some valid and checked, some refused).
    for outcome, count in before.items():
        assert OUTCOMES[(kind, outcome)] > count, (kind, outcome, dict(OUTCOMES))


@pytest.mark.parametrize("kind,examples", [("scenario", 600), ("bytes", 300), ("sweep", 150)])
def test_fuzz_valid_or_one_line_error(kind, examples, tmp_path_factory, monkeypatch):
    _run_fuzz(kind, examples, tmp_path_factory, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize("kind,examples", [("scenario", 20_000), ("bytes", 5_000), ("sweep", 3_000)])
def test_fuzz_valid_or_one_line_error_long(kind, examples, tmp_path_factory, monkeypatch):
    _run_fuzz(kind, examples, tmp_path_factory, monkeypatch)


EXTREMES = [0, -1, 1e-308, 5e-324, 1e-300, 1e-7, 1e-6, 1e-3, 0.5, 2, 1e3, 1e6, 1e12, 1e300, 1e308, -1e308, 2**63, 10**30,
            float("inf"), float("nan"), True, "1", None, [1, 2], {}]


def _numeric_leaves(node: Any, prefix: tuple = ()) -> list[tuple]:
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _numeric_leaves(v, (*prefix, k))]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in _numeric_leaves(v, (*prefix, i))]
    return [prefix] if isinstance(node, (int, float)) and not isinstance(node, bool) else []


def test_every_numeric_field_at_extreme_values_is_valid_or_one_line():
    """Each number of every shipped scenario (all keys written out), set to each extreme value:
    a valid scenario, whose vehicle MuJoCo then compiles, or a one-line error."""
    import copy

    from quadadapt.config.build import build_vehicle

    tried = valid = 0
    for full in (FULL_RAW[[p.stem for p in SCENARIOS].index("identify")], FULL_RAW[[p.stem for p in SCENARIOS].index("paper")]):
        for path in _numeric_leaves(full):  # limited and ideal rotors; lissajous, helix, sine yaw
            for value in EXTREMES:
                doc = copy.deepcopy(full)
                node = doc
                for step in path[:-1]:
                    node = node[step]
                node[path[-1]] = value
                tried += 1
                s = _outcome("extremes", lambda: parse_scenario(doc, source="extremes"))
                if s is not None:
                    valid += 1
                    _check_valid_scenario(s, through_text=False)  # the fuzz tests the text
                    if path[0] in ("vehicle", "rotors", "simulation"):  # what MuJoCo compiles
                        build_vehicle(s)
    assert tried > 1000 and valid > 100


def test_the_editor_schema_accepts_a_default_section_as_the_parser_does():
    """``sensors: {}`` means the default member (identity) to the parser; the JSON Schema must
    say the same (every member's type has a default, so the schema's oneOf matched two and
    refused it: found by the long fuzz)."""
    import copy

    from quadadapt.config import scenario_json_schema

    schema = scenario_json_schema()
    for sensors in ({}, {"type": "identity"}, {"type": "realistic"}, None):
        doc = copy.deepcopy(SHIPPED_RAW[0])
        doc["sensors"] = sensors
        parse_scenario(doc, source="t")
        assert check_json_schema(doc, schema, schema) == [], sensors
