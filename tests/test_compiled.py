"""The compiled fast path (quadadapt.sim.compiled) against the Python reference: the same
numbers (≤ 1e-12; in practice bit for bit) on every configuration the schema allows, for one
flight and for a batch, divergence included; the fallback and its note; the version pin."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from quadadapt.control.reference import Trajectory, YawProfile
from quadadapt.sim import compiled
from quadadapt.sim.batch import BatchFlight
from quadadapt.sim.flight import Flight
from test_sim import CONFIGURATIONS, _scenario


def _compiler_or_skip() -> None:
    try:
        compiled.load()
    except compiled.Unavailable as exc:
        pytest.skip(f"compiled path unavailable: {exc}")


def _config_scenario(cfg: dict, **extra):
    controller = {"law": cfg["law"], "variant": cfg["variant"], "projection": {"enabled": cfg["projection"]},
                  "tilt_limit_deg": cfg["tilt"], **extra.pop("controller", {})}
    return _scenario(rotors={"mode": cfg["rotors"]}, controller=controller,
                     simulation={"duration_s": 0.3, **extra.pop("simulation", {})},
                     initial_state={"random_body_rates_rad_s": 0.3}, **extra)


def _same(a, b, rtol: float = 1e-12, atol: float = 1e-12) -> None:
    assert a.log.keys() == b.log.keys()
    for key in a.log:
        np.testing.assert_allclose(b.log[key], a.log[key], rtol=rtol, atol=atol, err_msg=key)
    np.testing.assert_allclose(b.w2_final_kg_m2, a.w2_final_kg_m2, rtol=rtol, atol=0)
    np.testing.assert_allclose(b.w1_final, a.w1_final, rtol=rtol, atol=atol)
    assert a.control_updates == b.control_updates and a.physics_steps == b.physics_steps
    assert a.diverged_reason == b.diverged_reason and a.diverged_at_s == b.diverged_at_s
    for key, value in a.stats.items():
        assert b.stats[key] == pytest.approx(value, rel=rtol, abs=atol), key


@pytest.mark.parametrize("cfg", CONFIGURATIONS, ids=lambda c: "-".join(str(v) for v in c.values()))
def test_compiled_flight_gives_the_python_numbers(cfg):
    _compiler_or_skip()
    scenario = _config_scenario(cfg)
    python = Flight(scenario, path="python").run()
    fast_flight = Flight(scenario, path="compiled")
    fast = fast_flight.run()
    assert fast_flight.path == "compiled"
    _same(python, fast, rtol=0, atol=0)  # same operations in the same order: bit for bit


@pytest.mark.parametrize("integrator", ["euler", "implicit", "implicitfast", "rk4"])
@pytest.mark.parametrize("rotors", [{"mode": "ideal"}, {"mode": "limited", "tau_m_s": 0.0}, {"mode": "limited", "tau_m_s": 0.02}],
                         ids=["ideal", "limited-no-lag", "limited-lag"])
def test_compiled_flight_counts_mujoco_invocations_per_period(integrator, rotors):
    """Several physics steps per period with every integrator (RK4 invokes mjcb_control four
    times per step): the C update happens at each period's first invocation, checked against
    the clock in C, with and without motor lag."""
    _compiler_or_skip()
    scenario = _scenario(rotors=rotors,
                         simulation={"integrator": integrator, "duration_s": 0.25, "timestep_s": 2.5e-4},
                         logging={"rate_hz": 200})
    _same(Flight(scenario, path="python").run(), Flight(scenario, path="compiled").run(), rtol=0, atol=0)


@pytest.mark.parametrize("cfg", CONFIGURATIONS[::3], ids=lambda c: "-".join(str(v) for v in c.values()))
def test_compiled_batch_gives_the_python_batch_numbers(cfg):
    """Two different flights (gains, seeds) in one mujoco.batch: compiled = numpy batch to
    1e-12 (the numpy batch itself differs from the float flight by ~1e-14), and = the single
    flight bit for bit."""
    _compiler_or_skip()
    scenarios = [_config_scenario(cfg), _config_scenario(cfg, seed=5, controller={"alpha": 25.0})]
    python = BatchFlight(scenarios, full_log=True, path="python").run()
    batch = BatchFlight(scenarios, full_log=True, path="compiled")
    fast = batch.run()
    assert batch.path == "compiled"
    for a, b in zip(python, fast):
        _same(a, b)
    _same(Flight(scenarios[0], path="python").run(), fast[0], rtol=0, atol=0)


def test_divergence_is_found_at_the_same_period_on_both_paths():
    """A flight that runs away: the C pre-check stops it, Python re-flies the block up to that
    period and applies the exact test, so reason, time and log end where the Python loop's do;
    in a batch the other flight flies on."""
    _compiler_or_skip()
    # Limited rotors on a path that asks for 8 g: the position error grows past the limit.
    runaway = _scenario(rotors={"mode": "limited"}, simulation={"duration_s": 1.5, "max_position_error_m": 0.3},
                        trajectory={"amplitude_m": [2.0, 0.0, 0.0], "frequency_hz": [1.0, 0.0, 0.0]})
    python, fast = Flight(runaway, path="python").run(), Flight(runaway, path="compiled").run()
    assert python.diverged_reason is not None and "position error" in python.diverged_reason
    assert 0.1 < python.diverged_at_s < 1.4
    _same(python, fast, rtol=0, atol=0)
    calm = _scenario(rotors={"mode": "limited"}, simulation={"duration_s": 1.5, "max_position_error_m": 0.3})
    batch_py = BatchFlight([runaway, calm], path="python").run()
    batch_c = BatchFlight([runaway, calm], path="compiled").run()
    assert batch_c[0].diverged_reason == python.diverged_reason and batch_c[0].diverged_at_s == python.diverged_at_s
    assert batch_c[1].diverged_reason is None and batch_c[1].control_updates == 1500
    for a, b in zip(batch_py, batch_c):
        assert a.diverged_reason == b.diverged_reason and a.diverged_at_s == b.diverged_at_s
        assert a.control_updates == b.control_updates
        for key in a.log:
            np.testing.assert_allclose(b.log[key], a.log[key], rtol=1e-12, atol=1e-12, err_msg=key)


def test_a_false_alarm_of_the_pre_check_resumes():
    """Tilt limit right at the C pre-check's margin: it stops, the exact test says no, the
    flight resumes and gives the Python numbers."""
    _compiler_or_skip()
    scenario = _scenario(simulation={"duration_s": 0.1, "max_tilt_deg": 180.0})
    flight = Flight(scenario, path="compiled")
    # A margin that flags every update: every period is a false alarm, resolved in Python.
    original = compiled.run.configure

    def flag_everything(f, *args, **kwargs):
        original(f, *args, **kwargs)
        f.cos_tilt_min = 2.0

    compiled.run.configure = flag_everything
    try:
        fast = flight.run()
    finally:
        compiled.run.configure = original
    _same(Flight(scenario, path="python").run(), fast, rtol=0, atol=0)


def test_unsupported_configuration_falls_back_with_one_note(capsys):
    _compiler_or_skip()
    compiled._NOTED.clear()
    flight = Flight(_scenario(simulation={"duration_s": 0.05}))
    flight.loop.shadows.append(flight.estimator)  # a shadow estimator: not on the compiled path
    flight.run()
    assert flight.path == "python"
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["note: Python control path (unsupported configuration: shadow estimators)"]
    forced = Flight(_scenario(simulation={"duration_s": 0.05}), path="compiled")
    forced.loop.shadows.append(forced.estimator)
    with pytest.raises(compiled.Unavailable, match="shadow estimators"):
        forced.run()


def test_the_environment_variable_forces_a_path(monkeypatch):
    _compiler_or_skip()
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


@pytest.mark.parametrize("version", ["4.1.0", "3.3.7", "5.0.0", "4.0.2"])
def test_a_mujoco_version_mismatch_is_detected(version):
    """The C file depends on mjData's layout: another minor release (or headers of another
    version than the running library) is refused, and auto falls back with the reason."""
    import mujoco

    assert mujoco.__version__.startswith(compiled.SUPPORTED_MINOR + ".")
    with pytest.raises(compiled.Unavailable, match=version.replace(".", r"\.")):
        compiled.load(version)


def test_no_compiler_falls_back(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))  # nothing cached
    monkeypatch.setenv("CC", "no-such-cc-quadadapt")
    with pytest.raises(compiled.Unavailable, match="no C compiler"):
        compiled.load()
    compiled._NOTED.clear()
    flight = Flight(_scenario(simulation={"duration_s": 0.02}))
    flight.run()
    assert flight.path == "python"
    assert "no C compiler" in capsys.readouterr().err


def test_the_cache_is_per_mujoco_version_and_source(monkeypatch, tmp_path):
    import mujoco

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    try:
        compiled.load()
    except compiled.Unavailable as exc:
        pytest.skip(str(exc))
    built = list((tmp_path / "quadadapt" / mujoco.__version__).glob("*.so"))
    assert len(built) == 1


@pytest.mark.parametrize("trajectory", [
    Trajectory("hover"), Trajectory("step", step_m=(1.0, 2.0, 3.0), step_time_s=0.05),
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


def test_the_c_file_was_checked_against_the_python_law_as_it_is():
    """controller.c transcribes the Python law: a change there must be carried into the C file
    (this file's tests then show it gives the same numbers) before the digest is updated; until
    then ``auto`` flies Python and says why."""
    assert compiled.reference_digest() == compiled.REFERENCE_DIGEST, (
        f"one of {', '.join(compiled.REFERENCE_FILES)} changed: bring quadadapt/sim/compiled/controller.c in "
        f"line, run tests/test_compiled.py, then set REFERENCE_DIGEST = {compiled.reference_digest()!r} in "
        "quadadapt/sim/compiled/__init__.py")


def test_the_digest_covers_every_python_file_the_c_file_names():
    """Every Python file controller.c says it transcribes (named by its path in the package) is
    covered by the digest, and the digest covers no file the C file does not name."""
    named = set()
    for raw in re.findall(r"(?<![\w/.])((?:\w+/)*\w+\.py)\b", compiled.SOURCE.read_text()):
        rel = raw.removeprefix("quadadapt/")
        assert (compiled.PACKAGE_ROOT / rel).is_file(), f"controller.c names {raw!r}: not a file of the package (name it by its path)"
        named.add(rel)
    assert "sim/recorder.py" in named  # the bookkeeping the C file copies (issue 17)
    assert named == set(compiled.REFERENCE_FILES)


@pytest.mark.parametrize("name", compiled.REFERENCE_FILES)
def test_a_change_to_any_covered_file_turns_the_compiled_path_off(name, tmp_path, monkeypatch, capsys):
    """A copy of the package's reference files digests to REFERENCE_DIGEST; one changed line in
    any one of them, and the compiled path refuses to load (auto flies Python, with its note)."""
    for other in compiled.REFERENCE_FILES:
        (tmp_path / other).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / other).write_bytes((compiled.PACKAGE_ROOT / other).read_bytes())
    assert compiled.reference_digest(tmp_path) == compiled.REFERENCE_DIGEST
    with (tmp_path / name).open("a") as f:
        f.write("\nCHANGED = 1\n")
    assert compiled.reference_digest(tmp_path) != compiled.REFERENCE_DIGEST
    monkeypatch.setattr(compiled, "PACKAGE_ROOT", tmp_path)
    with pytest.raises(compiled.Unavailable, match="changed since controller.c was checked"):
        compiled.load()
    compiled._NOTED.clear()
    assert compiled.choose("auto", None) == "python"
    assert "changed since controller.c was checked" in capsys.readouterr().err


def test_a_changed_python_law_falls_back(monkeypatch, capsys):
    monkeypatch.setattr(compiled, "REFERENCE_DIGEST", "0" * 16)
    compiled._NOTED.clear()
    flight = Flight(_scenario(simulation={"duration_s": 0.02}))
    flight.run()
    assert flight.path == "python"
    assert "changed since controller.c was checked" in capsys.readouterr().err
