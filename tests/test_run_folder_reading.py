"""Every command that reads a run folder reads it defensively and writes its outputs safely.

One real short run folder is flown once; each test copies it and breaks it the way a disk, an
interrupted copy or a fuzzer would (an empty or truncated summary, a summary of the wrong shape,
a truncated or pickled log, a log of the wrong columns or lengths, a garbage model, a missing
file, a folder that is a file). Each command that reads the broken file must answer with ONE
line naming the folder and the file, exit 2, and no traceback; several folders go on with the
others. A log that declares more than the bound is refused before anything is allocated.
"""

from __future__ import annotations

import io
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
import zipfile
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from quadadapt.cli import main
from quadadapt.results import run_folder
from quadadapt.results.outputs import MARKER, folder_kind
from quadadapt.results.run_folder import MAX_LOG_VALUES, RunFolderError, load_log, load_model, load_summary, run_scenario
from quadadapt.config import parse_scenario

REPO = Path(__file__).resolve().parent.parent
SUMMARY, LOG, MODEL, SCENARIO, RECORDING = "summary.json", "flight.npz", "model.xml", "scenario.yaml", "recording.rrd"

# Which files each command reads (and so must report when broken).
READS = {
    "compare": {SUMMARY},
    "figures": {SUMMARY, LOG},
    "view": {SUMMARY, LOG, RECORDING},
    "replay": {LOG, MODEL},
    "video": {LOG, MODEL},
    "export": {LOG},
}
COMMANDS = tuple(READS)


def _argv(command: str, folder: Path, work: Path) -> list[str]:
    """The command line of ``command`` on one run folder, writing nothing outside ``work``."""
    return {
        "compare": ["compare", str(folder)],
        "figures": ["figures", str(folder), "--dpi", "10"],
        "view": ["view", str(folder), "--save", str(work / "view.rrd")],
        "replay": ["replay", str(folder)],
        "video": ["video", str(folder), "--out", str(work / "v.mp4"), "--frames", "1", "--width", "16", "--height", "16"],
        "export": ["export", str(folder), "--out", str(work / "f.csv")],
    }[command]


class _NoRenderer:
    """Stands in for mujoco.Renderer: a readable folder reaches the renderer and is told, in one
    line, that there is none; a broken one must be reported before it gets there."""

    def __init__(self, *args, **kwargs):
        raise RuntimeError("no OpenGL in this test")


