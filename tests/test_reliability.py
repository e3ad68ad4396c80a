"""Nothing crashes, nothing is lost: short and diverged flights keep their summary, run folders
are atomic, signals end a run cleanly, output problems are one line before flying."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadadapt.cli import main

REPO = Path(__file__).resolve().parent.parent


def _strict(path: Path) -> dict:
    def refuse(token):
        raise ValueError(f"non-strict JSON token {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


def _write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _cli(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quadadapt", *args], capture_output=True, text=True, timeout=120,
                          cwd=kwargs.pop("cwd", REPO), **kwargs)


@pytest.mark.parametrize("case,text", [
    ("one_period", "simulation: {duration_s: 0.001}\nlogging: {rate_hz: 100, rerun: false}\n"),
    ("log_once", "simulation: {duration_s: 0.5}\nlogging: {rate_hz: 1, rerun: false}\n"),
    ("diverges_at_once", "controller: {kp: 1.0e+5, kd: 1.0e+4}\nsimulation: {max_position_error_m: 1.0e-6}\n"
                         "initial_state: {position_m: [0.1, 0, 1]}\nlogging: {rerun: true}\n"),
])
def test_a_flight_with_fewer_than_two_samples_keeps_its_summary(tmp_path, capsys, case, text):
    out = tmp_path / "run"
    code = main(["run", str(_write(tmp_path, f"name: {case}\n" + text)), "--out", str(out)])
    summary = _strict(out / "summary.json")
    assert code in (0, 1)
    assert summary["offline_unavailable_reason"] or summary["status"] in ("ok", "expectations-failed")
    if case == "diverges_at_once":
        assert summary["status"] == "diverged" and summary["diverged_at_s"] is not None
        assert code == 1
    assert (out / "flight.npz").is_file()


def test_summary_is_strict_json_with_reasons_for_nulls(tmp_path):
    out = tmp_path / "run"
    path = _write(tmp_path, "name: still\nsimulation: {duration_s: 0.3}\nlogging: {rerun: false}\n")
    main(["run", str(path), "--out", str(out)])
    summary = _strict(out / "summary.json")
    assert summary["undefined"], "a hover from rest has undefined excitation numbers"
    for dotted, reason in summary["undefined"].items():
        assert reason and "(" in reason, dotted


def test_rerun_into_an_existing_folder_replaces_it_whole(tmp_path):
    out = tmp_path / "run"
    main(["run", str(_write(tmp_path, "name: first\nsimulation: {duration_s: 0.2}\nlogging: {rerun: false}\n")), "--out", str(out)])
    # A file quadadapt derived from the first run (an export) goes with it: the folder is
    # replaced whole. (A user's own file would stop the rerun instead: tests/test_outputs.py.)
    assert main(["export", str(out)]) == 0 and (out / "flight.csv").is_file()
    main(["run", str(_write(tmp_path, "name: second\nsimulation: {duration_s: 0.2}\nlogging: {rerun: false}\n", "b.yaml")),
          "--out", str(out)])
    assert _strict(out / "summary.json")["scenario"] == "second"
    assert not (out / "flight.csv").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_failed_rerun_leaves_the_earlier_run_untouched(tmp_path):
    out = tmp_path / "run"
    main(["run", str(_write(tmp_path, "name: first\nsimulation: {duration_s: 0.2}\nlogging: {rerun: false}\n")), "--out", str(out)])
    before = (out / "summary.json").read_text()
    bad = _write(tmp_path, "name: second\ncontroller: {alpah: 3}\n", "bad.yaml")
    assert main(["run", str(bad), "--out", str(out)]) == 2
    assert (out / "summary.json").read_text() == before


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_ends_a_flight_cleanly_and_marks_it_interrupted(tmp_path, sig, code):
    out = tmp_path / "run"
    path = _write(tmp_path, "name: long\nsimulation: {duration_s: 300}\nlogging: {rerun: false}\n")
    proc = subprocess.Popen([sys.executable, "-m", "quadadapt", "run", str(path), "--out", str(out)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not any(p.name.startswith(".run.partial") for p in tmp_path.iterdir()):
        time.sleep(0.05)
    time.sleep(3.0)  # well inside the flight (300 s of flight take ~10 s; 1 s was not always past the first step on a loaded machine)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted" in lines[0], stderr
    summary = _strict(out / "summary.json")
    assert summary["status"] == "interrupted" and 0 < summary["sim_time_s"] < 300
    assert summary["expectations_passed"] is False


@pytest.mark.parametrize("kind", ["compiled", "python", "batch"])
@pytest.mark.parametrize("lost", ["SIGINT", "SIGTERM"])
def test_a_signal_python_dropped_still_stops_the_flight(kind, lost):
    """A handler's exception raised inside a __del__ or a ctypes callback (numba loading its
    cache) is dropped by Python ("Exception ignored ..."): measured, 2 of 60 early Ctrl-Cs, and
    the flight ran to its end with exit 0. The handlers note the signal first; a flight's loop
    that is still running after one raises it again (here: noted, never raised)."""
    from quadadapt.config import parse_scenario
    from quadadapt.errors import Interrupted
    from quadadapt.estimators import guard
    from quadadapt.sim.batch import BatchFlight
    from quadadapt.sim.flight import Flight

    sc = parse_scenario({"name": "lost", "simulation": {"duration_s": 5}, "logging": {"rerun": False}})
    flight = BatchFlight([sc, sc]) if kind == "batch" else Flight(sc, path=kind)
    guard.note_signal(KeyboardInterrupt() if lost == "SIGINT" else Interrupted("SIGTERM", 143))
    if kind == "batch":  # a batch passes the signal on to its campaign, which keeps the flights flown
        with pytest.raises(KeyboardInterrupt if lost == "SIGINT" else Interrupted):
            flight.run()
    else:
        result = flight.run()
        assert result.interrupted == lost and result.sim_time_s < 5
    later = Flight(sc)  # a flight made after the signal does not inherit it
    assert later.run().interrupted is None


def test_a_ctrl_c_inside_a_destructor_is_deferred_not_raised():
    """Where Python would drop the handler's exception (a __del__, llvmlite's callbacks) the
    handler only notes the signal; everywhere else it raises at once."""
    import gc

    from quadadapt.estimators import guard

    seen = []

    class Dying:
        def __del__(self):
            seen.append(guard.dropped_here(sys._getframe()))

    Dying()
    gc.collect()
    assert seen == [True] and guard.dropped_here(sys._getframe()) is False
    before = guard.signal_count()

    class Interrupting:
        def __del__(self):
            guard._on_sigint(signal.SIGINT, sys._getframe())  # returns: noted, not raised

    Interrupting()
    gc.collect()
    assert guard.signal_count() == before + 1
    with pytest.raises(KeyboardInterrupt):
        guard.raise_lost_signal(before)
    with pytest.raises(KeyboardInterrupt):
        guard._on_sigint(signal.SIGINT, sys._getframe())


def test_out_that_is_a_file_is_refused_before_flying(tmp_path):
    target = tmp_path / "taken"
    target.write_text("not a folder")
    done = _cli(["run", "identify", "--out", str(target)])
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "not a folder" in done.stderr
    assert "flying" not in done.stdout or "simulated" not in done.stdout


def test_a_name_too_long_is_refused_before_flying(tmp_path):
    done = _cli(["run", "identify", "--out", str(tmp_path / ("x" * 250))])
    assert done.returncode == 2 and "too long" in done.stderr and "Traceback" not in done.stderr


def test_a_full_disk_is_one_line_and_leaves_no_half_folder(tmp_path):
    """RLIMIT_FSIZE makes every write beyond 4 kB fail as a full disk would."""
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a killed process

    path = _write(tmp_path, "name: big\nsimulation: {duration_s: 3}\nlogging: {rate_hz: 1000, rerun: false}\n")
    done = subprocess.run([sys.executable, "-m", "quadadapt", "run", str(path), "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=120, preexec_fn=limit, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert "could not write" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"] or not (tmp_path / "run").exists()
    assert not any(p.name.startswith(".run") for p in tmp_path.iterdir())


def test_no_mujoco_log_file_in_the_working_directory(tmp_path):
    path = _write(tmp_path, "name: diverge\ncontroller: {kp: 1.0e+4, kd: 1.0e+3}\ninitial_state: {position_m: [1, 0, 1]}\n"
                            "simulation: {max_position_error_m: 1000, max_body_rate_rad_s: 1.0e+9, max_tilt_deg: 180, "
                            "duration_s: 2}\nlogging: {rerun: false}\n")
    _cli(["run", str(path), "--out", str(tmp_path / "run")], cwd=tmp_path)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_compare_and_figures_report_each_unreadable_folder_and_go_on(tmp_path, shipped_runs, capsys):
    _, _, good = shipped_runs("hover")
    bad = {}
    for name, content in {"empty_object": "{}", "null": "null", "not_json": "{nope", "binary": b"\xff\xfe\x00\x01",
                          "missing_keys": '{"status": "ok"}', "utf16": '{"a": 1}'.encode("utf-16")}.items():
        folder = tmp_path / name
        folder.mkdir()
        (folder / "summary.json").write_bytes(content if isinstance(content, bytes) else content.encode())
        bad[name] = folder
    truncated = tmp_path / "truncated"
    truncated.mkdir()
    (truncated / "summary.json").write_text((good / "summary.json").read_text())
    (truncated / "flight.npz").write_bytes((good / "flight.npz").read_bytes()[:500])
    missing = tmp_path / "no_folder"
    args = [str(good), *map(str, bad.values()), str(missing)]
    code = main(["compare", *args])
    out, err = capsys.readouterr()
    assert code == 2
    assert str(good) in out
    assert len(err.strip().splitlines()) == len(bad) + 1 and "Traceback" not in err
    code = main(["figures", str(truncated), *map(str, bad.values()), str(good)])
    out, err = capsys.readouterr()
    assert code == 2 and "fig1" in out
    assert len(err.strip().splitlines()) == len(bad) + 1


def test_dask_unreachable_scheduler_is_one_line_in_seconds(tmp_path):
    start = time.time()
    done = _cli(["sweep", "sweeps/small.yaml", "--scheduler", "127.0.0.1:1", "--out", str(tmp_path / "sw")])
    assert done.returncode == 2 and "no Dask scheduler answered" in done.stderr and "Traceback" not in done.stderr
    assert time.time() - start < 30
    for bad in (["--workers", "0"], ["--scheduler", ""]):
        done = _cli(["sweep", "sweeps/small.yaml", *bad, "--out", str(tmp_path / "sw")])
        assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr


# ---------------------------------------------------------------------------- flying fuzz
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

FLOWN = ("ok", "expectations-failed", "diverged")
REFUSED = "refused with one line"


def _fly_mutated(data, tmp_path_factory, capsys) -> str:
    """Mutated shipped scenarios, flown for a moment: a run folder with a strict summary (exit
    0 or 1), or one line on stderr with exit 2; never a traceback. Returns the outcome: the
    summary's status, or REFUSED."""
    import yaml
    from test_schema import _mutate

    name = data.draw(st.sampled_from(["identify", "hover", "paper-transient", "excitation", "identify-realistic", "payload-drop"]))
    doc = yaml.safe_load((REPO / "scenarios" / f"{name}.yaml").read_text())
    doc = _mutate(doc, data, data.draw(st.integers(1, 3)))
    if isinstance(doc, dict) and isinstance(doc.get("simulation"), dict):
        doc["simulation"]["duration_s"] = 0.05  # flown for a moment, whatever else the mutation did
    folder = tmp_path_factory.mktemp("fuzz")
    path = folder / "s.yaml"
    path.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    code = main(["run", str(path), "--out", str(folder / "run")])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith(("warning:", "note:"))]
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("error: "), err[:2000]
        return REFUSED
    assert code in (0, 1), (code, err[:2000])
    summary = _strict(folder / "run" / "summary.json")
    assert summary["status"] in FLOWN
    return summary["status"]


