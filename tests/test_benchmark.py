"""The benchmark (quadadapt benchmark): every score against hand-made summaries and logs with
known answers, a user's estimator class from outside the package, the same scoreboard locally and
on Dask, CoM offsets in a batch as alone, and the standard suite's --quick form end to end."""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from quadadapt.cli import main
from quadadapt.errors import ScenarioError
from quadadapt.results import scores

INF = math.inf


def _summary(errors, within=None, covers=None, not_excited=(), rmse=0.1, status="ok", events=None, name="rls"):
    s = {"status": status, "control_estimator": "paper", "position_rmse_m": rmse,
         "excitation": {"not_excited": list(not_excited)},
         "estimators": {name: {"role": "shadow", "error_pct": errors, "time_within_2pct_s": within,
                               "covers_truth": covers}}}
    if events is not None:
        s["events"] = events
    return s


# ---------------------------------------------------------------------------- scores, known answers
def test_error_percentiles_and_worst_identifiable_axis():
    errors = np.array([[1.0, -2.0, 3.0], [3.0, 4.0, -5.0], [-5.0, 6.0, 100.0]])
    got = scores.error_stats(np.abs(errors), [True, True, True])
    assert got["median"] == [3.0, 4.0, 5.0]
    # linear percentile of 3 values at 90 %: index 1.8 → a1 + 0.8 (a2 - a1)
    assert got["p90"] == pytest.approx([4.6, 5.6, 81.0])
    assert got["worst_median"] == 5.0 and got["worst_p90"] == pytest.approx(81.0)  # worst per seed: 3, 5, 100
    no_z = scores.error_stats(np.abs(errors), [True, True, False])
    assert no_z["worst_median"] == 4.0  # worst of x, y per seed: 2, 4, 6
    assert scores.error_stats(np.abs(errors), [False] * 3)["worst_median"] is None


def test_undefined_errors_and_never_converged_count_as_worst():
    summaries = [_summary([None, 1.0, 1.0], within=[None, 0.5, 1.0]), _summary([1.0, 1.0, 1.0], within=[0.2, 0.3, None]),
                 _summary([2.0, 1.0, 1.0], within=None)]
    errors = np.array([scores.abs_error_pct(s, "rls") for s in summaries])
    assert errors[0, 0] == INF
    assert scores.error_stats(errors, [True] * 3)["median"] == [2.0, 1.0, 1.0]
    times = np.array([scores.time_within(s, "rls") for s in summaries])
    t = scores.time_stats(times, [True] * 3)
    assert t["median"] == [INF, 0.5, INF] and t["converged_fraction"] == pytest.approx([1 / 3, 2 / 3, 1 / 3])
    t2 = scores.time_stats(np.array([[0.1, 0.2, 0.3], [0.3, 0.4, 0.5], [0.5, 0.6, INF]]), [True, True, False])
    assert t2["median"] == pytest.approx([0.3, 0.4, 0.5]) and t2["worst_median"] == pytest.approx(0.4)


def test_coverage_identifiability_and_tracking():
    summaries = [_summary([0, 0, 0], covers=[True, True, False], not_excited=["z"]),
                 _summary([0, 0, 0], covers=[True, False, False], not_excited=["z", "y"]),
                 _summary([0, 0, 0], covers=[False, True, True], not_excited=[]),
                 _summary([0, 0, 0], covers=[True, True, True], not_excited=["z"])]
    cov = scores.coverage(summaries, "rls", [True, True, False])
    assert cov["per_axis"] == [0.75, 0.75, 0.5] and cov["pooled"] == 0.75 and cov["seeds"] == 4
    assert scores.coverage([_summary([0, 0, 0])], "rls") is None  # no intervals: no coverage
    ident = scores.identifiability(summaries)
    assert ident["not_excited_fraction"] == [0.0, 0.25, 0.75] and ident["not_identifiable_axes"] == ["z"]
    flights = [_summary([0, 0, 0], rmse=r) for r in (0.2, 0.3, 0.5)]
    base = [{"position_rmse_m": b} for b in (0.1, 0.1, 0.25)]
    t = scores.tracking(flights, base)
    assert t["rmse_m_median"] == 0.3 and t["baseline_rmse_m_median"] == 0.1
    assert t["excess_m_median"] == pytest.approx(0.2) and t["ratio_median"] == pytest.approx(2.0)
    assert scores.tracking(flights, [None] * 3)["excess_m_median"] is None


def test_reconvergence_after_events_on_a_hand_made_log():
    t = np.round(np.arange(0, 10.0, 0.1), 10)
    err = np.zeros((len(t), 3))
    err[t < 1.0] = 30.0  # converges at 1.0 s
    err[(t >= 4.0) & (t < 5.5), 0] = 10.0  # event at 4 s: x back inside at 5.5 s, y and z never left
    err[(t >= 4.0) & (t < 4.3), 1] = -3.0  # y back at 4.3 s
    err[t >= 7.0, 2] = 5.0  # event at 7 s: z never comes back
    got = scores.reconvergence_times(t, err, [7.0, 4.0])
    assert got[0] == pytest.approx([1.5, 0.3, 0.0])
    assert got[1][:2] == pytest.approx([0.0, 0.0]) and got[1][2] == INF
    summaries = [_summary([0, 0, 0], events=[{"t_s": 4.0, "type": "payload"}, {"t_s": 7.0}]) for _ in range(2)]
    series = [{"t_s": t, "error_pct": {"rls": err}}, {"t_s": t, "error_pct": {"rls": np.zeros_like(err)}}]
    case = scores.score_case(summaries, [None, None], ["rls"], series)
    rec = case["estimators"]["rls"]["reconvergence"]
    assert case["has_events"] and rec["seeds"] == 2
    assert rec["events"][0]["median_s"] == pytest.approx([0.75, 0.15, 0.0])
    assert rec["events"][0]["worst_median_s"] == pytest.approx(0.75)  # worst axis per seed: 1.5, 0
    assert rec["events"][1]["reconverged_fraction_per_axis"] == [1.0, 1.0, 0.5]
    assert rec["events"][1]["reconverged_fraction"] == 0.5 and rec["events"][1]["worst_median_s"] == INF
    # without a series: the summary's own event report (worst axis; the control role is "control")
    reported = [_summary([0, 0, 0], events=[{"applied_at_s": 4.0, "estimators": {"rls": {"time_to_reconverge_2pct_s": t}}}])
                for t in (0.2, 0.4, None)]
    rec2 = scores.score_case(reported, [None] * 3, ["rls"])["estimators"]["rls"]["reconvergence"]
    assert rec2["events"][0]["worst_median_s"] == pytest.approx(0.4) and rec2["events"][0]["reconverged_fraction"] == pytest.approx(2 / 3)
    assert "median_s" not in rec2["events"][0]
    # no events: no re-convergence numbers at all
    plain = scores.score_case([_summary([0, 0, 0])], [None], ["rls"], [series[0]])
    assert not plain["has_events"] and plain["estimators"]["rls"]["reconvergence"] is None
    assert scores.event_times({"events": [{"time_s": 2.0}, {"t_s": 1.0}]}) == [1.0, 2.0]


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson's score interval written out (Wilson 1927; Newcombe 1998's method 3)."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


