"""identify-log: the log input stage and the command, against a simulated Crazyflie whose inertia is
known, then on the real Crazyflie segments.

The oracle log: a rigid body (Euler's equations, RK4 with 8 sub-steps per record) driven by known
rotor commands (hover plus multisines on roll, pitch and yaw) through the Crazyflie's thrust
curve, the first-order lag on the command (71.6 ms) and its mixer, logged at ~1011 Hz with 30 µs
timestamp jitter, one 6 ms hole, commands quantised to 16 bits and the gyro in float32 deg/s, as
the uSD deck writes them. Noise-free, so what is left is the replay's own error: resampling the
jittered records onto the uniform grid (linear, O(dt²·ω̈)) and the trapezoid rule of the
regression (O(dt²)). Over 12 s both stay far below 0.1 %, the tolerance used (measured: ~1e-4 %).
"""

from __future__ import annotations

import json
import re
import math

import numpy as np
import pytest

from quadadapt.cli import main
from quadadapt.logs.cfusdlog import UsdLog, make_event, write_usdlog
from quadadapt.logs.replay import FlightLog, LogInputError, lagged, load_vehicle, prepare, read_log, write_csv
from quadadapt.results import identify_log as il

VEHICLE = load_vehicle("crazyflie2")
TRUE_KG_M2 = np.array([1.25e-5, 1.40e-5, 2.30e-5])  # neither the start (Förster 2015) nor a reference
RATE_HZ = 1011.0
DURATION_S = 12.0
T_START_S = 20.0  # boot time of the first record
HOLE_S = (26.0, 26.006)  # no records in this stretch: the replay must split here
TOL = 0.001


def _commands(t: np.ndarray) -> np.ndarray:
    """(n, 4) normalised commands: hover plus roll, pitch and yaw multisines through the mixer's signs."""
    x, y = VEHICLE.positions_m[:, 0], VEHICLE.positions_m[:, 1]
    roll = 0.06 * np.sin(2 * np.pi * 1.3 * t) + 0.04 * np.sin(2 * np.pi * 3.1 * t + 0.5)
    pitch = 0.06 * np.sin(2 * np.pi * 1.7 * t + 1.0) + 0.04 * np.sin(2 * np.pi * 2.9 * t)
    yaw = 0.10 * np.sin(2 * np.pi * 0.9 * t + 0.3) + 0.06 * np.sin(2 * np.pi * 2.3 * t)
    u = 0.66 + roll[:, None] * np.sign(y) - pitch[:, None] * np.sign(x) + yaw[:, None] * VEHICLE.yaw_signs
    return np.round(np.clip(u, 0, 1) * 65535) / 65535  # what the log's 16-bit commands can say


def _torque(u_f: np.ndarray) -> np.ndarray:
    return VEHICLE.thrust_from_command(u_f) @ VEHICLE.mixer_rows.T


def _euler(omega: np.ndarray, tau: np.ndarray) -> np.ndarray:
    i = TRUE_KG_M2
    return (tau - np.cross(omega, i * omega)) / i


