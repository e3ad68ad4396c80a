"""``quadadapt bench``: every shipped scenario on every path (a refused path with its reason), the
table and its JSON, the campaigns against the engine. Flights are 0.05-0.2 s, one round: these
check what is measured and reported, not how fast (timings are not asserted beyond > 0)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import unittest.mock
from pathlib import Path

import numpy as np
import pytest

import quadadapt.campaign.bench as bench
from quadadapt import load_scenario
from quadadapt.assets import shipped_scenarios
from quadadapt.cli import DEFAULT_BENCH_DURATION_S, main
from quadadapt.sim import compiled
from quadadapt.sim.flight import Flight

ROOT = Path(__file__).resolve().parent.parent


def _strict_json(text: str):
    """JSON as the standard has it: NaN and Infinity are not numbers there."""
    def refuse(name: str):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _positive_finite(spread: dict) -> bool:
    values = [spread["min"], spread["median"], spread["max"]]
    return all(math.isfinite(v) and v > 0 for v in values) and spread["min"] <= spread["median"] <= spread["max"]


@pytest.fixture(scope="module")
def every(tmp_path_factory):
    """``bench --duration 0.05 --rounds 1`` of every shipped scenario: (stdout, the JSON's text)."""
    out = tmp_path_factory.mktemp("bench") / "b.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["bench", "--duration", "0.05", "--rounds", "1", "--json", str(out)]) == 0
    return buf.getvalue(), out.read_text()


def test_the_table_covers_every_shipped_scenario_on_both_paths(every):
    _, text = every
    report = _strict_json(text)  # --json is valid JSON, strictly
    names = list(shipped_scenarios())
    assert [r["scenario"] for r in report["results"]] == names
    assert [(r["scenario"], r["path"]) for r in report["table"]] == [(n, p) for n in names for p in ("python", "compiled")]


def test_each_row_is_measured_or_refused_as_the_flight_decides(every):
    """The oracle is the flight itself: a row is refused exactly when ``Flight(scenario, path=p)``
    refuses p, and then carries a reason in words; a measured row has positive finite numbers."""
    _, text = every
    report = _strict_json(text)
    for row in report["table"]:
        scenario, _ = bench._with_duration(load_scenario(row["scenario"]), 0.05)
        try:
            Flight(scenario, path=row["path"]).choose_path()
            flies = True
        except compiled.Unavailable:
            flies = False
        if flies:
            assert row["refused"] is None, row
            assert _positive_finite(row["ratio"]) and _positive_finite(row["ratio_cpu"])
            assert _positive_finite(row["ratio_flying"])
            assert all(math.isfinite(row[k]) and row[k] > 0 for k in ("ms_per_sim_s", "floor_ms_per_sim_s", "updates_per_s"))
        else:
            assert isinstance(row["refused"], str) and len(row["refused"]) > 10, row
            assert row["ratio"] is None and row["ms_per_sim_s"] is None
    # The Python path is the reference: every shipped scenario flies on it.
    assert all(r["refused"] is None for r in report["table"] if r["path"] == "python")


def test_the_printed_table_has_a_line_per_row_with_the_reason(every):
    out, text = every
    report = _strict_json(text)
    for row in report["table"]:
        line = next(ln for ln in out.splitlines() if ln.split()[:2] == [row["scenario"], row["path"]])
        if row["refused"] is not None:
            assert line.endswith(f"refused: {row['refused']}")
        else:
            assert f"{row['ms_per_sim_s']:.1f}" in line and f"{row['ratio']['median']:.2f}" in line
    assert out.rstrip().splitlines()[-1].startswith("written: ")


def test_ms_per_simulated_second_and_updates_agree_with_the_times(every):
    """The derived columns against the raw times they come from (0.05 s at the scenario's rate)."""
    _, text = every
    for r in _strict_json(text)["results"]:
        for p in r["paths"]:
            x = r[p]
            assert x["ms_per_sim_s"] == pytest.approx(1e3 * x["wall_s"]["median"] / r["sim_time_s"], rel=1e-12)
            assert x["updates_per_s"] == pytest.approx(r["control_updates"] / x["wall_s"]["median"], rel=1e-12)
            assert r["sim_time_s"] == pytest.approx(0.05, abs=1e-9)
            assert r["control_updates"] == round(0.05 * r["control_rate_hz"])


class _RefusingFlight(Flight):
    """A flight whose compiled path is refused whatever the machine can do (the reason the
    compiled path gives a realism stage it lacks)."""

    def choose_path(self) -> str:
        if self.path_requested == "compiled":
            raise compiled.Unavailable("unsupported configuration: io")
        return super().choose_path()


def test_a_refused_path_carries_its_reason_and_is_not_flown_elsewhere(monkeypatch):
    monkeypatch.setattr(bench, "Flight", _RefusingFlight)
    flown = []
    run = _RefusingFlight.run

    def counting(self, *args, **kwargs):
        flown.append(self.path_requested)
        return run(self, *args, **kwargs)

    monkeypatch.setattr(_RefusingFlight, "run", counting)
    report = bench.run_bench([load_scenario("gusty")], 0.05, 1, ("compiled",))
    (row,) = report["results"]
    assert row["paths"] == [] and row["refused"] == {"compiled": "realism (wind) is not compiled yet"}
    assert flown == []  # not flown on the Python path instead
    assert report["table"] == [{"scenario": "gusty", "path": "compiled", "ms_per_sim_s": None, "floor_ms_per_sim_s": None,
                                "ratio": None, "ratio_flying": None, "ratio_stock": None, "ratio_cpu": None,
                                "updates_per_s": None,
                                "refused": "realism (wind) is not compiled yet", "note": None}]
    assert "gusty" in bench.format_bench(report).splitlines()[-1]
    assert bench.format_bench(report).splitlines()[-1].endswith("refused: realism (wind) is not compiled yet")


def test_the_flying_floor_steps_the_flights_steps_from_its_own_states(tmp_path, monkeypatch):
    """The flying floor runs exactly the flight's physics steps, each block from the state the
    log holds at its start (the first block: the flight's start)."""
    scenario, _ = bench._with_duration(load_scenario("identify"), 0.3)
    result = Flight(scenario, path="compiled").run()
    model, _ = bench.floor_model(result, tmp_path / "run")
    calls = []
    real = bench.mujoco.mj_step

    def counting(m, d, nstep=1):
        calls.append((nstep, d.qpos[:3].copy()))
        real(m, d, nstep=nstep)

    monkeypatch.setattr(bench.mujoco, "mj_step", counting)
    wall = bench.engine_floor_flying(model, result)
    assert wall > 0 and math.isfinite(wall)
    assert sum(n for n, _ in calls) == result.physics_steps
    np.testing.assert_array_equal(np.array([q for _, q in calls]), result.log["pos_m"][:len(calls)])


def test_the_floor_steps_the_run_folders_model(tmp_path):
    """The floor's model is the one ``model.xml`` of the flight's run folder holds (after a
    payload event: the heavier vehicle), read back, with the flight's own physics options."""
    scenario, _ = bench._with_duration(load_scenario("payload-drop"), 0.05)
    result = Flight(scenario, path="python").run()
    model, write_s = bench.floor_model(result, tmp_path / "run")
    assert (tmp_path / "run" / "model.xml").is_file() and write_s > 0
    assert model.opt.timestep == result.vehicle.model.opt.timestep
    assert model.opt.integrator == result.vehicle.model.opt.integrator
    assert list(model.body_mass) == list(result.vehicle.model.body_mass)
    wall, cpu = bench.engine_floor(model, 10)
    assert wall > 0 and cpu >= 0


def test_scenarios_by_option_and_own_duration(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bench", "--scenarios", "hover,circle", "--duration", "0.1", "--rounds", "1", "--paths", "python",
                 "--json", str(out)]) == 0
    report = _strict_json(out.read_text())
    assert [r["scenario"] for r in report["results"]] == ["hover", "circle"] and report["paths"] == ["python"]
    assert [r["path"] for r in report["table"]] == ["python", "python"]
    assert report["results"][0]["physics_steps"] == 200  # 0.1 s at 0.5 ms
    # 'own': each scenario's own duration (cut here to keep it short: what is passed on is None)
    seen = {}
    real = bench.bench_scenario

    def spy(scenario, duration_s, rounds, paths):
        seen["duration"] = duration_s
        return real(bench._with_duration(scenario, 0.05)[0], None, rounds, paths)

    with unittest.mock.patch.object(bench, "bench_scenario", spy):
        assert main(["bench", "hover", "--duration", "own", "--rounds", "1", "--paths", "python", "--json", str(out)]) == 0
    assert seen["duration"] is None