def test_binomial_interval_is_wilsons():
    for k, n in ((95, 100), (28, 30), (30, 30), (0, 10), (570, 600)):
        assert scores.binomial_interval(k, n) == pytest.approx(_wilson(k, n), abs=1e-12)
    assert scores.binomial_interval(10, 10)[1] == 1.0 and scores.binomial_interval(0, 10)[0] == 0.0
    # a calibrated interval on 30 axis-flights: 0.93-0.97 (28 or 29 of 30) only 60 % of the time
    from scipy.stats import binom

    assert binom.pmf(28, 30, 0.95) + binom.pmf(29, 30, 0.95) == pytest.approx(0.60, abs=0.01)


def test_score_case_and_overall():
    summaries = [_summary([1.0, 3.0, 50.0], within=[0.1, 0.2, None], covers=[True, True, True], not_excited=["z"]),
                 _summary([3.0, 1.0, 60.0], within=[0.3, 0.4, None], covers=[True, False, True], not_excited=["z"])]
    case = scores.score_case(summaries, [{"position_rmse_m": 0.05}] * 2, ["rls"])
    e = case["estimators"]["rls"]
    assert case["not_identifiable_axes"] == ["z"] and case["identifiable_axes"] == ["x", "y"]
    assert e["final_error_pct"]["worst_median"] == 3.0  # worst of x, y: 3, 3
    assert e["time_within_2pct_s"]["worst_median"] == pytest.approx(0.3)  # worst of x, y: 0.2, 0.4
    assert e["coverage_95"]["pooled"] == 0.75 and e["coverage_95_not_identifiable"]["pooled"] == 1.0
    assert e["coverage_95"]["pooled_n"] == 4
    assert e["coverage_95"]["pooled_ci95"] == pytest.approx(_wilson(3, 4))
    assert e["tracking"] is None  # a shadow does not steer
    over = scores.overall({"a": case, "b": case}, ["rls"])["rls"]
    assert over == {"cases_scored": 2, "worst_error_pct_median_over_cases": 3.0, "cases_within_2pct": 0,
                    "time_within_2pct_s_median_over_cases": pytest.approx(0.3), "coverage_95_mean": 0.75}
    assert scores.finite_or_none({"a": [INF, np.float64(1.0)], "b": np.nan}) == {"a": [None, 1.0], "b": None}


# ---------------------------------------------------------------------------- suites and flights
TINY = """
name: tiny
base:
  vehicle: {perturbation: {inertia_scale: [1.4, 1.3, 0.7]}}
  controller: {alpha: 80.0, gamma1: 30.0, gamma2: 0.1}
  simulation: {integrator: rk4, timestep_s: 0.0005, control_rate_hz: 1000, duration_s: 0.6}
  logging: {rate_hz: 100}
paths:
  lissajous:
    trajectory: {type: lissajous, center_m: [0, 0, 1], amplitude_m: [1.0, 0.6, 0.2], frequency_hz: [0.2, 0.4, 0.3],
                 yaw: {type: sine, amplitude_rad: 1.0, period_s: 4.0}}
conditions:
  ideal: {rotors: {mode: ideal}}
  com-offset: {rotors: {mode: limited, tau_m_s: 0.02}, vehicle: {perturbation: {com_offset_m: [0.01, 0, 0]}}}
seeds: {count: 2}
estimators:
  - {type: rls, torque: lagged, bias: true}
chunk_size: 3
"""

TOY = '''
from quadadapt.estimators.base import Estimator


class Toy(Estimator):
    """Holds its starting estimate times a factor: its errors are known in advance."""

    def __init__(self, factor=1.0):
        self.factor = factor

    def reset(self, w1_0, inertia_0_kg_m2):
        self._w1 = w1_0
        self._i = tuple(c * self.factor for c in inertia_0_kg_m2)

    def update(self, sig, dt_s):
        pass

    @property
    def w1(self):
        return self._w1

    @property
    def inertia_kg_m2(self):
        return self._i
'''


def _cli(*args) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(list(args))
    return code, out.getvalue()


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    return path


def test_a_users_estimator_from_outside_the_package_gets_its_row(tiny, tmp_path, monkeypatch):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "toy_estimators.py").write_text(TOY)
    monkeypatch.syspath_prepend(str(folder))
    code, printed = _cli("benchmark", str(tiny), "--estimators", "rls,toy_estimators:Toy", "--out", str(tmp_path / "out"))
    assert code == 0, printed
    board = json.loads((tmp_path / "out" / "scoreboard.json").read_text())
    assert board["estimators"] == ["paper", "rls", "toy"]
    for case in board["cases"].values():
        toy = case["estimators"]["toy"]
        assert toy["role"] == "shadow"
        # nominal / true - 1 for true = (1.4, 1.3, 0.7) x nominal, whatever the flight
        assert toy["final_error_pct"]["median"] == pytest.approx([100 * (1 - 1 / 1.4), 100 * (1 - 1 / 1.3), 100 * (1 / 0.7 - 1)],
                                                                  abs=1e-9)  # |error|
    assert "| toy |" in (tmp_path / "out" / "scoreboard.md").read_text()
    assert "toy" in (tmp_path / "out" / "scoreboard.csv").read_text()
    # the same class from its file, with parameters, as a suite entry (type: custom)
    raw = yaml.safe_load(TINY)
    raw["estimators"] = [{"type": "custom", "name": "toy2", "class_path": f"{folder / 'toy_estimators.py'}:Toy",
                          "params": {"factor": 1.4}}]
    (tmp_path / "custom.yaml").write_text(yaml.safe_dump(raw))
    code, printed = _cli("benchmark", str(tmp_path / "custom.yaml"), "--out", str(tmp_path / "out2"))
    assert code == 0, printed
    board = json.loads((tmp_path / "out2" / "scoreboard.json").read_text())
    assert board["cases"]["lissajous/ideal"]["estimators"]["toy2"]["final_error_pct"]["median"][0] == pytest.approx(0.0, abs=1e-9)