def simulate(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time s, true body rates rad/s (n, 3), commands (n, 4)) of the oracle flight."""
    rng = np.random.default_rng(seed)
    n = int(DURATION_S * RATE_HZ)
    t = T_START_S + np.arange(n) / RATE_HZ + rng.uniform(-30e-6, 30e-6, n)
    t = t[(t < HOLE_S[0]) | (t > HOLE_S[1])]
    t = np.round(t * 1e6) * 1e-6  # the uSD clock ticks in µs
    u = _commands(t)
    T = VEHICLE.motor_time_constant_s
    omega = np.zeros((len(t), 3))
    w = np.array([0.0, 0.0, 0.0])
    uf = u[0].copy()
    sub = 8
    for k in range(len(t) - 1):
        omega[k] = w
        h = (t[k + 1] - t[k]) / sub
        for s in range(sub):
            # The lag's exact solution inside the held command gives the torque at any instant.
            def tau_at(dt_s: float) -> np.ndarray:
                return _torque(u[k] + (uf - u[k]) * math.exp(-dt_s / T))
            k1 = _euler(w, tau_at(0.0))
            k2 = _euler(w + 0.5 * h * k1, tau_at(0.5 * h))
            k3 = _euler(w + 0.5 * h * k2, tau_at(0.5 * h))
            k4 = _euler(w + h * k3, tau_at(h))
            w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            uf = u[k] + (uf - u[k]) * math.exp(-h / T)
    omega[-1] = w
    return t, omega, u


@pytest.fixture(scope="module")
def flight():
    return simulate()


@pytest.fixture(scope="module")
def usd_path(flight, tmp_path_factory):
    t, omega, u = flight
    path = tmp_path_factory.mktemp("logs") / "sim.cfusdlog"
    gyro = np.degrees(omega).astype(np.float32)
    cols = {"gyro.x": gyro[:, 0], "gyro.y": gyro[:, 1], "gyro.z": gyro[:, 2]}
    cols.update({f"motor.m{i + 1}": np.round(u[:, i] * 65535).astype(np.uint32) for i in range(4)})
    types = {**{c: "f" for c in ("gyro.x", "gyro.y", "gyro.z")}, **{f"motor.m{i + 1}": "I" for i in range(4)}}
    write_usdlog(path, UsdLog(2, (make_event("fixedFrequency", 0xFFFF, t, cols, types),)))
    return path


@pytest.fixture(scope="module")
def csv_path(flight, tmp_path_factory):
    t, omega, u = flight
    path = tmp_path_factory.mktemp("logs") / "sim.csv"
    write_csv(path, t, omega, u, "command")
    return path


@pytest.fixture(scope="module")
def usd_result(usd_path):
    return il.identify(read_log(usd_path, VEHICLE), VEHICLE)  # the default set: recommended, rls, iv


def _err(est, true=TRUE_KG_M2) -> np.ndarray:
    return (np.asarray(est, dtype=float) - true) / true


# ---------------------------------------------------------------------------- the input stage
def test_mixer_rows_are_the_models_rotor_sites_and_gears():
    """The torque identify-log builds from params.yaml is MuJoCo's for the Crazyflie's MJCF."""
    import mujoco

    from quadadapt.assets import model_dir
    from quadadapt.results.analysis import rotor_torque_nm

    model = mujoco.MjModel.from_xml_path(str(model_dir().parent / "crazyflie2" / "crazyflie2.xml"))
    f = np.random.default_rng(1).uniform(0, 0.13, (5, 4))
    np.testing.assert_allclose(f @ VEHICLE.mixer_rows.T, rotor_torque_nm(model, np.zeros(3), f), rtol=1e-12, atol=1e-15)


def test_the_lag_is_exact_for_a_held_command():
    t = np.array([0.0, 0.01, 0.03, 0.1])
    u = np.array([[0.0], [1.0], [1.0], [1.0]])
    out = lagged(t, u, 0.05)
    expected = 1 - np.exp(-(t[1:] - 0.01) / 0.05)
    np.testing.assert_allclose(out[1:, 0], np.concatenate([[0.0], expected[1:]]), rtol=1e-12)


def test_a_hole_splits_the_segment_and_nothing_is_interpolated_across_it(usd_path):
    rep = prepare(read_log(usd_path, VEHICLE), VEHICLE)
    assert len(rep.pieces) == 2 and len(rep.gaps_s) == 1
    lo, hi = rep.gaps_s[0]
    assert lo < HOLE_S[0] and hi > HOLE_S[1]
    t = rep.columns()["t_s"]
    assert not np.any((t > lo) & (t < hi)), "a grid sample inside the hole"
    for p in rep.pieces:
        np.testing.assert_allclose(np.diff(p.t_s), rep.period_s, rtol=1e-9)
    assert rep.period_s == pytest.approx(1 / RATE_HZ, rel=1e-3)


def test_the_usd_and_csv_readers_give_the_same_log(usd_path, csv_path, flight):
    a, b = read_log(usd_path, VEHICLE), read_log(csv_path, VEHICLE)
    np.testing.assert_allclose(a.time_s, b.time_s, atol=1e-9)
    np.testing.assert_allclose(a.rotor, b.rotor, atol=1e-12)
    np.testing.assert_allclose(a.gyro_rad_s, b.gyro_rad_s, rtol=1e-6, atol=1e-7)  # float32 deg/s in the uSD log
    np.testing.assert_allclose(b.gyro_rad_s, flight[1], rtol=1e-15)


# ---------------------------------------------------------------------------- the oracle
def test_the_estimators_recover_the_simulated_inertia_from_the_usd_log(usd_result):
    s = usd_result.summary
    assert list(s["estimators"]) == ["recommended", "rls", "iv"]
    for name in ("recommended", "rls", "iv"):
        err = _err(s["estimators"][name]["final_kg_m2"])
        assert np.all(np.abs(err) < TOL), f"{name}: relative errors {err}"
    assert s["identified_axes"] == ["x", "y", "z"] and s["not_identified_axes"] == []
    assert s["pieces"] == 2 and len(s["gaps_s"]) == 1


def test_the_offline_fits_recover_the_simulated_inertia(usd_result):
    for fit in (usd_result.offline, usd_result.offline_interval):
        err = _err(fit.inertia_kg_m2)
        assert np.all(np.abs(err) < TOL), f"offline ({fit.form}): relative errors {err}"
        assert np.all(np.abs(fit.com_m[:2]) < 1e-6)  # the simulated CoM is the rotors' centre (m)
    iv = usd_result.summary["offline_fit_iv"]
    assert iv["instrument_shift_periods"] == 1 and np.all(np.abs(_err(iv["inertia_kg_m2"])) < TOL)


def test_the_estimates_start_elsewhere_and_converge(usd_result):
    """They start at Förster 2015's inertia (33-60 % off here) and end within the tolerance."""
    track = usd_result.tracks[0]
    assert np.all(np.abs(_err(track.inertia_kg_m2[0])) > 0.15)
    settle = usd_result.summary["estimators"]["rls"]["time_within_2pct_of_final_s"]
    assert all(v is not None and v < T_START_S + DURATION_S - 2 for v in settle)


