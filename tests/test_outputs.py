"""Nothing of the user's is touched: a run replaces only a folder it recognises as its own.

Every target is tried the way a user would give it (``.``, ``..``, a folder holding a user's
file, a file, an empty folder, a run folder, an old run folder without the marker), and after
each refusal every file that was there is checked, byte for byte.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from quadadapt.cli import main
from quadadapt.errors import OutputError
from quadadapt.results.outputs import MARKER, atomic_path, check_file_target, check_folder_target, folder_kind

SHORT = "name: short\nsimulation: {duration_s: 0.01}\nlogging: {rate_hz: 100, rerun: false}\n"


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _fly(tmp_path: Path, out: str, capsys) -> tuple[int, str]:
    scenario = tmp_path / "s.yaml"
    if not scenario.exists():
        scenario.write_text(SHORT)
    code = main(["run", str(scenario), "--out", out])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("target", [".", ".."])
def test_the_working_folder_and_its_parent_are_refused(tmp_path, monkeypatch, capsys, target):
    work = tmp_path / "work"
    work.mkdir()
    (work / "notes.txt").write_text("mine")
    monkeypatch.chdir(work)
    before = _tree(tmp_path)
    code, err = _fly(work, target, capsys)
    assert code == 2
    assert err.startswith("error: --out") and len(err.strip().splitlines()) == 1
    assert "working folder" in err
    after = _tree(tmp_path)
    assert {k: v for k, v in after.items() if not k.endswith("s.yaml")} == before


def test_a_folder_with_a_users_file_is_refused_and_left_alone(tmp_path, capsys):
    target = tmp_path / "results"
    (target / "sub").mkdir(parents=True)
    (target / "thesis.tex").write_text("chapter 1")
    (target / "sub" / "data.csv").write_text("1,2,3")
    before = _tree(target)
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and "did not write" in err and len(err.strip().splitlines()) == 1
    assert _tree(target) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".results")]  # no temporary left behind


def test_a_file_is_refused(tmp_path, capsys):
    target = tmp_path / "a-file"
    target.write_text("keep")
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and "not a folder" in err
    assert target.read_text() == "keep"


def test_a_run_folder_and_an_empty_folder_are_replaced(tmp_path, capsys):
    target = tmp_path / "run"
    target.mkdir()
    code, _ = _fly(tmp_path, str(target), capsys)
    assert code == 0 and (target / "summary.json").is_file()
    assert folder_kind(target) == "run"
    first = (target / "summary.json").read_text()
    code, _ = _fly(tmp_path, str(target), capsys)  # a run quadadapt wrote, untouched: replaced whole
    assert code == 0 and folder_kind(target) == "run"
    (target / "summary.json").write_text("{}")  # a file of ours the user edited is the user's now
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and "'summary.json' is not a file it wrote, or was changed since" in err
    assert (target / "summary.json").read_text() == "{}" and first


def test_a_folder_without_a_marker_is_never_ours_and_an_old_marker_goes_by_names(tmp_path, capsys):
    """Names alone do not make a folder ours: a folder of the user's holding only files named like
    a run's (their own flight.csv) is refused, byte for byte (found by a fuzz pass: it was
    replaced). A marker written before manifests existed (no file list) is recognised by its
    entries' names, as before."""
    target = tmp_path / "old-run"
    assert _fly(tmp_path, str(target), capsys)[0] == 0
    (target / MARKER).unlink()
    before = _tree(target)
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and "quadadapt did not write" in err and _tree(target) == before
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "flight.csv").write_text("my real flight log")
    assert _fly(tmp_path, str(mine), capsys)[0] == 2 and (mine / "flight.csv").read_text() == "my real flight log"
    (target / MARKER).write_text('{"kind": "run", "writer": "quadadapt 0.0.9"}\n')  # an older version's marker
    assert _fly(tmp_path, str(target), capsys)[0] == 0 and folder_kind(target) == "run"
    (target / MARKER).write_text('{"kind": "run"}\n')
    (target / "my-notes.md").write_text("mine")  # a user's file in an old run folder: no longer ours alone
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and (target / "my-notes.md").read_text() == "mine"
    (target / "my-notes.md").unlink()
    (target / MARKER).write_text('{"kind": "run"}\n')
    time.sleep(0.05)  # past the file system's timestamp tick (a few ms)
    with open(target / "summary.json", "a") as f:  # edited after the old marker was written: the user's
        f.write("\n")
    edited = (target / "summary.json").read_text()
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and (target / "summary.json").read_text() == edited