def test_suite_errors_are_one_line(tiny, tmp_path):
    from quadadapt.campaign.benchmark import load_suite

    with pytest.raises(ScenarioError, match="unknown estimator 'nope'"):
        load_suite(str(tiny), estimators=["nope"])
    with pytest.raises(ScenarioError, match="cannot import 'no_such_module_xyz'"):
        load_suite(str(tiny), estimators=["no_such_module_xyz:Thing"])
    assert _cli("benchmark", str(tiny), "--estimators", "json:JSONDecoder", "--out", str(tmp_path / "o"))[0] == 2  # not an estimator
    bad = tmp_path / "bad.yaml"
    bad.write_text(TINY.replace("seeds: {count: 2}", "seeds: {cuont: 2}"))
    with pytest.raises(ScenarioError, match="cuont"):
        load_suite(str(bad))
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(TINY.replace("rotors: {mode: ideal}", "rotors: {mode: idle}"))
    with pytest.raises(ScenarioError, match="case lissajous/ideal, seed 0.*rotors.mode"):
        load_suite(str(wrong))


def test_local_and_dask_runs_give_the_same_scoreboard(tiny, tmp_path):
    pytest.importorskip("distributed")
    from quadadapt.campaign.benchmark import chunks, load_suite, run_benchmark
    from quadadapt.campaign.sweep import dask_session

    suite = load_suite(str(tiny))
    # per condition and seed: the flight, its baseline, rls in the control role (TINY's default
    # control_role: its rls entry); chunks: flights, baselines, control-role flights, per condition
    assert [f["kind"] for f in suite.flights[:3]] == ["flight", "baseline", "control"]
    assert chunks(suite) == [[0, 3], [1, 4], [2, 5], [6, 9], [7, 10], [8, 11]]
    local = run_benchmark(suite, tmp_path / "local", progress=False, make_figures=False)
    with dask_session(None, 2) as client:
        remote = run_benchmark(suite, tmp_path / "dask", client=client, progress=False, make_figures=False)
    assert local.pop("run")["distributed"] is False and remote.pop("run")["distributed"] is True
    assert json.dumps(local, sort_keys=True) == json.dumps(remote, sort_keys=True)
    assert local["cases"]["lissajous/com-offset"]["seeds"] == 2


def test_a_com_offset_flight_in_a_batch_gives_its_numbers_alone():
    from quadadapt.results.summary import build_summary
    from quadadapt.config import parse_scenario
    from quadadapt.sim.batch import BatchFlight
    from quadadapt.sim.flight import Flight

    raw = yaml.safe_load(TINY)
    base = {**raw["base"], **raw["paths"]["lissajous"], "rotors": {"mode": "limited", "tau_m_s": 0.02},
            "estimators": [{"type": "rls", "torque": "lagged", "bias": True}, {"type": "concurrent", "bias": True}]}
    base["vehicle"] = {"perturbation": {"inertia_scale": [1.4, 1.3, 0.7], "com_offset_m": [0.01, 0.0, 0.0]}}
    flights = []
    for seed in range(2):
        f = copy.deepcopy(base)
        f.update(name=f"s{seed}", seed=seed, initial_state={"random_body_rates_rad_s": 0.3})
        flights.append(parse_scenario(f))
    batch = [build_summary(r) for r in BatchFlight(flights).run()]
    alone = build_summary(Flight(flights[1]).run())
    for name in ("paper", "rls", "concurrent"):
        assert batch[1]["estimators"][name]["error_pct"] == pytest.approx(alone["estimators"][name]["error_pct"], abs=1e-9)
    assert batch[1]["position_rmse_m"] == pytest.approx(alone["position_rmse_m"], abs=1e-12)
    assert batch[0]["estimators"]["rls"]["error_pct"] != batch[1]["estimators"]["rls"]["error_pct"]  # the seeds differ


def test_the_standard_suite_quick_end_to_end(tmp_path):
    code, printed = _cli("benchmark", "--quick", "--out", str(tmp_path / "q"))
    assert code == 0
    check_standard_quick(tmp_path / "q", printed)


STANDARD_CONDITIONS = ("ideal", "lag20", "com-offset", "realistic-imu", "gusty", "payload-drop", "real-vehicle")
STANDARD_PATHS = ("lissajous", "figure8", "excitation", "hover", "circle")
STANDARD_CONTROL_ROLE = ["recommended", "rls", "iv", "composite"]