def test_the_csv_log_gives_the_usd_logs_answer(usd_result, csv_path):
    s = il.identify(read_log(csv_path, VEHICLE), VEHICLE, estimators="rls").summary
    np.testing.assert_allclose(s["estimators"]["rls"]["final_kg_m2"], usd_result.summary["estimators"]["rls"]["final_kg_m2"],
                               rtol=1e-4)
    assert np.all(np.abs(_err(s["estimators"]["rls"]["final_kg_m2"])) < TOL)


def test_a_thrust_log_needs_no_motor_model(flight, tmp_path):
    """f1..f4 columns are the thrusts the rotors produce: with them the lag is not applied again."""
    t, omega, u = flight
    f = VEHICLE.thrust_from_command(lagged(t, u, VEHICLE.motor_time_constant_s))
    path = tmp_path / "thrust.csv"
    write_csv(path, t, omega, f, "thrust")
    s = il.identify(read_log(path, VEHICLE), VEHICLE, estimators="rls").summary
    assert s["rotor_columns"] == "thrust"
    assert np.all(np.abs(_err(s["estimators"]["rls"]["final_kg_m2"])) < TOL)


def test_an_estimator_that_models_the_lag_itself_gets_the_raw_commands(usd_path, tmp_path):
    """``torque: lagged`` (the zoo's lag on the torque) sees the unlagged torque and lags it with
    the vehicle's time constant: near hover the two lags agree, so it also lands close."""
    spec = tmp_path / "est.yaml"
    spec.write_text("estimators:\n  - {type: rls, name: rls-lagged, torque: lagged, row_std_nm: 2.0e-6}\n")
    s = il.identify(read_log(usd_path, VEHICLE), VEHICLE, estimators=str(spec)).summary
    assert s["estimators"]["rls-lagged"]["torque"] == "lagged"
    assert np.all(np.abs(_err(s["estimators"]["rls-lagged"]["final_kg_m2"])) < 0.03)