def test_an_unfinished_write_stops_a_replace_and_is_kept(tmp_path, capsys):
    """A hidden .NAME.partial-N entry inside a run folder may be a killed write of ours or a
    file of the user's of that shape: either way the rerun is refused and it is kept (it used to
    be deleted with the folder)."""
    target = tmp_path / "run"
    assert _fly(tmp_path, str(target), capsys)[0] == 0
    (target / ".notes.partial-123").write_text("my notes")
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and ".notes.partial-123" in err and (target / ".notes.partial-123").read_text() == "my notes"


def test_a_default_export_never_overwrites_a_file_that_is_not_ours(tmp_path, capsys):
    """export RUN writes RUN/flight.csv: over its own earlier export, yes; over a hand-corrected
    one or a user's own file of that name, no (one line, exit 2, the file kept)."""
    target = tmp_path / "run"
    (tmp_path / "s.yaml").write_text(SHORT.replace("duration_s: 0.01", "duration_s: 0.05"))
    assert _fly(tmp_path, str(target), capsys)[0] == 0
    assert main(["export", str(target)]) == 0 and main(["export", str(target)]) == 0
    with open(target / "flight.csv", "a") as f:
        f.write("hand corrected\n")
    before = (target / "flight.csv").read_text()
    capsys.readouterr()
    assert main(["export", str(target)]) == 2
    assert "is not the file quadadapt wrote there" in capsys.readouterr().err
    assert (target / "flight.csv").read_text() == before
    assert main(["export", str(target), "--out", str(tmp_path / "elsewhere.csv")]) == 0  # an explicit --out: as asked


def test_a_folder_of_another_kind_is_refused(tmp_path):
    target = tmp_path / "sweep-out"
    target.mkdir()
    (target / "results.csv").write_text("a,b\n")
    (target / MARKER).write_text('{"kind": "sweep"}\n')  # written last, as quadadapt writes it
    with pytest.raises(OutputError, match="quadadapt sweep folder, not a run folder"):
        check_folder_target(target, "run")
    assert check_folder_target(target, "sweep") == target.resolve()


def test_a_symbolic_link_is_refused(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    with pytest.raises(OutputError, match="symbolic link"):
        check_folder_target(tmp_path / "link", "run")


def test_file_targets_need_their_suffix_and_are_written_whole(tmp_path):
    with pytest.raises(OutputError, match="ending in .csv"):
        check_file_target(tmp_path / "scenario.yaml", [".csv"])
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(OutputError, match="is a folder"):
        check_file_target(tmp_path / "d.csv", [".csv"])
    out = tmp_path / "x.csv"
    out.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(out) as tmp:
            tmp.write_text("half")
            raise RuntimeError("writer failed")
    assert out.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["d.csv", "x.csv"]
    with atomic_path(out) as tmp:
        tmp.write_text("new")
    assert out.read_text() == "new"


_OWN = ("summary.json", "flight.npz", "scenario.yaml", "model.xml")
_NAMES = st.sampled_from([*_OWN, "figures", "notes.txt", "thesis.tex", "results.csv", "data", ".hidden"])


@settings(max_examples=80, deadline=None)
@given(names=st.lists(_NAMES, max_size=5, unique=True), marker_kind=st.sampled_from([None, "run", "sweep", "garbage"]),
       own_figure=st.booleans())
def test_any_folder_is_either_recognised_or_left_byte_for_byte(tmp_path_factory, names, marker_kind, own_figure):
    """The rule, over generated folders: accepted exactly when the folder holds nothing but a
    run's own entries (a marker of another kind refuses it); a marker does not make a user's
    file ours. Whatever is refused is left exactly as it was."""
    root = tmp_path_factory.mktemp("target")
    for name in names:
        if name in ("figures", "data"):
            (root / name).mkdir()
            inner = "fig1_body_rates.png" if name == "figures" and own_figure else "inner.bin"
            (root / name / inner).write_bytes(os.urandom(8))
        else:
            (root / name).write_bytes(os.urandom(16))
    if marker_kind is not None:
        (root / MARKER).write_text('{"kind": "%s"}' % marker_kind if marker_kind != "garbage" else "not json")
    before = _tree(root)
    try:
        check_folder_target(root, "run")
        accepted = True
    except OutputError as exc:
        accepted = False
        assert "\n" not in str(exc)
    ours = all(n in _OWN or (n == "figures" and own_figure) for n in names)
    # a folder without a marker is never ours (only an empty one is taken); a marker without a
    # file list (an older version's) goes by the names
    assert accepted == ((not names and marker_kind is None) or (ours and marker_kind == "run"))
    assert _tree(root) == before


def test_a_users_file_in_a_marked_run_folder_keeps_it_from_being_replaced(tmp_path, capsys):
    target = tmp_path / "run"
    assert _fly(tmp_path, str(target), capsys)[0] == 0
    (target / "analysis.ipynb").write_text("{}")
    (target / "figures").mkdir()
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and "also holds files quadadapt did not write" in err
    assert (target / "analysis.ipynb").read_text() == "{}"
    (target / "analysis.ipynb").unlink()
    (target / "figures" / "mine.txt").write_text("x")  # deeper down counts too
    assert _fly(tmp_path, str(target), capsys)[0] == 2 and (target / "figures" / "mine.txt").exists()


def test_a_path_under_a_file_is_refused_in_plain_words(tmp_path, capsys):
    (tmp_path / "a.txt").write_text("keep")
    code, err = _fly(tmp_path, str(tmp_path / "a.txt" / "x" / "y"), capsys)
    assert code == 2 and "is a file, not a folder" in err and (tmp_path / "a.txt").read_text() == "keep"


def test_baseline_folders_are_checked_before_the_main_flight(tmp_path, capsys):
    """--baselines writes OUT-fixed-nominal and OUT-fixed-true: a user's folder of that name
    stops the command before anything flies (it used to be found after the main flight)."""
    (tmp_path / "r-fixed-true").mkdir()
    (tmp_path / "r-fixed-true" / "notes.txt").write_text("mine")
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SHORT)
    code = main(["run", str(scenario), "--out", str(tmp_path / "r"), "--baselines"])
    captured = capsys.readouterr()
    assert code == 2 and "r-fixed-true" in captured.err and "flying" not in captured.out
    assert not (tmp_path / "r").exists() and (tmp_path / "r-fixed-true" / "notes.txt").read_text() == "mine"