def check_standard_quick(out, printed: str) -> None:
    """What the standard suite's --quick folder ``out`` (and what the command printed) must hold."""
    board = json.loads((out / "scoreboard.json").read_text())
    assert board["quick"] and len(board["seeds"]) == 2 and board["duration_s"] == 2
    conditions = STANDARD_CONDITIONS
    assert len(board["cases"]) == 5 * len(conditions)
    assert board["estimators"] == ["recommended", "paper", "iv-shift", "rls", "iv", "composite", "concurrent", "drem"]  # first: recommended
    seeds = 2 * (len(conditions) - 1) + 1  # real-vehicle keeps one seed
    # each seed flown with the shadows, by the baseline, and by each control-role estimator
    flights = 5 * seeds * (2 + len(STANDARD_CONTROL_ROLE))
    assert board["run"]["flights"] == flights
    for path in STANDARD_PATHS:
        for cond in conditions:
            assert f"{path}/{cond}" in board["cases"]
            assert board["cases"][f"{path}/{cond}"]["seeds"] == (1 if cond == "real-vehicle" else 2)
    loop = board["closed_loop"]
    assert loop["rows"] == ["paper", *STANDARD_CONTROL_ROLE, "fixed-true"] and list(loop["conditions"]) == list(conditions)
    for case, c in loop["cases"].items():
        for row in ("paper", *STANDARD_CONTROL_ROLE):
            r = c["rows"][row]
            assert r["flights"] == board["cases"][case]["seeds"]
            assert r["position"]["seeds_with_baseline"] + r["baseline_diverged"] == r["flights"]
        own = c["rows"]["fixed-true"]["position"]["ratio_median"]  # the baseline against itself
        assert own is None or own == pytest.approx(1.0)
    assert "What adaptation with a good estimator buys" in printed and "closed-loop-condition-table" in (out / "report.html").read_text()
    # what the short flights can and cannot hold
    assert board["cases"]["hover/lag20"]["not_identifiable_axes"] == ["x", "y", "z"]
    lis = board["cases"]["lissajous/lag20"]
    assert lis["not_identifiable_axes"] == [] and lis["estimators"]["rls"]["final_error_pct"]["worst_median"] < 2.0
    assert lis["estimators"]["paper"]["role"] == "control" and lis["estimators"]["paper"]["tracking"]["seeds_with_baseline"] == 2
    for name in ("scoreboard.md", "scoreboard.csv", "suite.yaml", "figures/heatmap.png", "figures/errors.png", "report.html"):
        assert (out / name).is_file(), name
    resolved = yaml.safe_load((out / "suite.yaml").read_text())
    assert resolved["resolved"]["quick"] and resolved["overrides"]["simulation"]["duration_s"] == 2
    assert "lissajous/lag20" in printed and "| rls |" in (out / "scoreboard.md").read_text()
    assert len(list((out / "flights").iterdir())) == flights
    # the payload drop's events are scored: re-convergence entries exist for that condition
    drop = board["cases"]["lissajous/payload-drop"]
    assert drop["has_events"] and drop["estimators"]["rls"]["reconvergence"]
    assert not board["cases"]["lissajous/lag20"]["has_events"]


def test_the_tables_show_events_only_where_there_are_some():
    from quadadapt.campaign.benchmark import markdown

    summaries = [_summary([1.0, 1.0, 1.0], within=[0.1, 0.1, 0.1], events=[{"applied_at_s": 1.0}]) for _ in range(2)]
    t = np.arange(0, 3, 0.1)
    err = np.where(t[:, None] < 1.5, 5.0, 0.0) * np.ones((1, 3))
    case = scores.score_case(summaries, [None, None], ["rls"], [{"t_s": t, "error_pct": {"rls": err}}] * 2)
    board = scores.finite_or_none({"suite": "s", "quick": False, "estimators": ["rls"], "seeds": [0, 1], "duration_s": 3.0,
                                   "baseline": "fixed-true", "cases": {"p/c": {"path": "p", "condition": "c", **case}},
                                   "overall": scores.overall({"p/c": case}, ["rls"])})
    text = markdown(board)
    assert "| p/c | 1 | 0.50 |" in text  # back inside 2 % at 1.5 s, 0.5 s after the event
    board["cases"]["p/c"]["has_events"] = False
    assert "no case of this suite has events" in markdown(board)


# ---------------------------------------------------------------------------- real vehicle, control role
def test_the_real_vehicle_condition_has_every_piece_on_every_path_and_one_quick_seed():
    from quadadapt.campaign.benchmark import load_suite
    from quadadapt.config import parse_scenario

    for quick, seeds in ((True, [0]), (False, list(range(10)))):
        suite = load_suite(None, quick=quick)
        for path in STANDARD_PATHS:
            flown = [f for f in suite.flights if f["case"] == f"{path}/real-vehicle"]
            assert sorted(f["seed"] for f in flown if f["kind"] == "flight") == seeds
            assert sorted(f["seed"] for f in flown if f["kind"] == "baseline") == seeds
            for f in flown:  # the baseline and the control-role flights fly the same vehicle
                s = parse_scenario(f["raw"])
                assert s.sensors.type == "realistic"
                assert s.rotors.mode == "limited" and s.rotors.tau_m_s == 0.02  # the 20 ms (motor) lag
                assert s.actuation.delay_periods == 0  # not a transport delay (standard.yaml says why)
                assert tuple(s.vehicle.perturbation.com_offset_m) == (0.01, 0.01, 0.0)
                assert s.vehicle.perturbation.inertia_scale == (1.4, 1.3, 0.7)  # the base's vehicle, kept
                assert len(s.wind.gusts) == 1 and s.wind.gusts[0].amplitude_m_s == 3.0
                drops = [e for e in s.events if e.type == "payload" and e.action == "drop"]
                assert len(drops) == 1 and 0 < drops[0].t_s < s.simulation.duration_s
        # --quick cuts the other conditions to quick.seeds, not to one
        if quick:
            assert sorted({f["seed"] for f in suite.flights if f["condition"] == "lag20"}) == [0, 1]


def test_the_coverage_suite_flies_the_standard_suites_noisy_cases_with_more_seeds():
    """benchmarks/coverage.yaml copies the standard suite's base, overrides, paths and its two
    noise-driven conditions, and its first two estimators: they must not drift apart."""
    import yaml

    from quadadapt.campaign.benchmark import find_suite, load_suite

    std = yaml.safe_load(find_suite("standard").read_text())
    cov = yaml.safe_load(find_suite("coverage").read_text())
    for key in ("base", "overrides", "scale", "paths"):
        assert cov[key] == std[key], key
    assert set(cov["conditions"]) == {"realistic-imu", "real-vehicle"}
    for name, cond in cov["conditions"].items():
        assert cond == std["conditions"][name], name
    assert cov["estimators"] == std["estimators"][:2] and cov["first"] == std["first"]
    suite = load_suite("coverage")
    assert {f["kind"] for f in suite.flights} == {"flight"} and suite.control_role == []
    assert len(suite.flights) == len(STANDARD_PATHS) * 2 * 100
    assert len(load_suite("coverage", quick=True).flights) == len(STANDARD_PATHS) * 2 * 5


def test_control_role_flights_per_estimator_case_and_seed():
    from quadadapt.campaign.benchmark import load_suite

    suite = load_suite(None, quick=True)
    assert suite.control_role == STANDARD_CONTROL_ROLE
    entries = {e.get("name", e["type"]): e for e in suite.estimators}
    for path in STANDARD_PATHS:
        for cond in STANDARD_CONDITIONS:
            case = f"{path}/{cond}"
            for seed in ([0] if cond == "real-vehicle" else [0, 1]):
                at = [f for f in suite.flights if f["case"] == case and f["seed"] == seed]
                assert sorted(f["kind"] for f in at) == ["baseline", *["control"] * len(STANDARD_CONTROL_ROLE), "flight"]
                for name in STANDARD_CONTROL_ROLE:
                    (f,) = [f for f in at if f["kind"] == "control" and f["estimator"] == name]
                    assert f["raw"]["controller"]["estimator"] == name and f["raw"]["controller"]["variant"] == "adaptive"
                    assert f["raw"]["estimators"] == [entries[name]]  # the suite's entry, alone on the flight
                    assert f["raw"]["seed"] == seed
                    others = [g for g in at if g["kind"] != "control"]
                    # the same flight as the shadows' and the baseline's, but for who steers
                    for g in others:
                        assert g["raw"]["initial_state"] == f["raw"]["initial_state"] and g["raw"]["trajectory"] == f["raw"]["trajectory"]


