"""``sweep`` and ``benchmark`` outputs: the one output rule of :mod:`quadadapt.results.outputs`
for ``--out``, folders written whole, the scoreboard before the figures, the suite's size bound,
and a closed output pipe for every command.

Every refused target is checked afterwards byte for byte, and "before anything flies" is checked
by making the flying functions fail the test if they are called.
"""

from __future__ import annotations

import base64
import errno
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import quadadapt.campaign.benchmark as benchmark_mod
import quadadapt.campaign.sweep as sweep_mod
from quadadapt.cli import EXIT_BROKEN_PIPE, main
from quadadapt.config.sweepfile import MAX_FLIGHTS
from quadadapt.results.outputs import KNOWN_ENTRIES, MARKER, folder_kind

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"

SWEEP = f"""
name: tiny
base: {SCENARIOS / 'identify.yaml'}
overrides:
  simulation: {{duration_s: 0.05, integrator: euler, timestep_s: 0.001}}
  logging: {{rate_hz: 100, rerun: false}}
grid:
  controller.alpha: [50.0, 80.0, 90.0]
chunk_size: 1
"""

SUITE = """
name: tinysuite
base:
  simulation: {integrator: euler, timestep_s: 0.001, control_rate_hz: 500, duration_s: 0.05}
  logging: {rate_hz: 100}
paths:
  hover: {trajectory: {type: hover, center_m: [0, 0, 1]}}
conditions:
  ideal: {rotors: {mode: ideal}}
seeds: {count: 2}
estimators:
  - {type: rls}
baseline: none
chunk_size: 1
"""