@pytest.fixture(autouse=True)
def _headless(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(mujoco, "Renderer", _NoRenderer)


def _good_outcome(command: str, err: str) -> bool:
    """What a readable folder gives: exit 0, or for replay/video the one line saying that there
    is no display or renderer here (after the folder was read)."""
    if command == "replay":
        return "no display" in err
    if command == "video":
        return "OpenGL" in err
    return False


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    """A 0.3 s circle, logged at 100 Hz with its recording: every file a run folder has."""
    scenario = parse_scenario({"name": "base", "trajectory": {"type": "circle", "radius_m": 0.6, "period_s": 2.0},
                               "simulation": {"duration_s": 0.3, "timestep_s": 0.0005},
                               "logging": {"rate_hz": 100, "rerun": True}})
    folder = tmp_path_factory.mktemp("base") / "run"
    run_scenario(scenario, folder)
    assert {SUMMARY, LOG, MODEL, SCENARIO, RECORDING} <= {p.name for p in folder.iterdir()}
    return folder


def _copy(base: Path, root: Path, name: str = "run") -> Path:
    folder = root / name
    shutil.copytree(base, folder)
    return folder


def _log_of(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / LOG) as data:
        return {k: data[k] for k in data.files}


def _save_npz(folder: Path, columns: dict[str, np.ndarray], allow_pickle: bool = False) -> None:
    buf = io.BytesIO()
    if allow_pickle:
        np.savez(buf, **columns)
    else:
        np.savez_compressed(buf, **columns)
    (folder / LOG).write_bytes(buf.getvalue())


def _npy(shape: tuple[int, ...], descr: str = "<f8", data: bytes = b"") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue() + data


def crafted_npz(path: Path, values: int, honest_size: bool = True) -> int:
    """A flight.npz of a few hundred bytes whose one column ``t_s`` declares ``values`` float64s.
    With ``honest_size`` its zip entry also claims the bytes the header declares (as a zip of
    compressed zeros would), so only the declared shape gives it away. Returns the file size."""
    header = _npy((values,))
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("t_s.npy", header + b"\0" * 64)
    raw = bytearray(path.read_bytes())
    if honest_size:
        declared = len(header) + 8 * values
        assert declared < 2**32
        central = raw.rindex(b"PK\x01\x02")
        raw[central + 24:central + 28] = declared.to_bytes(4, "little")  # the central directory's uncompressed size
        path.write_bytes(bytes(raw))
    return len(raw)


# --------------------------------------------------------------------------- corruptions

def _summary_edit(edit):
    def corrupt(folder: Path) -> None:
        data = json.loads((folder / SUMMARY).read_text())
        (folder / SUMMARY).write_text(json.dumps(edit(data)))
    return corrupt


def _log_edit(edit, allow_pickle: bool = False):
    def corrupt(folder: Path) -> None:
        _save_npz(folder, edit(_log_of(folder)), allow_pickle)
    return corrupt


def _truncate(name: str, fraction: float):
    def corrupt(folder: Path) -> None:
        data = (folder / name).read_bytes()
        (folder / name).write_bytes(data[: int(len(data) * fraction)])
    return corrupt


def _replace(name: str, content: bytes):
    def corrupt(folder: Path) -> None:
        (folder / name).write_bytes(content)
    return corrupt


def _delete(name: str):
    def corrupt(folder: Path) -> None:
        (folder / name).unlink()
    return corrupt


def _a_folder(name: str):
    def corrupt(folder: Path) -> None:
        (folder / name).unlink()
        (folder / name).mkdir()
    return corrupt


def _folder_is_a_file(folder: Path) -> None:
    shutil.rmtree(folder)
    folder.write_text("not a folder")


def _huge_log(folder: Path) -> None:
    crafted_npz(folder / LOG, 3 * 2**27)  # 3 GiB declared in a file of a few hundred bytes


def _without(*keys):
    return lambda log: {k: v for k, v in log.items() if k not in keys}


def _with(key, value_of):
    return lambda log: {**log, key: value_of(log)}


# name -> (file it breaks, corruption)
CORRUPTIONS = {
    "summary_empty": (SUMMARY, _replace(SUMMARY, b"")),
    "summary_truncated": (SUMMARY, _truncate(SUMMARY, 0.5)),
    "summary_binary": (SUMMARY, _replace(SUMMARY, b"\xff\xfe\x00garbage")),
    "summary_a_list": (SUMMARY, _replace(SUMMARY, b"[1, 2, 3]")),
    "summary_missing_keys": (SUMMARY, _replace(SUMMARY, b'{"status": "ok"}')),
    "summary_wrong_types": (SUMMARY, _summary_edit(lambda s: {**s, "inertia_true_kg_m2": "heavy", "scenario": 3})),
    "summary_short_vector": (SUMMARY, _summary_edit(lambda s: {**s, "inertia_true_kg_m2": [0.1, 0.2], "w1_true": [1, 2]})),
    "summary_missing": (SUMMARY, _delete(SUMMARY)),
    "summary_a_folder": (SUMMARY, _a_folder(SUMMARY)),
    "log_empty": (LOG, _replace(LOG, b"")),
    "log_truncated": (LOG, _truncate(LOG, 0.6)),
    "log_garbage": (LOG, _replace(LOG, os.urandom(3000))),
    "log_pickled": (LOG, _log_edit(_with("pos_m", lambda log: np.array([object()] * len(log["t_s"]), dtype=object)), True)),
    "log_strings": (LOG, _log_edit(_with("quat_wxyz", lambda log: np.array(["a"] * len(log["t_s"]))))),
    "log_no_time": (LOG, _log_edit(lambda log: {("time" if k == "t_s" else k): v for k, v in log.items()})),
    "log_no_pose": (LOG, _log_edit(_without("pos_m", "quat_wxyz"))),
    "log_uneven_lengths": (LOG, _log_edit(_with("pos_m", lambda log: log["pos_m"][:-3]))),
    "log_wrong_width": (LOG, _log_edit(_with("quat_wxyz", lambda log: log["quat_wxyz"][:, :2]))),
    "log_time_backwards": (LOG, _log_edit(_with("t_s", lambda log: log["t_s"][::-1].copy()))),
    "log_huge_declared": (LOG, _huge_log),
    "log_missing": (LOG, _delete(LOG)),
    "model_garbage": (MODEL, _replace(MODEL, b"\x00\x01garbage that is not XML")),
    "model_not_mujoco": (MODEL, _replace(MODEL, b"<robot name='r'><link name='a'/></robot>")),
    "model_bad_mjcf": (MODEL, _replace(MODEL, b"<mujoco><worldbody><geom type='nonsense'/></worldbody></mujoco>")),
    "model_no_vehicle": (MODEL, _replace(MODEL, b"<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")),
    "model_reads_files": (MODEL, _replace(MODEL, b"<mujoco><include file='/etc/passwd'/></mujoco>")),
    "model_truncated": (MODEL, _truncate(MODEL, 0.5)),
    "model_missing": (MODEL, _delete(MODEL)),
    "recording_garbage": (RECORDING, _replace(RECORDING, b"not a recording")),
    "folder_is_a_file": (None, _folder_is_a_file),
}
# Not errors: view shows a folder without a log by its summary (a sweep flight); export writes
# whatever columns a log has.
FINE = {("view", "log_missing"), ("export", "log_no_pose")}
CASES = [(c, k) for c in COMMANDS for k, (name, _) in CORRUPTIONS.items()
         if (name is None or name in READS[c]) and (c, k) not in FINE]


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("command,corruption", CASES, ids=[f"{c}-{k}" for c, k in CASES])
def test_a_broken_run_folder_is_one_line_naming_folder_and_file(base_run, tmp_path, capsys, command, corruption):
    name, corrupt = CORRUPTIONS[corruption]
    folder = _copy(base_run, tmp_path)
    corrupt(folder)
    code, _, err = _run(_argv(command, folder, tmp_path), capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error: ") and str(folder) in lines[0], err
    if name is not None:
        assert name in lines[0], err
    assert not _good_outcome(command, err), f"{command} reached the renderer or display with a broken {name}: {err}"
    assert not (tmp_path / "v.mp4").exists() and not (tmp_path / "f.csv").exists() and not (tmp_path / "view.rrd").exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_a_good_run_folder_still_works(base_run, tmp_path, capsys, command):
    folder = _copy(base_run, tmp_path)
    code, out, err = _run(_argv(command, folder, tmp_path), capsys)
    if command in ("replay", "video"):
        assert code == 2 and len(err.strip().splitlines()) == 1 and _good_outcome(command, err), err
    else:
        assert code == 0 and err == "", err


@pytest.mark.parametrize("command", ["compare", "figures", "view"])
def test_several_folders_go_on_past_the_unreadable_ones(base_run, tmp_path, capsys, command):
    good = _copy(base_run, tmp_path, "good")
    broken = []
    for key in ("summary_truncated", "summary_a_list", "log_pickled", "folder_is_a_file"):
        folder = _copy(base_run, tmp_path, key)
        CORRUPTIONS[key][1](folder)
        broken.append(folder)
    argv = _argv(command, good, tmp_path)
    argv[2:2] = [str(f) for f in broken]
    code, out, err = _run(argv, capsys)
    lines = err.strip().splitlines()
    readers = [f for f, key in zip(broken, ("summary", "summary", "log", "folder"))
               if key != "log" or LOG in READS[command]]
    assert code == 2 and len(lines) == len(readers) and "Traceback" not in err, err
    for folder in readers:
        assert sum(str(folder) in line for line in lines) == 1, (folder, err)
    assert "good" in out  # the readable one is shown


# --------------------------------------------------------------------------- memory

def test_a_log_declaring_more_than_the_bound_is_refused_before_allocating(tmp_path):
    """A few hundred bytes declaring 3 GiB: refused from the header in milliseconds, with the
    traced allocations (numpy reports to tracemalloc) a few MB at most."""
    folder = tmp_path / "run"
    folder.mkdir()
    size = crafted_npz(folder / LOG, 3 * 2**27)
    assert size < 1000
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(RunFolderError, match="more than 268435456 values"):
            load_log(folder)
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert elapsed < 1.0 and peak < 8 * 2**20
    # Within the bound the zip entry's size must match the declared shape: a liar is refused too.
    crafted_npz(folder / LOG, 10**7, honest_size=False)
    with pytest.raises(RunFolderError, match="declares shape"):
        load_log(folder)


def test_the_log_bound_is_the_stated_one_and_holds_a_long_flight():
    """2^28 values (2 GiB as float64): above a 10-minute flight logged at 1 kHz with 100 columns."""
    assert MAX_LOG_VALUES == 2**28 and run_folder.MAX_LOG_BYTES == 2 * 2**30
    assert 600 * 1000 * 100 < MAX_LOG_VALUES


@pytest.mark.parametrize("command", ["figures", "view", "video", "export"])
def test_no_command_allocates_what_a_crafted_log_declares(base_run, tmp_path, capsys, command):
    folder = _copy(base_run, tmp_path)
    crafted_npz(folder / LOG, 3 * 2**27)
    tracemalloc.start()
    try:
        code, _, err = _run(_argv(command, folder, tmp_path), capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert code == 2 and LOG in err and len(err.strip().splitlines()) == 1
    assert peak < 200 * 2**20  # what the command imports and draws, not the 3 GiB declared


def _under_address_space_limit(code: str, limit: int = 2**30) -> subprocess.CompletedProcess:
    def limited():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, preexec_fn=limited,
                          env=env, cwd=REPO)


def test_under_one_gib_of_address_space_a_crafted_log_is_one_line(base_run, tmp_path):
    """The oracle can fail: under the same limit numpy's own np.load of the file runs out of
    memory; quadadapt export refuses it in one line."""
    folder = _copy(base_run, tmp_path)
    crafted_npz(folder / LOG, 3 * 2**27)
    plain = _under_address_space_limit(f"import numpy as np; np.load({str(folder / LOG)!r})['t_s']")
    assert plain.returncode != 0 and "MemoryError" in plain.stderr  # the limit bites
    done = _under_address_space_limit("import sys; from quadadapt.cli import main; "
                                      f"sys.exit(main(['export', {str(folder)!r}, '--out', {str(tmp_path / 'f.csv')!r}]))")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.count("\n") == 1 and LOG in done.stderr


# --------------------------------------------------------------------------- arguments

@pytest.mark.parametrize("argv,option", [
    (["figures", "RUN", "--dpi", "0"], "--dpi"),
    (["figures", "RUN", "--dpi", "-5"], "--dpi"),
    (["figures", "RUN", "--dpi", "100000"], "--dpi"),
    (["figures", "RUN", "--format", "png,jpg"], "--format"),
    (["video", "RUN", "--fps", "1e9"], "--fps"),
    (["video", "RUN", "--fps", "0"], "--fps"),
    (["video", "RUN", "--fps", "nan"], "--fps"),
    (["video", "RUN", "--speed", "inf"], "--speed"),
    (["video", "RUN", "--speed", "-1"], "--speed"),
    (["video", "RUN", "--width", "0"], "--width"),
    (["video", "RUN", "--width", "100000"], "--width"),
    (["video", "RUN", "--height", "2.5"], "--height"),
    (["video", "RUN", "--frames", "0"], "--frames"),
    (["video", "RUN", "--frames", "10000000"], "--frames"),
    (["replay", "RUN", "--speed", "0"], "--speed"),
    (["view", "RUN", "--port", "70000"], "--port"),
    (["view", "RUN", "--web-port", "0"], "--web-port"),
])
def test_out_of_range_arguments_are_one_line(capsys, argv, option):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"argument {option}" in err and "Traceback" not in err


def test_the_bounds_in_the_help_are_the_ones_enforced(capsys):
    from quadadapt.results import figures, replay

    for command, option, low, high in [("figures", "--dpi", figures.MIN_DPI, figures.MAX_DPI),
                                       ("video", "--fps", replay.MIN_FPS, replay.MAX_FPS),
                                       ("video", "--width", replay.MIN_SIZE_PX, replay.MAX_SIZE_PX),
                                       ("video", "--speed", replay.MIN_SPEED, replay.MAX_SPEED)]:
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert f"{low:g} to {high:g}" in text, (command, option)
        main_ok = [command, "RUN", option, f"{high:g}"]
        from quadadapt.cli import build_parser

        assert getattr(build_parser().parse_args(main_ok), option.strip("-").replace("-", "_")) == high
        with pytest.raises(SystemExit):
            build_parser().parse_args([command, "RUN", option, f"{high * 1.5:g}"])
    capsys.readouterr()


def test_a_video_beyond_the_pixel_bound_is_refused_before_rendering(base_run, tmp_path, capsys):
    """0.29 s of flight at 240 fps and 1/1000 speed is 70,000 frames: at 4096x4096 that is
    10^12 pixels, over the bound; refused in one line before any renderer is made."""
    from quadadapt.results.replay import MAX_VIDEO_PIXELS

    code, _, err = _run(["video", str(base_run), "--out", str(tmp_path / "v.mp4"), "--fps", "240", "--speed", "0.001",
                         "--width", "4096", "--height", "4096"], capsys)
    assert code == 2 and "more than a video may hold" in err and "OpenGL" not in err and err.count("\n") == 1
    assert 70000 * 4096 * 4096 > MAX_VIDEO_PIXELS


# --------------------------------------------------------------------------- a diverged flight

DIVERGES = {"name": "diverges", "controller": {"kp": 1.0e+4, "kd": 1.0e+3}, "initial_state": {"position_m": [0.1, 0, 1]},
            "simulation": {"duration_s": 0.6, "max_position_error_m": 0.5}, "logging": {"rate_hz": 100, "rerun": False}}


def test_figures_of_a_flight_that_diverged_mid_flight(tmp_path, capsys):
    """The regression: a flight cut short has no offline fit (nulls in its summary), and
    figures was a TypeError. Its figures are drawn for what was flown, each title saying so."""
    pytest.importorskip("matplotlib")
    folder = tmp_path / "run"
    run_scenario(parse_scenario(DIVERGES), folder)
    summary = json.loads((folder / SUMMARY).read_text())
    assert summary["status"] == "diverged" and 0.05 < summary["diverged_at_s"] < 0.6
    assert summary["offline_inertia_kg_m2"] == [None, None, None]
    code, out, err = _run(["figures", str(folder), "--dpi", "20"], capsys)
    assert code == 0 and err == "", err
    manifest = json.loads((folder / "figures" / "figures.json").read_text())
    assert len(manifest["figures"]) == 9 and manifest["status"] == "diverged"
    for name, entry in manifest["figures"].items():
        assert (folder / "figures" / entry["file"]).stat().st_size > 1000, name
        assert entry["text_outside_canvas"] == [], name
    with np.load(folder / LOG) as log:
        t_end = float(log["t_s"][-1])
    assert manifest["figures"]["fig3_position"]["axes"][0]["xlim"][1] == pytest.approx(t_end)
    from quadadapt.results.figures import build_figures

    figs = build_figures(folder)
    assert all("diverged at t = " in fig.get_suptitle() for fig in figs.values())
    labels = [line.get_label() for ax in figs["fig9_inertia"].axes for line in ax.get_lines()]
    assert not any("offline" in label for label in labels)  # no offline fit, no offline line
    import matplotlib.pyplot as plt

    plt.close("all")


def test_figures_of_a_log_with_non_finite_values(base_run, tmp_path, capsys):
    """A flight ended by a NaN estimate logs NaN in its last row, a damaged one may hold values
    near float64's end: drawn, with finite ranges from the rest (matplotlib's own ranges
    overflow there: a ValueError or LinAlgError before)."""
    pytest.importorskip("matplotlib")
    folder = _copy(base_run, tmp_path)
    log = _log_of(folder)
    for key in ("w2_hat_kg_m2", "pos_m", "w1_hat"):
        log[key] = log[key].copy()
        log[key][-1] = np.nan
    log["pos_d_m"] = log["pos_d_m"].copy()
    log["pos_d_m"][-1] = np.inf
    log["pos_m"][:5] = 1e300
    log["e_rad_s"] = np.full_like(log["e_rad_s"], -1e305)
    _save_npz(folder, log)
    _summary_edit(lambda s: {**s, "w1_true": [1e308, -1e308, 0.0]})(folder)
    code, _, err = _run(["figures", str(folder), "--dpi", "10"], capsys)
    assert code == 0 and err == "", err
    manifest = json.loads((folder / "figures" / "figures.json").read_text())
    for entry in manifest["figures"].values():
        for ax in entry["axes"]:
            assert all(np.isfinite(ax["ylim"])) and all(np.isfinite(ax["xlim"]))


# --------------------------------------------------------------------------- writing

def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_a_users_own_figures_folder_is_refused_and_left_alone(base_run, tmp_path, capsys):
    folder = _copy(base_run, tmp_path)
    (folder / "figures").mkdir()
    (folder / "figures" / "my_plot.png").write_bytes(b"mine")
    (folder / "figures" / "notes.txt").write_text("my notes")
    before = _tree(folder / "figures")
    code, _, err = _run(["figures", str(folder), "--dpi", "10"], capsys)
    assert code == 2 and err.count("\n") == 1 and "did not write" in err and "figures" in err
    assert _tree(folder / "figures") == before


def test_figures_replace_their_own_folder_and_mark_it(base_run, tmp_path, capsys):
    folder = _copy(base_run, tmp_path)
    old = folder / "figures"
    old.mkdir()
    (old / "fig3_position.png").write_bytes(b"an old figure")
    (old / "figures.json").write_text("{}")
    code, _, err = _run(["figures", str(folder), "--dpi", "10"], capsys)  # no marker: the user's folder
    assert code == 2 and (old / "fig3_position.png").read_bytes() == b"an old figure"
    (old / MARKER).write_text('{"kind": "figures"}\n')  # written by an older version (no file list)
    code, _, err = _run(["figures", str(folder), "--dpi", "10"], capsys)
    assert code == 0 and err == ""
    assert folder_kind(old) == "figures" and (old / MARKER).is_file()
    assert (old / "fig3_position.png").read_bytes()[:4] == b"\x89PNG"
    assert not [p for p in old.iterdir() if ".partial-" in p.name]
    code, _, err = _run(["figures", str(folder), "--dpi", "10", "--format", "svg"], capsys)
    assert code == 0 and (old / "fig3_position.svg").is_file()


@pytest.mark.parametrize("command,flag,suffix", [("export", "--out", ".csv"), ("video", "--out", ".mp4"), ("view", "--save", ".rrd")])
def test_file_targets_follow_the_output_rule(base_run, tmp_path, capsys, command, flag, suffix):
    folder = _copy(base_run, tmp_path)
    argv = _argv(command, folder, tmp_path)
    i = argv.index(flag) + 1
    (tmp_path / "a_folder").mkdir()
    (tmp_path / "a_file").write_text("mine")
    targets = {"a folder": tmp_path / "a_folder", "wrong suffix": tmp_path / "out.txt",
               "folder with the suffix": tmp_path / f"dir{suffix}", "under a file": tmp_path / "a_file" / f"x{suffix}"}
    (tmp_path / f"dir{suffix}").mkdir()
    before = _tree(tmp_path)
    for why, target in targets.items():
        argv[i] = str(target)
        code, _, err = _run(argv, capsys)
        assert code == 2 and err.count("\n") == 1 and err.startswith(f"error: {flag} "), (why, err)
    assert _tree(tmp_path) == before


def test_a_failed_export_leaves_the_earlier_file_as_it_was(base_run, tmp_path, capsys):
    folder = _copy(base_run, tmp_path)
    target = tmp_path / "f.csv"
    target.write_text("the earlier export")
    CORRUPTIONS["log_truncated"][1](folder)
    code, _, err = _run(["export", str(folder), "--out", str(target)], capsys)
    assert code == 2 and target.read_text() == "the earlier export"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.csv", "run"]


def test_view_save_of_one_run_writes_the_file_asked_for(base_run, tmp_path, capsys):
    folder = _copy(base_run, tmp_path)
    code, out, err = _run(["view", str(folder), "--save", str(tmp_path / "one.rrd")], capsys)
    assert code == 0 and err == ""
    assert (tmp_path / "one.rrd").read_bytes() == (folder / RECORDING).read_bytes()


@pytest.mark.parametrize("command", ["export", "figures"])
def test_a_full_disk_is_one_line_and_leaves_no_partial_file(base_run, tmp_path, command):
    """RLIMIT_FSIZE makes every write beyond 2 kB fail as a full disk would."""
    folder = _copy(base_run, tmp_path)

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (2048, 2048))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a killed process

    argv = _argv(command, folder, tmp_path)
    done = subprocess.run([sys.executable, "-m", "quadadapt", *argv], capture_output=True, text=True, timeout=120,
                          preexec_fn=limit, cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert "could not write" in done.stderr or "cannot write" in done.stderr
    leftovers = [p for p in tmp_path.rglob("*") if ".partial-" in p.name]
    assert leftovers == [] and not (tmp_path / "f.csv").exists()


# --------------------------------------------------------------------------- the readers themselves

def test_the_readers_accept_what_a_run_writes(base_run):
    summary = load_summary(base_run, run_folder.SUMMARY_FIELDS)
    assert summary["scenario"] == "base"
    log = load_log(base_run, require=("pos_m", "quat_wxyz"))
    with np.load(base_run / LOG) as plain:
        assert set(log) == set(plain.files)
        for k in plain.files:
            np.testing.assert_array_equal(log[k], plain[k])
    only = load_log(base_run, columns=("pos_m",))
    assert set(only) == {"t_s", "pos_m"}
    model = load_model(base_run).compile()
    assert model.nq == 7 and model.body("quadrotor").id > 0


@pytest.mark.parametrize("xml,why", [
    ("<mujoco><size memory='100G'/><worldbody/></mujoco>", "memory"),
    ("<mujoco><size nuser_geom='100000000'/><worldbody/></mujoco>", "nuser_geom"),
    ("<mujoco><asset><texture name='t' builtin='checker' width='100000' height='100000'/></asset></mujoco>", "texture"),
    ("<mujoco><worldbody><replicate count='100000000'><geom size='1'/></replicate></worldbody></mujoco>", "replicate"),
    ("<mujoco><asset><mesh file='/dev/zero'/></asset></mujoco>", "file"),
])
def test_a_model_that_would_allocate_without_bound_is_refused_unparsed(tmp_path, xml, why):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / MODEL).write_text(xml)
    start = time.perf_counter()
    with pytest.raises(RunFolderError) as info:
        load_model(folder)
    assert time.perf_counter() - start < 1.0
    assert MODEL in str(info.value) and "\n" not in str(info.value)


# --------------------------------------------------------------------------- fuzz

_JSON = st.recursive(st.none() | st.booleans() | st.integers(-10**12, 10**12) | st.floats(allow_nan=False, width=64)
                     | st.text(max_size=8), lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
                     max_leaves=8)
_FILES = (SUMMARY, LOG, MODEL, SCENARIO, RECORDING)


@st.composite
def corruptions(draw):
    """One corruption of one file of a run folder, as (file, action, parameters)."""
    name = draw(st.sampled_from(_FILES))
    actions = ["truncate", "random_bytes", "delete", "flip_bytes"]
    if name == SUMMARY:
        actions += ["alter_json"] * 3
    if name == LOG:
        actions += ["pickled_npz", "alter_column", "alter_column"]
    action = draw(st.sampled_from(actions))
    if action == "truncate":
        return name, action, draw(st.floats(0.0, 0.999))
    if action == "random_bytes":
        return name, action, draw(st.binary(max_size=600))
    if action == "flip_bytes":
        return name, action, draw(st.lists(st.tuples(st.floats(0, 0.999), st.integers(1, 255)), min_size=1, max_size=6))
    if action == "alter_json":
        key = draw(st.sampled_from(sorted(run_folder.SUMMARY_FIELDS) + ["excitation", "estimators", "files"]))
        vector = st.lists(st.none() | st.floats(width=64), min_size=3, max_size=3)  # the right shape, any values
        return name, action, (key, draw(st.none() | _JSON | vector), draw(st.booleans()))
    if action == "pickled_npz":
        return name, action, draw(st.sampled_from(sorted(run_folder.LOG_SHAPES)))
    if action == "alter_column":
        column = draw(st.sampled_from(["t_s", "pos_m", "quat_wxyz", "w2_hat_kg_m2", "nu_rad_s", "wrench_achieved", "e_rad_s"]))
        how = draw(st.sampled_from(["rows", "width", "dtype", "drop", "nan", "huge", "scale", "scalar"]))
        return name, action, (column, how, draw(st.integers(-5, 5)))
    return name, action, None


def apply_corruption(folder: Path, corruption) -> None:
    name, action, p = corruption
    path = folder / name
    if action == "delete":
        path.unlink()
    elif action == "truncate":
        data = path.read_bytes()
        path.write_bytes(data[: int(len(data) * p)])
    elif action == "random_bytes":
        path.write_bytes(p)
    elif action == "flip_bytes":
        data = bytearray(path.read_bytes())
        for where, xor in p:
            if data:
                data[int(where * len(data))] ^= xor
        path.write_bytes(bytes(data))
    elif action == "alter_json":
        key, value, remove = p
        summary = json.loads(path.read_text())
        parent, leaf = summary, key
        if "." in key:
            head, leaf = key.split(".", 1)
            parent = summary[head]
        if remove:
            parent.pop(leaf, None)
        else:
            parent[leaf] = value
        path.write_text(json.dumps(summary))
    elif action == "pickled_npz":
        log = _log_of(folder)
        log[p] = np.array([{"x": 1}] * len(log["t_s"]), dtype=object)
        _save_npz(folder, log, allow_pickle=True)
    elif action == "alter_column":
        column, how, k = p
        log = _log_of(folder)
        v = log[column]
        log[column] = {
            "rows": lambda: v[: max(0, len(v) + k)] if k < 0 else np.concatenate([v] + [v[-1:]] * k),
            "width": lambda: np.zeros((len(v), abs(k) + 5)),
            "dtype": lambda: v.astype(complex) if k % 2 else v.astype("U8"),
            "nan": lambda: np.full(v.shape, np.nan),
            "huge": lambda: np.full(v.shape, 1e300 * (k or 1)),
            "scale": lambda: v * 10.0 ** (60 * k),
            "scalar": lambda: np.array(float(k)),
        }.get(how, lambda: None)()
        if how == "drop":
            del log[column]
        _save_npz(folder, log)


def _check_corruption(base_run: Path, capsys, corruption, command: str) -> None:
    """Exit 0 or 2, at most one line on stderr (naming the folder when it is an error), never a
    traceback."""
    with tempfile.TemporaryDirectory(prefix="qa-fuzz-") as tmp:
        work = Path(tmp)
        folder = _copy(base_run, work)
        apply_corruption(folder, corruption)
        code, _, err = _run(_argv(command, folder, work), capsys)
    lines = err.strip().splitlines()
    event(f"{command}: exit {code}")  # the spread of outcomes, in --hypothesis-show-statistics
    assert "Traceback" not in err
    assert code in (0, 2), (code, err)
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("error: "), err
        assert str(folder) in lines[0] or _good_outcome(command, err), err
    else:
        assert lines == [], err


_FUZZ = {"deadline": None, "suppress_health_check": [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]}


@pytest.mark.slow
@settings(max_examples=40, **_FUZZ)
@given(corruption=corruptions(), command=st.sampled_from(COMMANDS))
def test_fuzz_run_folder_corruption(base_run, capsys, corruption, command):
    """Run-folder corruption: generated corruptions (truncated, random bytes, deleted, flipped
    bytes, a pickled column, an altered summary field or log column) x every reading command."""
    _check_corruption(base_run, capsys, corruption, command)


@settings(max_examples=15, **_FUZZ)
@given(corruption=corruptions(), command=st.sampled_from(("compare", "export", "replay", "video")))
def test_fuzz_run_folder_corruption_quick(base_run, capsys, corruption, command):
    """The same on the commands that draw nothing, with few examples: part of the default run."""
    _check_corruption(base_run, capsys, corruption, command)


def test_replay_reads_the_folder_first_and_a_long_gap_does_not_hold_a_closed_viewer(base_run, tmp_path, monkeypatch):
    """With a display (faked), replay flies the logged poses through the passive viewer; a log
    whose last sample is far off (20 s after the others) ends as soon as the viewer is closed,
    instead of sleeping through the gap."""
    import mujoco.viewer

    folder = _copy(base_run, tmp_path)
    log = _log_of(folder)
    log["t_s"] = log["t_s"].copy()
    log["t_s"][-1] = 20.0
    _save_npz(folder, log)

    class Viewer:
        cam = type("Cam", (), {})()
        syncs = 0

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def is_running(self):
            return Viewer.syncs < len(log["t_s"]) or time.perf_counter() - start < 0.3  # closed 0.3 s into the gap

        def sync(self):
            Viewer.syncs += 1

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda model, data: Viewer())
    from quadadapt.results.replay import replay

    start = time.perf_counter()
    replay(folder, speed=1.0)
    assert time.perf_counter() - start < 3.0
    assert Viewer.syncs == len(log["t_s"])  # every sample was shown