# ---------------------------------------------------------------------------- the command
def _cli(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors: one line, exit 2
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_command_writes_a_complete_run_folder(usd_path, tmp_path, capsys):
    out = tmp_path / "run"
    code, stdout, err = _cli(["identify-log", str(usd_path), "--segment", "21:29", "--estimators", "rls",
                              "--out", str(out)], capsys)
    assert code == 0, err
    assert {p.name for p in out.iterdir()} == {".quadadapt", "summary.json", "signals.npz", "estimators.yaml", "recording.rrd"}
    assert json.loads((out / ".quadadapt").read_text())["kind"] == "identify-log"
    s = json.loads((out / "summary.json").read_text())
    assert 20.99 <= s["segment_s"][0] and s["segment_s"][1] <= 29.01
    for key in ("estimators", "offline_fit", "offline_fit_per_interval", "excitation", "identified_axes",
                "not_identified_axes", "references", "motor_model", "gaps_s"):
        assert key in s
    e = s["estimators"]["rls"]
    assert e["ci95_kg_m2"] is not None and len(e["time_within_2pct_of_final_s"]) == 3
    assert set(s["references"]) == {"eschmann2024", "foerster2015"}
    assert s["references"]["eschmann2024"]["inertia_kg_m2"][:2] == pytest.approx([1.029e-5, 1.105e-5], rel=1e-3)
    assert s["references"]["foerster2015"]["inertia_kg_m2"] == pytest.approx([1.66e-5, 1.67e-5, 2.93e-5], rel=5e-3)
    with np.load(out / "signals.npz") as z:
        assert z["nu_rad_s"].shape == (s["samples"], 3) and z["estimate/rls/inertia_kg_m2"].shape == (s["samples"], 3)
    from rerun.chunk import RrdReader

    paths = {str(c.entity_path) for c in RrdReader(str(out / "recording.rrd")).stream()}
    assert "/plots/inertia/Ix/rls" in paths and "/plots/inertia/Ix/eschmann2024" in paths and "/plots/residual/x" in paths
    assert "rls" in stdout and "run folder" in stdout
    # Its own kind of folder is replaced; a user's folder is not.
    assert _cli(["identify-log", str(usd_path), "--segment", "21:23", "--estimators", "rls", "--out", str(out)], capsys)[0] == 0
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    code, _, err = _cli(["identify-log", str(usd_path), "--estimators", "rls", "--out", str(foreign)], capsys)
    assert code == 2 and "--out" in err and (foreign / "notes.txt").exists()


@pytest.fixture
def junk(tmp_path):
    p = tmp_path / "picture.png"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR")
    return p


@pytest.mark.parametrize("argv, names", [
    (["identify-log", "{missing}"], "LOG"),
    (["identify-log", "{junk}"], "LOG"),
    (["identify-log", "{text}"], "LOG"),
    (["identify-log", "{usd}", "--segment", "100:200"], "--segment"),
    (["identify-log", "{usd}", "--segment", "9"], "--segment"),
    (["identify-log", "{usd}", "--estimators", "rlss"], "--estimators"),
    (["identify-log", "{usd}", "--estimators", "paper"], "--estimators"),
    (["identify-log", "{usd}", "--vehicle", "crazyflie3"], "--vehicle"),
    (["identify-log", "{usd}", "--motor-tau-s", "-1"], "--motor-tau-s"),
])
def test_bad_input_is_one_line_naming_the_argument(argv, names, usd_path, junk, tmp_path, capsys):
    text = tmp_path / "notes.csv"
    text.write_text("a,b\n1,2\n")
    files = {"missing": tmp_path / "nope.cfusdlog", "junk": junk, "text": text, "usd": usd_path}
    argv = [a.format(**{k: str(v) for k, v in files.items()}) for a in argv] + ["--out", str(tmp_path / "out")]
    code, _, err = _cli(argv, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and names in lines[0], err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


def test_a_flight_log_checks_itself():
    with pytest.raises(LogInputError, match="does not increase"):
        FlightLog("x", np.array([0.0, 0.0, 1.0]), np.zeros((3, 3)), np.zeros((3, 4)))
    with pytest.raises(LogInputError, match="not finite"):
        FlightLog("x", np.array([0.0, 0.5, 1.0]), np.full((3, 3), np.nan), np.zeros((3, 4)))


# ---------------------------------------------------------------------------- real flights
REAL = {}


def _real(name: str) -> dict:
    if name not in REAL:
        REAL[name] = il.identify(il.resolve_log(name, VEHICLE), VEHICLE, estimators="recommended,rls").summary
    return REAL[name]


ESCHMANN = np.array([1.029e-5, 1.105e-5])


def test_log15_gives_the_published_roll_and_pitch_inertia():
    """The recommended estimator (the preset as a replay flies it: the shifted-instrument IV with
    the CoM, on the log stage's torque) on log15 55-90 s: Ixx, Iyy within 15 % of Eschmann 2024
    and within 2 % of the offline (least-squares) fit of the same segment, and its own form's
    offline fit (the batch IV) to 0.1 %, which checks the recursion on real data; Izz not
    identified."""
    s = _real("log15_55_90")
    assert s["recommended_estimator"] == il.RECOMMENDED == "recommended"
    rec = np.array(s["estimators"][il.RECOMMENDED]["final_kg_m2"])
    assert np.all(np.abs(rec[:2] / ESCHMANN - 1) < 0.15), rec
    off = np.array(s["offline_fit"]["inertia_kg_m2"])
    assert np.all(np.abs(rec[:2] / off[:2] - 1) < 0.02), (rec, off)
    off_iv = np.array(s["offline_fit_iv"]["inertia_kg_m2"])
    assert np.all(np.abs(rec / off_iv - 1) < 1e-3), (rec, off_iv)
    assert "alarms_s" not in s["estimators"][il.RECOMMENDED]  # no change test on a log (il.LOG_RECOMMENDED)
    assert s["identified_axes"] == ["x", "y"] and s["not_identified_axes"] == ["z"]


def test_the_yaw_segments_identify_izz_and_agree():
    a, b = _real("log16_32_38"), _real("log16_45_49")
    assert "z" in a["identified_axes"] and "z" in b["identified_axes"]
    za, zb = (x["estimators"][il.RECOMMENDED]["final_kg_m2"][2] for x in (a, b))
    assert abs(za / zb - 1) < 0.10, (za, zb)


def test_a_parquet_log_reads_like_the_csv(csv_path, tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    log = read_log(csv_path, VEHICLE)
    table = pa.table({"time_s": log.time_s, "p": log.gyro_rad_s[:, 0], "q": log.gyro_rad_s[:, 1], "r": log.gyro_rad_s[:, 2],
                      **{f"u{i + 1}": log.rotor[:, i] for i in range(4)}, "note": ["x"] * len(log)})
    path = tmp_path / "sim.parquet"
    pq.write_table(table, path)
    back = read_log(path, VEHICLE)
    np.testing.assert_array_equal(back.time_s, log.time_s)
    np.testing.assert_array_equal(back.gyro_rad_s, log.gyro_rad_s)
    np.testing.assert_array_equal(back.rotor, log.rotor)


def test_the_same_log_gives_the_same_summary(usd_path):
    log = read_log(usd_path, VEHICLE)
    a = il.identify(log, VEHICLE, segment_s=(21.0, 23.0), estimators="rls,iv").summary
    b = il.identify(log, VEHICLE, segment_s=(21.0, 23.0), estimators="rls,iv").summary
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_a_users_estimator_runs_on_a_log(usd_path, tmp_path, monkeypatch):
    (tmp_path / "frozen.py").write_text(
        "from quadadapt.estimators.base import Estimator\n"
        "class Frozen(Estimator):\n"
        "    def reset(self, w1_0, inertia_0_kg_m2):\n        self._i = tuple(inertia_0_kg_m2); self._w1 = tuple(w1_0)\n"
        "    def update(self, sig, dt_s):\n        pass\n"
        "    @property\n    def w1(self):\n        return self._w1\n"
        "    @property\n    def inertia_kg_m2(self):\n        return self._i\n")
    monkeypatch.chdir(tmp_path)
    s = il.identify(read_log(usd_path, VEHICLE), VEHICLE, segment_s=(21.0, 22.0), estimators="rls,frozen.py:Frozen").summary
    start = s["starting_estimate_kg_m2"]
    assert s["estimators"]["frozen"]["final_kg_m2"] == pytest.approx(start)
    assert s["estimators"]["frozen"]["ci95_kg_m2"] is None


def test_an_open_ended_segment_runs_to_the_end_of_the_log(usd_path):
    rep = prepare(read_log(usd_path, VEHICLE), VEHICLE, il.parse_segment("29:"))
    assert rep.segment_s[0] >= 29.0 and rep.segment_s[1] == pytest.approx(rep.log_span_s[1])


@pytest.mark.parametrize("segment, identified", [
    ("log15_55_90", ["x", "y"]), ("log10_35_65", []), ("log16_32_38", ["z"]), ("log16_45_49", ["z"])])
def test_what_each_shipped_segment_identifies(segment, identified):
    """The table of docs/real-flights.md: which axes each real segment pins down."""
    assert _real(segment)["identified_axes"] == identified


# ---------------------------------------------------------------------------- sim against real
def test_on_the_oracle_log_the_identified_inertia_predicts_the_rates(usd_result):
    """Noise-free: the identified inertia (the simulated one, within 1e-6) predicts the logged
    rates to the replay's own error at every horizon; the published Crazyflie inertias (the
    simulated vehicle is not theirs) miss by far more. tests/test_sim_vs_real.py has the noisy case."""
    block = usd_result.summary["sim_vs_real"]
    assert [h["label"] for h in block["horizons"]] == ["1 step", "10 ms", "50 ms", "100 ms"]
    sets = block["parameter_sets"]
    assert set(sets) == {"identified", "eschmann2024", "foerster2015"}
    assert usd_result.summary["recommended_estimator"] == "recommended"
    assert sets["identified"]["simulated_kg_m2"] == pytest.approx(
        usd_result.summary["estimators"]["recommended"]["final_kg_m2"], rel=1e-12)
    assert sets["eschmann2024"]["simulated_kg_m2"][2] == pytest.approx(VEHICLE.references["model"][2])  # Izz: the model's
    for label in ("1 step", "10 ms", "50 ms", "100 ms"):
        ident = np.array(sets["identified"]["rms_rad_s"][label])
        assert np.all(ident < 1e-4), (label, ident)
        for ref in ("eschmann2024", "foerster2015"):
            assert np.all(np.array(sets[ref]["rms_rad_s"][label]) > 10 * ident), (label, ref)
        assert block["best_per_axis"][label] == ["identified"] * 3
        assert all(v < -90 for row in block["identified_vs_pct"].values() for v in row[label])


def test_the_command_shows_sim_vs_real(usd_path, tmp_path, capsys):
    out = tmp_path / "run"
    code, stdout, err = _cli(["identify-log", str(usd_path), "--segment", "21:23", "--estimators", "rls",
                              "--out", str(out)], capsys)
    assert code == 0, err
    assert "sim vs real" in stdout and "hold (no model)" in stdout
    s = json.loads((out / "summary.json").read_text())
    m = s["sim_vs_real"]["starts"]
    assert m > 50
    with np.load(out / "signals.npz") as z:
        assert z["sim_vs_real/start_t_s"].shape == (m,)
        assert z["sim_vs_real/logged_rad_s"].shape == z["sim_vs_real/identified/predicted_rad_s"].shape == (m, 4, 3)
    from rerun.chunk import RrdReader

    paths = {str(c.entity_path) for c in RrdReader(str(out / "recording.rrd")).stream()}
    assert {"/plots/sim_vs_real/p/logged", "/plots/sim_vs_real/q/identified", "/plots/sim_vs_real/r/foerster2015"} <= paths


def test_on_log15_the_rate_prediction_as_the_docs_say():
    """docs/real-flights.md's reading of the real log: the identified inertia predicts roll/pitch
    better than Eschmann 2024's at every horizon (it is a few % larger); Förster 2015's, 50-60 %
    larger still, predicts pitch better at every horizon; on yaw no model beats holding the rate."""
    b = _real("log15_55_90")["sim_vs_real"]
    sets = b["parameter_sets"]
    for label in ("1 step", "10 ms", "50 ms", "100 ms"):
        ident, esch, foer = (np.array(sets[k]["rms_rad_s"][label]) for k in ("identified", "eschmann2024", "foerster2015"))
        assert np.all(ident[:2] < esch[:2]), label
        assert foer[1] < ident[1], label
        assert np.all(np.array(b["hold_rms_rad_s"][label][:2]) > ident[:2]), label
    assert b["hold_rms_rad_s"]["10 ms"][2] < min(sets[k]["rms_rad_s"]["10 ms"][2] for k in sets)


def test_the_recommended_entry_on_a_log_is_the_log_recipe(tmp_path):
    """On a log the preset's name flies LOG_RECOMMENDED: the shifted-instrument IV with the
    stage's torque and no change test (results/identify_log.py says why)."""
    start = il.starting_estimate(VEHICLE)
    (entry,) = il.estimator_entries("recommended", start)
    assert (entry["type"], entry["name"], entry["instrument_shift_periods"], entry["com"]) == ("iv", "recommended", 1, True)
    assert entry["torque"] == "commanded" and entry["cusum_threshold"] is None
    assert entry["row_std_nm"] < 1e-4  # scaled to the Crazyflie
    path = tmp_path / "e.yaml"
    path.write_text("- {type: recommended, name: mine, torque: lagged}\n- {type: recommended, name: two, row_std_nm: 0.002}\n")
    mine, two = il.estimator_entries(str(path), start)
    assert (mine["torque"], mine["cusum_threshold"]) == ("lagged", None)  # what the entry says is kept
    assert two["row_std_nm"] == 0.002 and two["torque"] == "commanded"
    with pytest.raises(il.IdentifyLogError, match="did you mean 'recommended'"):
        il.estimator_entries("recomended", start)


def test_the_com_is_estimated_on_a_real_log_and_agrees_with_the_offline_fit():
    """The replay hands the estimators the collective thrust (the CoM's column): on log15 the
    recommended estimator's (rx, ry) is the offline fit's, half a millimetre off the centre."""
    s = _real("log15_55_90")
    rec = np.array(s["estimators"][il.RECOMMENDED]["com_m"][:2])
    off = np.array(s["offline_fit"]["com_m"][:2])
    assert abs(rec[0]) > 2e-4 and np.all(np.abs(rec - off) < 5e-5), (rec, off)


# ---------------------------------------------------------------------------- PX4 ULog
def test_a_ulog_gives_the_csv_logs_answer(flight, csv_path, tmp_path):
    """The simulated flight written as a PX4 ULog (rates in FRD, float32; the motor commands at
    250 Hz, held between records) reads back through pyulog into the same log and the same
    identification as the CSV of the same flight, within float32's rounding."""
    pytest.importorskip("pyulog")
    from quadadapt.logs.ulog import write_ulog

    t, omega, u = flight
    path = tmp_path / "sim.ulg"
    every = 4  # motors at a quarter of the rate topic's rate, as PX4 often logs them
    write_ulog(path, t, omega, t[::every], u[::every])
    log = read_log(path, VEHICLE)
    assert log.rotor_kind == "command" and len(log) == len(t)
    np.testing.assert_allclose(log.gyro_rad_s, omega, rtol=1e-6, atol=1e-6)  # FRD back to FLU
    np.testing.assert_array_equal(log.rotor, u[::every][np.arange(len(t)) // every].astype(np.float32))
    np.testing.assert_allclose(log.time_s, np.round(t * 1e6) * 1e-6)
    s = il.identify(log, VEHICLE, estimators="rls", sim_vs_real=False).summary
    held = il.identify(FlightLog("held", log.time_s, omega, log.rotor), VEHICLE, estimators="rls",
                       sim_vs_real=False).summary
    np.testing.assert_allclose(s["estimators"]["rls"]["final_kg_m2"], held["estimators"]["rls"]["final_kg_m2"], rtol=1e-4)


def test_a_bad_ulog_is_one_line(tmp_path, flight):
    pytest.importorskip("pyulog")
    from quadadapt.logs.ulog import write_ulog

    t, omega, u = flight
    slow = tmp_path / "slow.ulg"
    write_ulog(slow, t[::40], omega[::40], t[::40], u[::40])  # ~25 Hz
    with pytest.raises(LogInputError, match="logged at .* Hz; the estimators need at least 100 Hz"):
        read_log(slow, VEHICLE)
    broken = tmp_path / "broken.ulg"
    broken.write_bytes(b"ULog\x01\x12\x35\x01" + b"\xff" * 40)
    with pytest.raises(LogInputError, match="LOG .*broken.ulg"):
        read_log(broken, VEHICLE)


# Found by a fuzz pass: logs that used to be read and "identified" (a 10 Hz table gave a negative
# Iy reported as identified; commands of 3.0 gave 1e-24 kg·m²; rates of 1e300 a LinAlgError
# traceback), and tables whose header misled the message. Each is one line naming LOG now.
def _clean(n: int = 400, rate_hz: float = 500.0):
    t = np.arange(n) / rate_hz
    w = np.stack([np.sin(3 * t), np.cos(2 * t), 0.5 * np.sin(t)], axis=1)
    u = np.full((n, 4), 0.5) + 0.05 * np.sin(5 * t)[:, None]
    return t, w, u


@pytest.mark.parametrize("change, kind, says", [
    (lambda t, w, u: (t * 50, w, u), "command", "logged at 10 Hz; the estimators need at least 100 Hz"),
    (lambda t, w, u: (t, w * 1e300, u), "command", "more than any gyro measures"),
    (lambda t, w, u: (t, np.rad2deg(w) * 40, u), "command", "rates go in rad/s"),
    (lambda t, w, u: (t, w, u * 6), "command", "outside 0..1 (normalised commands)"),
    (lambda t, w, u: (t, w, -u), "command", "outside 0..1"),
    (lambda t, w, u: (t, w, -u), "thrust", "is negative"),
])
def test_a_log_out_of_its_physical_range_is_refused(change, kind, says):
    t, w, u = change(*_clean())
    with pytest.raises(LogInputError, match=re.escape(says)):
        FlightLog("x.csv", t, w, u, kind)
    FlightLog("x.csv", *_clean(), kind)  # the clean one is read


def test_a_tables_header_is_read_as_a_spreadsheet_writes_it(tmp_path):
    """A UTF-8 byte-order mark before the header (Excel's CSV) is not part of the first column's
    name; a column named twice is said so, not "no rotor group"."""
    t, w, u = _clean()
    path = tmp_path / "log.csv"
    write_csv(path, t, w, u)
    text = path.read_text()
    (tmp_path / "bom.csv").write_text("\ufeff" + text, encoding="utf-8")
    assert len(read_log(tmp_path / "bom.csv", load_vehicle("crazyflie2"))) == len(t)
    lines = text.splitlines()
    header = lines[0].split(",")
    dup = [h if h != "u4" else "u1" for h in header]
    (tmp_path / "dup.csv").write_text("\n".join([",".join(dup), *lines[1:]]) + "\n")
    with pytest.raises(LogInputError, match="column 'u1' appears more than once"):
        read_log(tmp_path / "dup.csv", load_vehicle("crazyflie2"))