def _tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (hidden ones included) with its bytes, and every folder."""
    out: dict[str, bytes] = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = b"<dir>" if p.is_dir() and not p.is_symlink() else (b"<link>" + os.readlink(p).encode()
                                                                         if p.is_symlink() else p.read_bytes())
    return out


@pytest.fixture
def inputs(tmp_path_factory):
    """The sweep and suite files, in a folder of their own (not under any --out tried)."""
    folder = tmp_path_factory.mktemp("inputs")
    (folder / "tiny.yaml").write_text(SWEEP)
    (folder / "suite.yaml").write_text(SUITE)
    return folder


def _command(kind: str, inputs: Path, out: str | None, *extra: str) -> list[str]:
    if kind == "sweep":
        args = ["sweep", str(inputs / "tiny.yaml"), "--allow-failures"]
    else:
        args = ["benchmark", str(inputs / "suite.yaml")]
    return args + (["--out", out] if out is not None else []) + list(extra)


@pytest.fixture
def no_flying(monkeypatch):
    """Any flight flown fails the test: a refusal must come before anything flies."""
    def refuse(*args, **kwargs):
        raise AssertionError("a flight was flown before the output was checked")

    monkeypatch.setattr(sweep_mod, "run_chunk", refuse)
    monkeypatch.setattr(benchmark_mod, "fly_chunk", refuse)


def _one_line_refusal(code: int, captured, fragment: str = "") -> None:
    err = captured.err
    assert code == 2, err
    assert err.startswith("error: --out") and err.count("\n") == 1, err
    assert "Traceback" not in err and fragment in err, err
    assert captured.out == ""  # nothing announced, nothing flown


KINDS = ["sweep", "benchmark"]


# ---------------------------------------------------------------------------- refused targets
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("target", [".", ".."])
def test_the_working_folder_and_its_parent_are_refused(kind, target, inputs, tmp_path, monkeypatch, capsys, no_flying):
    work = tmp_path / "work"
    work.mkdir()
    (work / "notes.txt").write_text("mine")
    monkeypatch.chdir(work)
    before = _tree(tmp_path)
    _one_line_refusal(main(_command(kind, inputs, target)), capsys.readouterr(), "working folder")
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("kind", KINDS)
def test_a_folder_with_a_users_file_is_refused_and_left_alone(kind, inputs, tmp_path, capsys, no_flying):
    target = tmp_path / "results"
    (target / "flights").mkdir(parents=True)
    (target / "flights" / "mine.csv").write_text("1,2,3")  # inside a folder of the kind's own name
    (target / "thesis.tex").write_text("chapter 1")
    before = _tree(tmp_path)
    _one_line_refusal(main(_command(kind, inputs, str(target))), capsys.readouterr(), "did not write")
    assert _tree(tmp_path) == before  # no temporary sibling left either


@pytest.mark.parametrize("kind", KINDS)
def test_a_file_a_symlink_and_a_path_under_a_file_are_refused(kind, inputs, tmp_path, capsys, no_flying):
    a_file = tmp_path / "a-file"
    a_file.write_text("keep")
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    before = _tree(tmp_path)
    for target, fragment in [(a_file, "not a folder"), (tmp_path / "link", "symbolic link"),
                             (a_file / "sub", "is a file, not a folder")]:
        _one_line_refusal(main(_command(kind, inputs, str(target))), capsys.readouterr(), fragment)
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("kind", KINDS)
def test_a_folder_of_another_kind_is_refused(kind, inputs, tmp_path, capsys, no_flying):
    other = {"sweep": "benchmark", "benchmark": "sweep"}[kind]
    target = tmp_path / "other"
    target.mkdir()
    (target / MARKER).write_text(json.dumps({"kind": other}))
    (target / "flights").mkdir()  # an entry both kinds have
    before = _tree(tmp_path)
    _one_line_refusal(main(_command(kind, inputs, str(target))), capsys.readouterr(), f"quadadapt {other} folder")
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("kind", KINDS)
def test_the_default_out_follows_the_same_rule(kind, inputs, tmp_path, monkeypatch, capsys, no_flying):
    monkeypatch.chdir(tmp_path)
    default = tmp_path / "runs" / ("sweep-tiny" if kind == "sweep" else "benchmark-tinysuite")
    default.mkdir(parents=True)
    (default / "keep.txt").write_text("mine")
    before = _tree(tmp_path)
    _one_line_refusal(main(_command(kind, inputs, None)), capsys.readouterr(), "did not write")
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("kind", KINDS)
def test_a_read_only_file_system_is_one_line_before_flying(kind, inputs, tmp_path, monkeypatch, capsys, no_flying):
    """Root ignores chmod, so the file system's answer is simulated: every folder made under
    tmp_path fails with EROFS."""
    real_mkdir = Path.mkdir

    def read_only(self, *args, **kwargs):
        if str(self).startswith(str(tmp_path)):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))
        return real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", read_only)
    _one_line_refusal(main(_command(kind, inputs, str(tmp_path / "out"))), capsys.readouterr(), "Read-only file system")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", KINDS)
def test_a_full_disk_is_one_line_and_leaves_no_half_folder(kind, inputs, tmp_path):
    """RLIMIT_FSIZE makes every write beyond 4 kB fail as a full disk would (a flight's
    summary.json is larger): one line, exit 2, no folder and no temporary left."""
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a killed process

    work = tmp_path / "work"
    work.mkdir()
    done = subprocess.run([sys.executable, "-m", "quadadapt", *_command(kind, inputs, str(work / "out"))],
                          capture_output=True, text=True, timeout=120, preexec_fn=limit, cwd=work)
    assert done.returncode == 2, done.stderr
    err = [line for line in done.stderr.splitlines() if not line.startswith("note:")]
    assert len(err) == 1 and err[0].startswith("error: --out") and "could not write" in err[0], done.stderr
    assert "Traceback" not in done.stderr
    assert list(work.iterdir()) == []


@pytest.mark.parametrize("kind", KINDS)
def test_a_write_failing_midway_leaves_the_earlier_folder_as_it_was(kind, inputs, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    assert main(_command(kind, inputs, str(out))) == 0
    capsys.readouterr()
    before = _tree(tmp_path)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    if kind == "sweep":
        monkeypatch.setattr(sweep_mod, "_write_flight", full)
    else:
        monkeypatch.setattr(benchmark_mod, "markdown", full)
    code = main(_command(kind, inputs, str(out)))
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "No space left on device" in err, err
    assert _tree(tmp_path) == before


def test_a_full_logs_number_outside_the_sweep_is_refused_before_flying(inputs, tmp_path, capsys, no_flying):
    code = main(["sweep", str(inputs / "tiny.yaml"), "--out", str(tmp_path / "out"), "--full-logs", "1,7"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: --full-logs: no flight 7"), err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", KINDS)
def test_a_users_folder_made_at_the_target_meanwhile_is_kept_and_so_are_the_flights(kind, inputs, tmp_path, monkeypatch,
                                                                                    capsys):
    """The target is checked again before the new folder is renamed onto it: a folder of the
    user's made there during the campaign stops it; the new folder is kept beside it, named."""
    out = tmp_path / "out"
    module, name = (sweep_mod, "run_chunk") if kind == "sweep" else (benchmark_mod, "fly_chunk")
    real = getattr(module, name)

    def user_meanwhile(*args, **kwargs):
        out.mkdir(exist_ok=True)
        (out / "notes.txt").write_text("written during the campaign")
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, user_meanwhile)
    code = main(_command(kind, inputs, str(out)))
    err = "\n".join(line for line in capsys.readouterr().err.splitlines() if not line.startswith("note:"))
    assert code == 2 and err.count("\n") == 0 and err.startswith("error: --out") and "kept as" in err, err
    assert _tree(out) == {"notes.txt": b"written during the campaign"}
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("out.new-")]
    assert len(kept) == 1 and folder_kind(kept[0]) == kind and str(kept[0]) in err
    assert (kept[0] / "flights").is_dir() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# ---------------------------------------------------------------------------- accepted targets