def _cl(status="ok", pos=0.1, rate=0.2, name=None, error=(1.0, 1.0, 1.0)):
    s = {"status": status, "position_rmse_m": pos, "rate_error_rms_rad_s": rate, "estimators": {}, "control_estimator": name}
    if name is not None:
        s["estimators"][name] = {"role": "control", "error_pct": list(error)}
    return s


def test_control_role_flights_are_scored_against_the_baseline_of_the_same_case_and_seed(tiny):
    from quadadapt.campaign.benchmark import closed_loop_board, load_suite

    suite = load_suite(str(tiny))  # 2 conditions x 2 seeds; the flight, the baseline, rls steering
    ci = {c: k for k, c in enumerate(suite.file.conditions)}

    def base_pos(f):  # a different baseline for every case and seed: a mismatched pair shows
        return 0.1 + 0.05 * f["seed"] + 0.01 * ci[f["condition"]]

    results = []
    for f in suite.flights:
        b = base_pos(f)
        if f["kind"] == "baseline":
            results.append({"summary": _cl(pos=b, rate=2 * b)})
        elif f["kind"] == "flight":
            results.append({"summary": _cl(pos=1.25 * b, rate=2 * 1.5 * b, name="paper", error=(10.0, 20.0, 99.0))})
        else:  # rls in the control role: diverged on com-offset seed 1
            status = "diverged" if (f["condition"], f["seed"]) == ("com-offset", 1) else "ok"
            results.append({"summary": _cl(status, pos=1.1 * b, rate=2 * 0.9 * b, name="rls", error=(1.0, 3.0, 50.0)),
                            "series": {"t_s": [], "error_pct": {}}})
    cases = {f"lissajous/{c}": {"path": "lissajous", "condition": c, "identifiable_axes": ["x", "y"]} for c in suite.file.conditions}
    loop = scores.finite_or_none(closed_loop_board(suite, results, cases))
    assert loop["rows"] == ["paper", "rls", "fixed-true"]
    ideal = loop["cases"]["lissajous/ideal"]["rows"]
    assert ideal["paper"]["position"]["ratio_median"] == pytest.approx(1.25)
    assert ideal["paper"]["position"]["ratio_p90"] == pytest.approx(1.25)  # the same ratio on both seeds
    assert ideal["paper"]["rate"]["ratio_median"] == pytest.approx(1.5)
    assert ideal["rls"]["position"]["ratio_median"] == pytest.approx(1.1) and ideal["rls"]["rate"]["ratio_p90"] == pytest.approx(0.9)
    assert ideal["rls"]["identification"]["worst_median"] == 3.0  # worst of x, y; z not identifiable
    assert ideal["paper"]["identification"]["worst_median"] == 20.0
    assert ideal["fixed-true"]["position"]["ratio_median"] == pytest.approx(1.0) and ideal["fixed-true"]["identification"] is None
    assert ideal["fixed-true"]["position"]["median"] == pytest.approx(0.125)  # median of 0.1, 0.15
    com = loop["cases"]["lissajous/com-offset"]["rows"]["rls"]
    # the diverged flight is kept: counted, and an infinite ratio (the worst), not a missing one
    assert com["diverged"] == 1 and com["flights"] == 2 and com["statuses"] == {"diverged": 1, "ok": 1}
    assert com["position"]["seeds_with_baseline"] == 2 and com["position"]["ratio_p90"] is None  # inf, as JSON null
    assert com["identification"]["worst_p90"] is None
    # per condition: the paths and seeds of the condition pooled (one path here: the same numbers)
    assert loop["conditions"]["ideal"]["rows"]["rls"]["position"] == ideal["rls"]["position"]
    assert loop["conditions"]["com-offset"]["rows"]["rls"]["diverged"] == 1
    # and the usual scores of the estimator on the flights it steered
    assert ideal["rls"]["scores"]["role"] == "control" and ideal["rls"]["scores"]["final_error_pct"]["median"][1] == 3.0
    assert ideal["rls"]["scores"]["tracking"]["ratio_median"] == pytest.approx(1.1)


def test_a_diverged_control_role_flight_shows_as_diverged_in_the_tables():
    from quadadapt.campaign.benchmark import closed_loop_markdown
    from quadadapt.results.report import _closed_loop_tables, loop_cell

    flights = [(_cl("ok", 0.2, 0.2, "rls"), _cl(pos=0.1, rate=0.1), [True] * 3)] * 2 + [
        (_cl("diverged", 0.3, 5.0, "rls"), _cl(pos=0.1, rate=0.1), [True] * 3)]
    paper = [(_cl("ok", 0.15, 0.3, "paper"), _cl(pos=0.1, rate=0.1), [True] * 3)] * 2
    rows = {"paper": scores.closed_loop(paper, "paper"), "rls": scores.closed_loop(flights, "rls"),
            "fixed-true": scores.closed_loop([(b, b, m) for _, b, m in flights], None)}
    loop = scores.finite_or_none({"rows": ["paper", "rls", "fixed-true"], "estimators": ["rls"], "baseline": "fixed-true",
                                  "cases": {"p/c": {"path": "p", "condition": "c", "rows": rows}},
                                  "conditions": {"c": {"rows": rows}}})
    text = "\n".join(closed_loop_markdown({"closed_loop": loop}))
    # a diverged flight counts as an infinite ratio: the median of 2, 2, inf is 2
    assert "| c | 1.50 · 3.00 · 1.00 % | 2.00 · 2.00 · 1.00 % · diverged 1/3 | 0.1000 m · 0.100 rad/s | paper |" in text
    assert "| p/c | 1.50 · 3.00 · 1.00 % | 2.00 · 2.00 · 1.00 % · diverged 1/3 |" in text
    page = _closed_loop_tables({"closed_loop": loop})
    assert "diverged 1/3" in page and 'class="bad"' in page
    # the best closed loop: fewer divergences first, then the lower position ratio
    assert scores.best_closed_loop(loop["conditions"]["c"]["rows"], ["paper", "rls"]) == "paper"
    # half the flights diverged: the median is infinite, shown as such
    half = scores.finite_or_none(scores.closed_loop(flights[1:], "rls"))
    assert loop_cell(half) == "∞ · ∞ · ∞ % · diverged 1/2"