def test_a_users_picture_in_a_runs_figures_folder_stops_a_rerun(tmp_path, capsys):
    target = tmp_path / "run"
    (tmp_path / "s.yaml").write_text(SHORT.replace("duration_s: 0.01", "duration_s: 0.05"))  # figures need 2 samples
    assert _fly(tmp_path, str(target), capsys)[0] == 0
    assert main(["figures", str(target)]) == 0
    capsys.readouterr()
    assert _fly(tmp_path, str(target), capsys)[0] == 0  # figures quadadapt drew: replaced with the run
    assert main(["figures", str(target)]) == 0
    (target / "figures" / "photo.png").write_bytes(b"mine")
    code, err = _fly(tmp_path, str(target), capsys)
    assert code == 2 and (target / "figures" / "photo.png").read_bytes() == b"mine"


def test_a_users_file_named_like_ours_stops_a_rerun(tmp_path, capsys):
    """Names are not ownership: the marker lists every file quadadapt wrote (size and time), so a
    user's figure named like ours, a hidden note that looks like a temporary, or an edited export
    keeps the folder (and the files) as they were; an export quadadapt wrote itself does not."""
    target = tmp_path / "run"
    (tmp_path / "s.yaml").write_text(SHORT.replace("duration_s: 0.01", "duration_s: 0.05"))
    assert _fly(tmp_path, str(target), capsys)[0] == 0
    assert main(["export", str(target)]) == 0  # flight.csv, recorded in the run's manifest
    capsys.readouterr()
    assert _fly(tmp_path, str(target), capsys)[0] == 0  # ours alone: replaced
    for name, content in (("figures/fig_my_annotated.png", b"mine"), (".notes.partial-draft", b"notes"),
                          ("flight.csv", b"my edited table")):
        path = target / name
        path.parent.mkdir(exist_ok=True)
        before = _tree(target)
        path.write_bytes(content)
        code, err = _fly(tmp_path, str(target), capsys)
        assert code == 2 and "did not write" in err and "\n" not in err.strip(), name
        assert path.read_bytes() == content and set(_tree(target)) == set(before) | {name}
        path.unlink()