def _sweep_file(inputs: Path, values: list[float]) -> Path:
    path = inputs / f"sweep-{len(values)}.yaml"
    path.write_text(SWEEP.replace("[50.0, 80.0, 90.0]", str(values)))
    return path


def test_a_sweep_rerun_replaces_the_earlier_folder_whole(inputs, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(_sweep_file(inputs, [50.0, 80.0, 90.0])), "--out", str(out), "--allow-failures",
                 "--full-logs", "2"]) == 0
    assert sorted(p.name for p in (out / "flights").iterdir()) == ["00000", "00001", "00002"]
    assert folder_kind(out) == "sweep"
    assert all(folder_kind(p) == "run" for p in (out / "flights").iterdir())
    assert (out / "flights" / "00002" / "flight.npz").is_file()  # the full log, marked by run_scenario
    assert json.loads((out / "sweep.json").read_text())["status"] == "complete"
    assert main(["sweep", str(_sweep_file(inputs, [60.0])), "--out", str(out), "--allow-failures"]) == 0
    assert sorted(p.name for p in (out / "flights").iterdir()) == ["00000"]  # no stale flights of the larger sweep
    assert len((out / "results.csv").read_text().splitlines()) == 2
    assert json.loads((out / "flights" / "00000" / "summary.json").read_text())["scenario"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary or old folder left


def test_a_benchmark_rerun_replaces_the_earlier_folder_whole(inputs, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["benchmark", str(inputs / "suite.yaml"), "--out", str(out)]) == 0
    assert sorted(p.name for p in (out / "flights").iterdir()) == ["hover-ideal-s0", "hover-ideal-s1"]
    assert folder_kind(out) == "benchmark" and all(folder_kind(p) == "run" for p in (out / "flights").iterdir())
    (inputs / "one.yaml").write_text(SUITE.replace("seeds: {count: 2}", "seeds: {count: 1, first: 7}"))
    assert main(["benchmark", str(inputs / "one.yaml"), "--out", str(out)]) == 0
    assert sorted(p.name for p in (out / "flights").iterdir()) == ["hover-ideal-s7"]
    assert json.loads((out / "scoreboard.json").read_text())["seeds"] == [7]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("kind", KINDS)
def test_an_old_folder_without_the_marker_is_recognised_by_its_entries(kind, inputs, tmp_path, capsys):
    """An older version's marker (no file list) is recognised by the folder's entries; a folder
    with no marker at all is not ours, whatever its entries are called."""
    out = tmp_path / "old"
    assert main(_command(kind, inputs, str(out))) == 0
    (out / MARKER).write_text('{"kind": "%s"}\n' % kind)  # as an older version wrote it
    for flight in (out / "flights").iterdir():
        (flight / MARKER).write_text('{"kind": "run"}\n')
    assert main(_command(kind, inputs, str(out))) == 0
    assert folder_kind(out) == kind
    (out / MARKER).unlink()
    assert main(_command(kind, inputs, str(out))) == 2 and (out / "flights").is_dir()


@pytest.mark.parametrize("kind", KINDS)
def test_an_interrupted_campaign_keeps_its_flights_clearly_marked(kind, inputs, tmp_path, monkeypatch, capsys):
    """The second chunk is interrupted (Ctrl-C): the first chunk's flights are kept, the folder
    says interrupted, and the command exits 130."""
    module, name = (sweep_mod, "run_chunk") if kind == "sweep" else (benchmark_mod, "fly_chunk")
    real = getattr(module, name)
    calls = []

    def interrupted_second(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, interrupted_second)
    out = tmp_path / "out"
    code = main(_command(kind, inputs, str(out)))
    err = capsys.readouterr().err
    assert code == 130 and "interrupted (SIGINT)" in err and str(out) in err, err
    assert folder_kind(out) == kind and len(list((out / "flights").iterdir())) == 1
    info = json.loads((out / ("sweep.json" if kind == "sweep" else "scoreboard.json")).read_text())
    assert info["status"] == "interrupted"
    if kind == "sweep":
        assert info["interrupted"] == "SIGINT" and info["flights_done"] == 1
        assert len((out / "results.csv").read_text().splitlines()) == 2
    else:
        assert info["run"]["interrupted"] == "SIGINT" and info["flights_done"] == 1 and "cases" not in info
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# ---------------------------------------------------------------------------- scoreboard and figures
def test_the_scoreboard_is_written_before_the_figures(inputs, tmp_path, monkeypatch, capsys):
    seen = tmp_path / "seen.json"  # a file: the figures may be drawn in a forked worker process
    real = benchmark_mod.figures

    def record(suite, results, board, folder):
        seen.write_text(json.dumps({n: (folder.parent / n).is_file() for n in ("scoreboard.json", "scoreboard.md", "scoreboard.csv")}))
        return real(suite, results, board, folder)

    monkeypatch.setattr(benchmark_mod, "figures", record)
    assert main(["benchmark", str(inputs / "suite.yaml"), "--out", str(tmp_path / "out")]) == 0
    assert json.loads(seen.read_text()) == {"scoreboard.json": True, "scoreboard.md": True, "scoreboard.csv": True}
    assert (tmp_path / "out" / "figures" / "heatmap.png").is_file()


@pytest.mark.parametrize("in_worker", [True, False])
def test_the_figures_are_the_same_drawn_in_a_worker_or_here(inputs, tmp_path, monkeypatch, capsys, in_worker):
    """The figure worker (forked where it helps) draws the same PNG bytes as this process, hands
    them to the report, and a worker that dies is one note with the scores kept."""
    monkeypatch.setattr(benchmark_mod, "_worker_helps", lambda client: in_worker)
    assert main(["benchmark", str(inputs / "suite.yaml"), "--out", str(tmp_path / "out")]) == 0
    files = {n: (tmp_path / "out" / "figures" / n).read_bytes() for n in ("errors.png", "heatmap.png")}
    report = (tmp_path / "out" / "report.html").read_text()
    assert all(base64.b64encode(b).decode("ascii") in report for b in files.values())
    if in_worker:
        monkeypatch.setattr(benchmark_mod, "_worker_helps", lambda client: False)
        assert main(["benchmark", str(inputs / "suite.yaml"), "--out", str(tmp_path / "here")]) == 0
        assert files == {n: (tmp_path / "here" / "figures" / n).read_bytes() for n in files}

        monkeypatch.setattr(benchmark_mod, "_worker_helps", lambda client: True)
        monkeypatch.setattr(benchmark_mod, "figures", lambda *a: os._exit(3))  # the worker dies mid-drawing
        capsys.readouterr()
        assert main(["benchmark", str(inputs / "suite.yaml"), "--out", str(tmp_path / "died")]) == 0
        notes = [line for line in capsys.readouterr().err.splitlines() if "figures" in line]
        assert len(notes) == 1 and "figure worker stopped (exit status 3)" in notes[0], notes
        assert json.loads((tmp_path / "died" / "scoreboard.json").read_text())["status"] == "complete"


def test_a_ctrl_c_while_the_worker_draws_stops_it_and_keeps_the_scores(inputs, tmp_path, monkeypatch, capsys):
    """SIGINT while the campaign waits for its figure worker: the worker is stopped (none is left
    running), the scoreboard and report are kept, one note, exit 130."""
    import multiprocessing
    import threading

    monkeypatch.setattr(benchmark_mod, "_worker_helps", lambda client: True)
    monkeypatch.setattr(benchmark_mod, "figures", lambda *a: time.sleep(60))  # a worker that would draw for a minute
    real = benchmark_mod.FigureWorker.result

    def result(self):
        threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT)).start()  # while waiting for the worker
        return real(self)

    monkeypatch.setattr(benchmark_mod.FigureWorker, "result", result)
    started = time.perf_counter()
    code = main(["benchmark", str(inputs / "suite.yaml"), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 130 and time.perf_counter() - started < 30, err
    assert [line for line in err.splitlines() if "figures" in line] == [
        f"note: figures interrupted; the scores are complete; the scores are in {tmp_path / 'out' / 'scoreboard.json'}, .md and .csv"], err
    assert multiprocessing.active_children() == []
    assert json.loads((tmp_path / "out" / "scoreboard.json").read_text())["status"] == "complete"
    assert (tmp_path / "out" / "report.html").is_file() and "Traceback" not in err


def test_without_matplotlib_the_scores_are_kept_with_one_line_saying_what_to_install(inputs, tmp_path, monkeypatch, capsys):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib: ImportError
    out = tmp_path / "out"
    code = main(["benchmark", str(inputs / "suite.yaml"), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0  # the exit status is the benchmark's, not the figures'
    notes = [line for line in captured.err.splitlines() if "figures" in line]
    assert len(notes) == 1 and "pip install 'quadadapt[figures]'" in notes[0] and "matplotlib" in notes[0], captured.err
    assert "Traceback" not in captured.err
    board = json.loads((out / "scoreboard.json").read_text())
    assert board["status"] == "complete" and "hover/ideal" in board["cases"]
    assert (out / "scoreboard.md").read_text() and (out / "scoreboard.csv").read_text()
    assert not (out / "figures").exists() or not list((out / "figures").iterdir())


def test_a_figure_that_fails_to_draw_keeps_the_scoreboard(inputs, tmp_path, monkeypatch, capsys):
    def broken(suite, results, board, folder):
        raise RuntimeError("the renderer broke\nwith a second line")

    monkeypatch.setattr(benchmark_mod, "figures", broken)
    out = tmp_path / "out"
    assert main(["benchmark", str(inputs / "suite.yaml"), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    notes = [line for line in err.splitlines() if "figures" in line]
    assert len(notes) == 1 and "RuntimeError: the renderer broke" in notes[0] and "second line" not in err, err
    assert json.loads((out / "scoreboard.json").read_text())["status"] == "complete"
    assert folder_kind(out) == "benchmark"


# ---------------------------------------------------------------------------- the suite's size
@pytest.mark.parametrize("quick", [False, True])
def test_a_suite_too_large_is_refused_before_expanding(inputs, tmp_path, capsys, no_flying, quick):
    """50 paths x 50 conditions x 10,000 seeds x 2 (baseline) = 50 M flights: one line naming the
    seeds field and the limit, at once (expanding it would take hours)."""
    paths = "\n".join(f"  p{i}: {{trajectory: {{type: hover}}}}" for i in range(50))
    conditions = "\n".join(f"  c{i}: {{rotors: {{mode: ideal}}}}" for i in range(50))
    suite = inputs / "huge.yaml"
    suite.write_text(f"name: huge\npaths:\n{paths}\nconditions:\n{conditions}\nseeds: {{count: 10000}}\n"
                     "quick: {seeds: 10000}\n")
    started = time.perf_counter()
    code = main(["benchmark", str(suite), "--out", str(tmp_path / "out")] + (["--quick"] if quick else []))
    err = capsys.readouterr().err
    assert time.perf_counter() - started < 10
    assert code == 2 and err.count("\n") == 1, err
    assert ("quick.seeds" if quick else "seeds.count") in err and f"{MAX_FLIGHTS:,}" in err and "50,000,000" in err, err
    assert not (tmp_path / "out").exists()


def test_a_suite_at_the_limit_is_counted_not_refused():
    suite = benchmark_mod.parse_suite({"paths": {f"p{i}": {} for i in range(10)}, "conditions": {"c": {}},
                                       "seeds": {"count": MAX_FLIGHTS // 20}})
    assert benchmark_mod.flight_count(suite) == MAX_FLIGHTS
    benchmark_mod.check_size(suite)  # exactly at the bound: allowed
    over = benchmark_mod.parse_suite({"paths": {f"p{i}": {} for i in range(10)}, "conditions": {"c": {}},
                                      "seeds": {"count": MAX_FLIGHTS // 20 + 1}})
    with pytest.raises(ValueError, match="seeds.count"):
        benchmark_mod.check_size(over)


def test_too_many_estimators_are_refused_in_one_line(inputs, tmp_path, capsys, no_flying):
    suite = inputs / "many.yaml"
    suite.write_text(SUITE.replace("  - {type: rls}", "\n".join(f"  - {{type: rls, name: r{i}}}" for i in range(40))))
    code = main(["benchmark", str(suite), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "estimators: at most 32" in err, err


# ---------------------------------------------------------------------------- a closed pipe
def _buffered() -> dict[str, str]:
    """The environment with stdout block-buffered, as a user's shell has it (PYTHONUNBUFFERED
    would make every print fail at once and hide the failure at the final flush)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}


def test_schema_into_a_reader_that_stops_after_one_line():
    """``quadadapt schema | head -1``: the schema (84 kB) overflows the pipe, the reader goes away;
    no traceback, no "Exception ignored" at exit, exit status 141 (128 + SIGPIPE)."""
    proc = subprocess.Popen([sys.executable, "-m", "quadadapt", "schema"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=_buffered())
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == EXIT_BROKEN_PIPE, err
    assert first.strip() == b"{"
    assert err == "", err


def test_validate_into_a_pipe_closed_before_it_writes():
    """The pipe is closed before the command writes anything: the failure comes at the final
    flush (the interpreter's, before the fix), still quiet."""
    proc = subprocess.Popen([sys.executable, "-m", "quadadapt", "validate", str(SCENARIOS / "hover.yaml"),
                             str(SCENARIOS / "identify.yaml")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=_buffered())
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == EXIT_BROKEN_PIPE, err
    assert "Traceback" not in err and "Exception ignored" not in err, err


def test_an_open_pipe_changes_nothing():
    done = subprocess.run([sys.executable, "-m", "quadadapt", "schema", "--sweep"], capture_output=True, timeout=60)
    assert done.returncode == 0 and json.loads(done.stdout) and done.stderr == b""


# ---------------------------------------------------------------------------- generated targets
_ENTRIES = sorted(KNOWN_ENTRIES["sweep"] | KNOWN_ENTRIES["benchmark"]) + ["notes.txt", "thesis.tex", ".hidden", "data",
                                                                           "summary.json"]


@st.composite
def _targets(draw):
    form = draw(st.sampled_from(["missing", "nested-missing", "empty", "folder", "file", "under-a-file"]))
    names = draw(st.lists(st.sampled_from(_ENTRIES), max_size=4, unique=True)) if form == "folder" else []
    marker = draw(st.sampled_from([None, "sweep", "benchmark", "run", "figures", "garbage"])) if form == "folder" else None
    dirs = draw(st.lists(st.booleans(), min_size=len(names), max_size=len(names)))
    return form, names, marker, dirs


@settings(max_examples=24, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(KINDS), target=_targets(), data=st.binary(min_size=0, max_size=32))
def test_any_out_is_refused_intact_or_accepted_because_empty_or_ours(inputs, tmp_path_factory, capsys, kind, target, data):
    """Over generated targets: refused in one line with every file byte for byte as it was, or
    accepted (and then the folder is the command's, marked) because it is new, empty or ours."""
    form, names, marker, dirs = target
    root = tmp_path_factory.mktemp("gen")
    out = {"missing": root / "out", "nested-missing": root / "a" / "b" / "out", "under-a-file": root / "f" / "out"}.get(form, root / "out")
    if form == "file":
        out.write_bytes(data)
    if form == "under-a-file":
        (root / "f").write_bytes(data)
    if form in ("empty", "folder"):
        out.mkdir()
    for name, is_dir in zip(names, dirs):
        if is_dir:
            (out / name).mkdir()
            (out / name / "inner.bin").write_bytes(data)
        else:
            (out / name).write_bytes(data)
    if marker is not None:
        (out / MARKER).write_text(json.dumps({"kind": marker}) if marker != "garbage" else "not json")
    before = _tree(root)
    capsys.readouterr()
    code = main(_command(kind, inputs, str(out)))
    captured = capsys.readouterr()
    # Ours: no marker of another kind, and every entry one the command writes, as it writes it
    # (a flights/ or figures/ holding a stray file is not ours, marker or no marker).
    # Without a marker (or with one that cannot be read) a folder is never ours; an older
    # version's marker (no file list, as generated here) goes by the names.
    ours = marker == kind and all(
        n in KNOWN_ENTRIES[kind] and n not in ("flights", "figures") and not is_dir for n, is_dir in zip(names, dirs))
    empty = not names and marker is None
    expect_accepted = form in ("missing", "nested-missing", "empty") or (form == "folder" and (ours or empty))
    if expect_accepted:
        assert code == 0, captured.err
        assert folder_kind(out) == kind and (out / "flights").is_dir()
        assert not [p for p in out.parent.iterdir() if p.name.startswith(".out.")]
    else:
        _one_line_refusal(code, captured)
        assert _tree(root) == before


# ---------------------------------------------------------------------------- the flights' files
def test_a_campaigns_scenario_yaml_is_dump_scenarios_text_for_every_flight():
    """The campaigns write each flight's scenario.yaml from sections dumped once and shared
    (sweep.ScenarioYaml): the text is dump_scenario's (the reference, PyYAML's own emitter on the
    whole scenario), for every flight of the quick standard suite and every shipped scenario, and
    the sharing is real (far fewer pieces dumped than sections written)."""
    from quadadapt.config import dump_scenario, load_scenario, parse_scenario, to_plain

    suite = benchmark_mod.load_suite(None, quick=True)
    scenarios = [parse_scenario(f["raw"], source=f["name"]) for f in suite.flights]
    scenarios += [load_scenario(p) for p in sorted(SCENARIOS.glob("*.yaml"))]
    writer = sweep_mod.ScenarioYaml()
    for s in scenarios:
        assert writer.text(s) == dump_scenario(s), s.name
    sections = sum(len(to_plain(s)) for s in scenarios)
    assert len(writer._pieces) < 0.2 * sections