def test_the_default_duration_is_declared_once():
    assert DEFAULT_BENCH_DURATION_S == bench.DEFAULT_DURATION_S


@pytest.mark.parametrize("bad", [["--paths", "fast"], ["--paths", ""], ["--paths", "python,fast"], ["--path", "both,x"],
                                 ["--sweep-threads", "0"], ["--duration", "owned"]])
def test_bad_bench_options_are_one_line(bad, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "hover", *bad, "--json", str(tmp_path / "b.json")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "b.json").exists()


def test_paths_parse_in_the_order_given():
    assert bench.parse_paths("compiled,python") == ("compiled", "python")
    assert bench.parse_paths("both") == ("python", "compiled")
    assert bench.parse_paths(" python , python ") == ("python",)


SUITE = """
name: tinybench
base:
  simulation: {integrator: euler, timestep_s: 0.001, control_rate_hz: 500, duration_s: 0.1}
  logging: {rate_hz: 100}
paths:
  hover: {trajectory: {type: hover, center_m: [0, 0, 1]}}
conditions:
  ideal: {rotors: {mode: ideal}}
seeds: {count: 2}
estimators:
  - {type: rls}
baseline: none
quick: {seeds: 2, duration_s: 0.1}
chunk_size: 2
"""


def test_the_benchmark_campaign_end_to_end_against_the_engine(tmp_path):
    path = tmp_path / "suite.yaml"
    path.write_text(SUITE)
    b = bench.bench_benchmark(1, str(path))
    assert b["suite"] == "tinybench" and b["flights"] == 2 and b["chunks"] == 1 and b["threads"] == 1
    assert b["physics_steps"] == 2 * 100 and b["control_updates"] == 2 * 50
    assert _positive_finite(b["ratio_wall"]) and _positive_finite(b["fraction_of_engine"])
    assert b["ratio_wall"]["median"] == pytest.approx(1 / b["fraction_of_engine"]["median"], rel=1e-12)
    assert b["wall_s"]["median"] >= b["stages_wall_s"]["flying"] > 0  # the whole command, not the flying alone
    report = {"results": [], "paths": ["python"], "rounds": 1, "benchmark": b}
    (row,) = bench._table(report)
    assert row["path"] == bench.COMMAND and row["note"].startswith(f"{100 / b['ratio_wall']['median']:.0f} % of the engine")