def test_an_interrupted_rerun_goes_beside_the_earlier_run(tmp_path):
    """A rerun stopped by Ctrl-C keeps both: the earlier complete run where it was, the partial
    one beside it as NAME.interrupted-PID (said in the one line); into a new folder it goes
    where asked."""
    import signal
    import subprocess
    import sys
    import time

    scenario = tmp_path / "s.yaml"
    scenario.write_text(SHORT)
    target = tmp_path / "run"
    assert main(["run", str(scenario), "--out", str(target)]) == 0
    before = _tree(target)
    long = tmp_path / "long.yaml"
    long.write_text(SHORT.replace("duration_s: 0.01", "duration_s: 600"))
    for out in (target, tmp_path / "fresh"):
        proc = subprocess.Popen([sys.executable, "-m", "quadadapt", "run", str(long), "--out", str(out)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for line in proc.stdout:  # flying: the flight has started
            if line.startswith("flying"):
                break
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, err
        beside = sorted(tmp_path.glob(f"{out.name}.interrupted-*"))
        if out == target:
            assert _tree(target) == before  # the earlier run, byte for byte
            assert len(beside) == 1 and folder_kind(beside[0]) == "run" and str(beside[0]) in err
            assert '"status": "interrupted"' in (beside[0] / "summary.json").read_text()
        else:
            assert beside == [] and '"status": "interrupted"' in (out / "summary.json").read_text()


def test_a_users_run_folder_copied_into_a_campaigns_flights_stops_its_replace(tmp_path, capsys):
    """A marked, untouched run folder inside flights/ is the campaign's only if the campaign's own
    list names it (found by a fuzz pass: a user's run copied into a sweep's flights/ was deleted
    by the next sweep into that folder)."""
    import shutil

    from quadadapt.results.outputs import _only_own

    run = tmp_path / "run"
    assert _fly(tmp_path, str(run), capsys)[0] == 0
    sweep = tmp_path / "sw"
    assert main(["sweep", "sweeps/small.yaml", "--out", str(sweep)]) in (0, 1)
    capsys.readouterr()
    assert _only_own(sweep, "sweep")
    shutil.copytree(run, sweep / "flights" / "my-good-run")
    assert not _only_own(sweep, "sweep")
    with pytest.raises(OutputError, match="my-good-run"):
        check_folder_target(sweep, "sweep")


def test_a_staging_name_already_there_is_left_alone(tmp_path, capsys):
    """The hidden sibling a run is written in gets a free name: a folder already called
    .NAME.partial-PID (an earlier process's, or the user's) is not removed (it was rmtree'd)."""
    import os

    target = tmp_path / "r"
    other = tmp_path / f".r.partial-{os.getpid()}"
    other.mkdir()
    (other / "data").write_text("precious")
    assert _fly(tmp_path, str(target), capsys)[0] == 0
    assert (other / "data").read_text() == "precious" and folder_kind(target) == "run"


def test_an_interrupted_redraw_leaves_the_earlier_figures_whole(tmp_path, capsys, monkeypatch):
    """figures/ is drawn into a hidden sibling and put in place whole: a redraw stopped half way
    leaves the earlier draw as it was (it left a mix of two draws), and the run's list names its
    figures/ folder so that a rerun still replaces the run."""
    import matplotlib.figure

    target = tmp_path / "run"
    (tmp_path / "s.yaml").write_text(SHORT.replace("duration_s: 0.01", "duration_s: 0.05"))
    assert _fly(tmp_path, str(target), capsys)[0] == 0
    assert main(["figures", str(target)]) == 0
    before = _tree(target / "figures")
    calls = []
    real = matplotlib.figure.Figure.savefig

    def stop_on_second(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", stop_on_second)
    assert main(["figures", str(target), "--format", "svg"]) == 130
    assert _tree(target / "figures") == before
    assert not [p for p in target.iterdir() if ".partial-" in p.name]
    monkeypatch.undo()
    capsys.readouterr()
    assert _fly(tmp_path, str(target), capsys)[0] == 0  # ours alone, figures/ included: replaced


def test_a_campaigns_long_file_list_is_read_whole(tmp_path):
    """A sweep's marker lists every flight folder (2,100 for the standard benchmark, ~60 kB): its
    kind is read from the whole file (it was cut at 4 kB, which read as no marker)."""
    import json

    from quadadapt.results.outputs import folder_kind

    root = tmp_path
    files = {f"flights/{i:05d}/": ["folder"] for i in range(2100)}
    (root / MARKER).write_text(json.dumps({"kind": "sweep", "writer": "quadadapt", "files": files}))
    assert folder_kind(root) == "sweep"