def test_scores_after_an_event_are_against_the_truth_after_it():
    truth_before, truth_after = [0.010, 0.010, 0.010], [0.008, 0.008, 0.012]
    final = [0.0081, 0.0080, 0.0100]
    # the summary's own numbers deliberately against the truth before the event
    s = {"status": "ok", "inertia_true_kg_m2": truth_before,
         "events": [{"applied_at_s": 0.0, "inertia_true_kg_m2": [0.011, 0.011, 0.011]},
                    {"applied_at_s": 1.5, "inertia_true_kg_m2": truth_after}],
         "estimators": {"rls": {"role": "shadow", "final_kg_m2": final, "error_pct": [-19.0, -20.0, 0.0],
                                "time_within_2pct_s": [0.1, 0.1, 0.1], "ci95_kg_m2": [0.00015, 0.00015, 0.00015],
                                "covers_truth": [False, False, True]}}}
    assert scores.truth_at_end(s).tolist() == truth_after
    assert scores.abs_error_pct(s, "rls") == pytest.approx([1.25, 0.0, 100 * 2 / 12])
    assert scores.coverage([s], "rls")["per_axis"] == [1.0, 1.0, 0.0]
    # the time to stay within 2 %: from the series (against the truth at each sample) where given
    assert scores.time_within(s, "rls", {"time_within_2pct_s": {"rls": [1.7, 2.0, None]}}).tolist() == [1.7, 2.0, INF]
    assert scores.time_within(s, "rls").tolist() == [0.1, 0.1, 0.1]
    # without events: the summary's numbers as they are
    plain = {**s, "events": []}
    assert scores.abs_error_pct(plain, "rls").tolist() == [19.0, 20.0, 0.0]
    assert scores.coverage([plain], "rls")["per_axis"] == [0.0, 0.0, 1.0]


def test_a_flight_series_takes_the_truth_at_each_sample():
    from types import SimpleNamespace

    from quadadapt.campaign.benchmark import flight_series

    t = np.arange(0, 3.0, 0.01)
    truth = np.where(t[:, None] < 1.5, 0.010, 0.008) * np.ones((1, 3))
    est = np.where(t[:, None] < 1.8, 0.010, 0.00805) * np.ones((1, 3))  # within 2 % of the new truth from 1.8 s
    result = SimpleNamespace(log={"t_s": t, "true_inertia_kg_m2": truth, "est_rls_kg_m2": est},
                             vehicle=SimpleNamespace(truth=SimpleNamespace(diag_kg_m2=truth[-1])),
                             estimators={"rls": {"log_column": "est_rls_kg_m2"}})
    series = flight_series(result, 10)
    assert series["time_within_2pct_s"]["rls"] == pytest.approx([1.8] * 3)
    assert len(series["t_s"]) == 30 and series["error_pct"]["rls"][0] == [0.0, 0.0, 0.0]  # before the drop: the old truth
    assert series["error_pct"]["rls"][16] == pytest.approx([25.0] * 3)  # t = 1.6 s: 0.010 against the new 0.008