SWEEP = f"""
name: tinysweep
base: {ROOT / 'scenarios' / 'identify.yaml'}
overrides:
  simulation: {{duration_s: 0.1, integrator: euler, timestep_s: 0.001}}
  logging: {{rate_hz: 100, rerun: false}}
grid:
  controller.alpha: [50.0, 80.0, 90.0]
chunk_size: 3
threads: 2
"""


def test_a_sweep_cut_on_each_path_and_end_to_end(tmp_path):
    """Two of the three flights, one thread: a row per path (flown or refused as the batch
    decides) and the whole command's row, each against the engine on the same steps."""
    path = tmp_path / "tiny.yaml"
    path.write_text(SWEEP)
    report = bench.run_bench([], 0.1, 1, ("python", "compiled"), sweep=str(path), flights=2, sweep_threads=1)
    s = report["sweep"]
    assert s["flights"] == 2 and s["threads"] == 1 and s["physics_steps_per_flight"] == 100
    assert "python" in s["paths"] and set(s["paths"]) | set(s["refused"]) == {"python", "compiled"}
    assert s["command_control_path"] in ("python", "compiled")
    for p in [*s["paths"], bench.COMMAND]:
        assert _positive_finite(s[p]["fraction_wall"]) and _positive_finite(s[p]["ratio_wall"])
        assert s[p]["physics_steps"] == 200 and s[p]["control_updates"] == 200
    rows = [r for r in report["table"] if r["scenario"].startswith("sweep tinysweep (2 flights, 1 thread)")]
    assert [r["path"] for r in rows] == ["python", "compiled", bench.COMMAND]
    assert rows[-1]["note"].endswith(f"flown on the {s['command_control_path']} path")
    _strict_json(json.dumps(report, allow_nan=False))