FLY = dict(deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))


def _flying_fuzz(examples: int, tmp_path_factory, capsys) -> dict[str, int]:
    """Run the flying fuzz for ``examples`` mutations; the count of each outcome."""
    outcomes: dict[str, int] = {}

    @settings(max_examples=examples, **FLY)
    @given(data=st.data())
    def one(data):
        outcome = _fly_mutated(data, tmp_path_factory, capsys)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1

    one()
    return outcomes


def _assert_both_sides_exercised(outcomes: dict[str, int], examples: int) -> None:
    """The fuzz is not degenerate: it ran its examples, some mutations were refused in one line
    and some flew (a fuzz whose mutations all fail to parse would test no flight)."""
    assert set(outcomes) <= {REFUSED, *FLOWN}, outcomes
    assert sum(outcomes.values()) >= examples // 2, outcomes
    assert outcomes.get(REFUSED, 0) > 0, outcomes
    assert sum(outcomes.get(k, 0) for k in FLOWN) > 0, outcomes


def test_fuzz_a_mutated_scenario_flies_or_is_one_line_exit_2(tmp_path_factory, capsys):
    _assert_both_sides_exercised(_flying_fuzz(60, tmp_path_factory, capsys), 60)


@pytest.mark.slow
def test_fuzz_many_mutated_scenarios_fly_or_are_one_line_exit_2(tmp_path_factory, capsys):
    _assert_both_sides_exercised(_flying_fuzz(600, tmp_path_factory, capsys), 600)


def test_a_signal_numba_turned_into_a_type_error_is_the_signal():
    """numba converts a KeyboardInterrupt raised while it unboxes a kernel's arguments into a
    TypeError ("can't unbox ..."): with a signal noted since the flight was made it is that
    signal (a sweep stopped by Ctrl-C printed a numba traceback with exit 1, 1 in 8 tries)."""
    from quadadapt.errors import Interrupted
    from quadadapt.estimators import guard

    since = guard.signal_count()
    err = TypeError("can't unbox a <class 'numba.typed.typedlist.List'> as a <NULL>")
    assert guard.signal_behind(err, since) is None  # no signal: a real error
    guard.note_signal(Interrupted("SIGTERM", 143))
    assert isinstance(guard.signal_behind(err, since), Interrupted)
    assert guard.signal_behind(ValueError("x"), since) is None