def test_suite_fields_for_rows_and_roles_are_checked_in_one_line(tiny, tmp_path, capsys):
    from quadadapt.campaign.benchmark import load_suite

    def suite_with(**fields):
        raw = yaml.safe_load(TINY)
        raw.update(fields)
        path = tmp_path / "s.yaml"
        path.write_text(yaml.safe_dump(raw))
        return str(path)

    with pytest.raises(ScenarioError, match=r"control_role\[1\]: unknown estimator 'rsl' \(did you mean 'rls'\?\); known: rls$"):
        load_suite(suite_with(control_role=["rls", "rsl"]))
    code = main(["benchmark", suite_with(control_role=["rsl"]), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "control_role[0]: unknown estimator 'rsl'" in err and "Traceback" not in err
    with pytest.raises(ScenarioError, match=r"control_role\[0\]: 'paper' flies every flight"):
        load_suite(suite_with(control_role=["paper"]))
    with pytest.raises(ScenarioError, match=r"first: unknown estimator 'rsl' \(did you mean 'rls'\?\)"):
        load_suite(suite_with(first="rsl"))
    with pytest.raises(ScenarioError, match=r"quick.seeds_per_condition.idael: unknown condition 'idael' \(did you mean 'ideal'\?\)"):
        load_suite(suite_with(quick={"seeds_per_condition": {"idael": 1}}), quick=True)
    with pytest.raises(ScenarioError, match=r"control_role\[1\]: 'rls' is given twice"):
        load_suite(suite_with(control_role=["rls", "rls"]))
    with pytest.raises(ScenarioError, match=r"control_role: the control-role flights are scored against the baseline"):
        load_suite(suite_with(control_role=["rls"], baseline="none"))
    assert load_suite(suite_with(baseline="none")).control_role == []  # the default: nothing to score them against


def test_the_first_row_and_the_control_role_set_are_suite_fields(tiny, tmp_path):
    from quadadapt.campaign.benchmark import load_suite

    raw = yaml.safe_load(TINY)
    raw["estimators"] = [{"type": "rls", "torque": "lagged", "bias": True}, {"type": "iv", "name": "mine"}, {"type": "drem"}]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    suite = load_suite(str(path))
    assert suite.estimator_names == ["paper", "rls", "mine", "drem"]
    assert suite.control_role == ["rls"]  # the default: the suite's rls, iv and composite entries (by name)
    raw["first"] = "mine"
    path.write_text(yaml.safe_dump(raw))
    suite = load_suite(str(path))
    assert suite.estimator_names == ["mine", "paper", "rls", "drem"]  # one line moves a row to the front
    assert suite.control_role == ["rls", "mine"]  # and flies it in the control role by default
    assert load_suite(str(path), estimators=["rls"]).estimator_names == ["paper", "rls"]  # cut by --estimators
    raw["control_role"] = []
    path.write_text(yaml.safe_dump(raw))
    suite = load_suite(str(path))
    assert suite.control_role == [] and {f["kind"] for f in suite.flights} == {"flight", "baseline"}


# ---------------------------------------------------------------------------- any base (--base)
# The standard suite's flights on the default base, recorded on main at e9f231e before --base,
# the trajectory replacement and the size scaling existed (tests/benchmark_standard_resolved.json:
# sha256 of every flight's validated scenario, to_plain(parse_scenario(raw)), and of the flights'
# names, cases, seeds and kinds, in order, for --quick and the full suite).
RECORDED = Path(__file__).with_name("benchmark_standard_resolved.json")

# Table 1 (the paper's vehicle, the reference) and the Crazyflie (models/crazyflie2/params.yaml),
# written out here rather than read from the code under test.
T1_MASS, T1_G, T1_ARM = 0.52, 9.8, 0.205
CF_MASS, CF_G, CF_ARM = 0.027, 9.81, math.hypot(0.028, 0.028)


def _digest(items) -> str:
    return hashlib.sha256(json.dumps(items, sort_keys=True, default=str).encode()).hexdigest()


# Options added to the schema after the recording, at their defaults (off: they change no flight),
# and the recommended configuration, added to the suite as its first row after the recording.
_ADDED_ESTIMATOR_KEYS = {"com", "com_prior_std_m", "ci_hac", "cusum_threshold", "cusum_drift", "cusum_warmup_points",
                         "instrument_shift_periods", "lag_settle_taus", "lag_start"}
# iv-shift: the preset before the triangle form, kept beside it (shadow only).
_ADDED_ESTIMATORS = {"recommended", "iv-shift"}
# Controller keys added after the recording, at their defaults there (the trust gate: issue 19).
_ADDED_CONTROLLER_KEYS = {"delay_compensation": None, "trust_gate": {"enabled": True, "ci95_rel_max": 0.1}}


def _as_recorded(plain: dict) -> dict:
    out = dict(plain)
    assert all(plain["controller"][k] == v for k, v in _ADDED_CONTROLLER_KEYS.items())
    out["controller"] = {k: v for k, v in plain["controller"].items() if k not in _ADDED_CONTROLLER_KEYS}
    kept = [e for e in plain["estimators"] if e["name"] not in _ADDED_ESTIMATORS]
    assert all(not e.get("com") and not e.get("ci_hac") and e.get("cusum_threshold") is None
               and not e.get("instrument_shift_periods") and not e.get("lag_settle_taus") and not e.get("lag_start")
               for e in kept)
    out["estimators"] = [{k: v for k, v in e.items() if k not in _ADDED_ESTIMATOR_KEYS} for e in kept]
    return out


@pytest.mark.parametrize("quick", [True, False])
def test_the_default_base_resolves_to_the_flights_recorded_before_any_base(quick):
    from quadadapt.campaign.benchmark import load_suite
    from quadadapt.config.schema import parse_scenario, to_plain

    recorded = json.loads(RECORDED.read_text())["quick" if quick else "full"]
    suite = load_suite(None, quick=quick)
    # The recommended preset's control-role flights came after the recording too: one more per
    # case and seed, left out here (the others must be the recorded ones, in order).
    added = [f for f in suite.flights if f["kind"] == "control" and f["estimator"] in _ADDED_ESTIMATORS]
    flights = [f for f in suite.flights if not (f["kind"] == "control" and f["estimator"] in _ADDED_ESTIMATORS)]
    assert len(added) == len([f for f in suite.flights if f["kind"] == "baseline"])
    assert len(flights) == recorded["flights"]
    assert _digest([{k: v for k, v in f.items() if k != "raw"} for f in flights]) == recorded["meta_sha256"]
    assert _digest([_as_recorded(to_plain(parse_scenario(f["raw"]))) for f in flights]) == recorded["parsed_sha256"]
    assert suite.resolved["resolved"]["scale"] == {"reference": "quadrotor", "mass": 1.0, "length": 1.0, "torque": 1.0,
                                                   "paths": 1.0}


def _case(suite, case, kind="flight"):
    from quadadapt.config.schema import parse_scenario, to_plain

    return to_plain(parse_scenario(next(f["raw"] for f in suite.flights if f["case"] == case and f["kind"] == kind)))


def test_base_by_name_and_by_file_flies_the_crazyflie():
    from quadadapt.assets import shipped_scenarios
    from quadadapt.campaign.benchmark import load_suite

    by_name = load_suite(None, quick=True, base="crazyflie-identify")
    by_file = load_suite(None, quick=True, base=str(shipped_scenarios()["crazyflie-identify"]))
    assert [f["raw"] for f in by_name.flights] == [f["raw"] for f in by_file.flights]
    assert len(by_name.flights) == 390
    assert by_name.resolved["resolved"]["base"] == "crazyflie-identify"  # suite.yaml says which base flew
    flight = _case(by_name, "lissajous/ideal")
    assert flight["vehicle"]["model"] == "crazyflie2"
    assert flight["vehicle"]["nominal"]["mass_kg"] == CF_MASS
    assert flight["controller"]["alpha"] == 20.0  # the base's gains, not the suite's own base
    assert flight["simulation"]["duration_s"] == 2.0 and flight["logging"]["rerun"] is False
    assert flight["sensors"]["type"] == "identity"  # the suite's sensors: the base's realistic IMU only where a condition says
    assert _case(by_name, "lissajous/realistic-imu")["sensors"]["type"] == "realistic"
    assert flight["expect"] == _case(load_suite(None, quick=True), "lissajous/ideal")["expect"]  # the base's bounds dropped
    # the paths as written (scale.paths: fixed)
    assert flight["trajectory"]["amplitude_m"] == [1.0, 0.6, 0.2]


def test_a_hover_path_replaces_the_bases_lissajous():
    from quadadapt.campaign.benchmark import load_suite

    suite = load_suite(None, quick=True, base="crazyflie-identify")
    assert _case(suite, "hover/ideal")["trajectory"] == {"type": "hover", "center_m": [0.0, 0.0, 1.0],
                                                        "yaw": {"type": "constant", "value_rad": 0.0}}
    assert _case(suite, "circle/lag20")["trajectory"]["radius_m"] == 1.0


def test_conditions_and_estimators_scale_with_the_base_vehicle():
    from quadadapt.campaign.benchmark import load_suite

    suite = load_suite(None, quick=True, base="crazyflie-identify")
    mass, arm = CF_MASS / T1_MASS, CF_ARM / T1_ARM
    torque = (CF_MASS * CF_G * CF_ARM) / (T1_MASS * T1_G * T1_ARM)
    real = _case(suite, "excitation/real-vehicle")
    assert real["vehicle"]["perturbation"]["com_offset_m"] == pytest.approx([0.01 * arm, 0.01 * arm, 0.0], rel=1e-12)
    attach, drop = real["events"]
    for e in (attach, drop):
        assert e["mass_kg"] == pytest.approx(0.1 * mass, rel=1e-12)  # 0.1 kg on 0.52: 19 % of the vehicle, on either
        assert e["inertia_kg_m2"] == pytest.approx([0.0015 * mass * arm**2, 0.0015 * mass * arm**2, 0.0005 * mass * arm**2],
                                                   rel=1e-12)
    assert _case(suite, "hover/com-offset")["vehicle"]["perturbation"]["com_offset_m"] == pytest.approx([0.01 * arm, 0, 0],
                                                                                                        rel=1e-12)
    # the limited rotors are the Crazyflie's own: 0.13022 N per rotor, 71.6 ms
    rotors = _case(suite, "lissajous/lag20")["rotors"]
    assert (rotors["f_max_n"], rotors["tau_m_s"]) == (0.13022, 0.0716)
    ests = {e["name"]: e for e in real["estimators"]}
    assert ests["rls"]["row_std_nm"] == pytest.approx(1e-3 * torque, rel=1e-12)  # the zoo default, scaled
    assert ests["iv"]["row_std_nm"] == pytest.approx(1e-3 * torque, rel=1e-12)
    assert ests["composite"]["gamma2"] == 0.0002  # the base controller's tracking-law gain
    for name in ("ideal", "lag20", "gusty"):
        assert _case(suite, f"figure8/{name}")["events"] == []
    scale = suite.resolved["resolved"]["scale"]
    assert scale["mass"] == pytest.approx(mass, rel=1e-12) and scale["torque"] == pytest.approx(torque, rel=1e-12)


def _suite_file(tmp_path, **fields) -> str:
    raw = yaml.safe_load(TINY)
    raw.update(fields)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def test_scale_paths_arm_and_no_reference(tmp_path):
    from quadadapt.campaign.benchmark import load_suite

    arm = CF_ARM / T1_ARM
    scaled = load_suite(_suite_file(tmp_path, scale={"reference": "quadrotor", "paths": "arm"}), base="crazyflie-identify")
    traj = _case(scaled, "lissajous/ideal")["trajectory"]
    assert traj["amplitude_m"] == pytest.approx([1.0 * arm, 0.6 * arm, 0.2 * arm], rel=1e-12)
    assert traj["center_m"] == [0.0, 0.0, 1.0] and traj["frequency_hz"] == [0.2, 0.4, 0.3]
    # without a reference every number stays as written, on any base
    plain = load_suite(_suite_file(tmp_path), base="crazyflie-identify")
    assert _case(plain, "lissajous/com-offset")["vehicle"]["perturbation"]["com_offset_m"] == [0.01, 0.0, 0.0]
    assert _case(plain, "lissajous/com-offset")["estimators"][0]["row_std_nm"] == 1e-3


def test_an_unknown_base_is_one_line_with_a_close_match(tmp_path, capsys):
    from quadadapt.campaign.benchmark import load_suite

    with pytest.raises(ScenarioError, match=r"^--base: unknown scenario 'crazyflie-identfy' \(did you mean 'crazyflie-identify'\?\)"):
        load_suite(None, base="crazyflie-identfy")
    with pytest.raises(ScenarioError, match=r"^--base: no such scenario file nowhere/x.yaml$"):
        load_suite(None, base="nowhere/x.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle: {model: crazyflie3}\n")
    with pytest.raises(ScenarioError, match=r"--base \S*bad.yaml: vehicle.model: .*did you mean 'crazyflie2'"):
        load_suite(None, base=str(bad))
    code = main(["benchmark", "--quick", "--base", "crazyflie-identfy", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "did you mean 'crazyflie-identify'" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_a_mapping_of_another_kind_replaces_the_one_before_it():
    from quadadapt.campaign.benchmark import _merge

    base = {"sensors": {"type": "realistic", "imu": {"gyro_noise": 1}}, "wind": {"constant_m_s": [1, 0, 0], "dryden": None},
            "rotors": {"mode": "limited", "thrust_to_weight": 3.0}}
    got = _merge(base, {"sensors": {"type": "identity"}, "wind": {"constant_m_s": [0, 0, 0]}, "rotors": {"mode": "ideal"}})
    assert got == {"sensors": {"type": "identity"}, "wind": {"constant_m_s": [0, 0, 0], "dryden": None}, "rotors": {"mode": "ideal"}}
    # the same kind merges: a limited condition keeps the base's own limit
    assert _merge(base, {"rotors": {"mode": "limited", "tau_m_s": 0.03}})["rotors"] == \
        {"mode": "limited", "thrust_to_weight": 3.0, "tau_m_s": 0.03}
    assert _merge(base, {"sensors": {"type": "realistic", "mocap": {}}})["sensors"] == \
        {"type": "realistic", "imu": {"gyro_noise": 1}, "mocap": {}}


@pytest.mark.parametrize("name", ["identify", "gusty", "hover"])
def test_every_condition_resolves_on_a_table1_base_file_with_its_own_rotors(name):
    from quadadapt.assets import shipped_scenarios
    from quadadapt.campaign.benchmark import load_suite

    base = yaml.safe_load(shipped_scenarios()[name].read_text())
    suite = load_suite(None, quick=True, base=name)
    assert suite.resolved["resolved"]["scale"]["mass"] == 1.0  # the Table 1 vehicle: sizes as written
    assert _case(suite, "hover/ideal")["rotors"]["mode"] == "ideal"  # not the base's limited keys: they are refused there
    assert _case(suite, "hover/ideal")["wind"] == _case(load_suite(None, quick=True), "hover/ideal")["wind"]  # no base wind
    own = base.get("rotors", {})
    if own.get("mode") == "limited":  # a limited condition keeps the base's own limit and lag
        lag20 = _case(suite, "hover/lag20")["rotors"]
        assert all(lag20[k] == v for k, v in own.items())
