"""The README and the docs pages cannot drift from the code.

The pages are README.md and every docs/*.md (the site's sources); below, "the README" means all of
them.

- Every ```python block is executed in a fresh working folder; a line ``expr  # -> VALUE`` asserts
  that ``expr`` gives VALUE (to the digits written). The user-estimator module block is written
  to its file and flown as a shadow estimator.
- Every ``quadadapt ...`` line of the README's code blocks is known here: a usage synopsis (with
  ``[...]`` or placeholders) is checked against the command line parser (every flag and choice it
  shows exists); every concrete command is run, as written or cut short (a shorter
  ``--duration``, fewer rounds or frames), in a working folder that holds copies of the
  repository's scenarios, sweeps and suites, and must exit 0; the few that cannot run here say
  why. A README line this file does not know fails :func:`test_every_readme_command_is_known`.
"""

from __future__ import annotations

import ast
import contextlib
import io
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadadapt.cli import build_parser, main

REPO = Path(__file__).resolve().parent.parent
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
TEXTS = {p.relative_to(REPO).as_posix(): p.read_text(encoding="utf-8") for p in PAGES}
README = TEXTS["README.md"]
BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)
MODULE_BLOCK = "# my_estimators.py"


# ---------------------------------------------------------------------------- reading the README
def code_blocks(lang: str | None = None) -> list[tuple[str, str]]:
    """(language, text) of every fenced block of every page, in order; ``lang`` selects one language."""
    return [(m.group(1), m.group(2)) for text in TEXTS.values() for m in BLOCK.finditer(text)
            if lang is None or m.group(1) == lang]


def readme_commands() -> list[str]:
    """Every ``quadadapt ...`` line of a plain or bash block: a ``$ `` prompt's line, or a line
    that starts with ``quadadapt`` (or holds it, in a bash block), comments cut, continuation
    lines of a synopsis joined."""
    found: list[str] = []
    for lang, text in code_blocks():
        if lang not in ("", "bash"):
            continue
        for line in text.splitlines():
            stripped = line.strip()
            if found and stripped.startswith("[") and line.startswith(" "):  # a synopsis wrapped
                found[-1] = f"{found[-1]} {stripped}"
                continue
            if stripped.startswith("$ "):
                stripped = stripped[2:]
            elif not (stripped.startswith("quadadapt ") or (lang == "bash" and "quadadapt " in stripped)):
                continue
            command = re.split(r"\s+#\s", stripped)[0].strip()
            if command not in found:
                found.append(command)
    return found


def is_synopsis(command: str) -> bool:
    """A usage line: optional parts in brackets, or a placeholder such as RUN_DIR or FILE..."""
    return "[" in command or re.search(r"\b[A-Z][A-Z_]{2,}\b", command) is not None


# ---------------------------------------------------------------------------- what each line is
SLOW = "slow"
# README line -> None (run as written), the argv to run instead (cut short; same command and
# inputs), (SLOW, argv), or a string: why it is not run here.
COMMANDS: dict[str, object] = {
    "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/quadadapt run scenarios/identify.yaml":
        "makes a virtual environment and installs the package; tests/test_install.py installs the wheel into a "
        "folder of its own and flies shipped inputs by name from there, and 'run identify' is run below",
    "quadadapt run identify --out runs/identify": None,
    "quadadapt scenarios": None,
    "quadadapt validate scenarios/identify.yaml sweeps/small.yaml": None,
    "quadadapt run identify": None,
    "quadadapt run identify --baselines": None,
    "quadadapt compare runs/identify": None,
    "quadadapt run payload-drop --out runs/pd": None,
    "quadadapt figures runs/pd": "figures runs/pd --dpi 30",
    "quadadapt compare runs/pd --format markdown": None,
    "quadadapt view runs/identify":
        "opens a Rerun viewer window, which a test cannot close; the same recording is checked by "
        "tests/test_visual.py, and 'view ... --save' below writes a comparison without opening anything",
    "quadadapt figures runs/identify": "figures runs/identify --dpi 30",
    "quadadapt sweep small": None,
    "quadadapt sweep small --out runs/sweep-small": None,
    "quadadapt bench identify --duration 1 --rounds 1": None,
    "quadadapt --version": None,
    "quadadapt view runs/identify runs/identify-fixed-nominal --save runs/comparison.rrd": None,
    "quadadapt video runs/identify --fps 15 --speed 2 --width 480 --height 360":
        "video runs/identify --fps 15 --speed 2 --width 480 --height 360 --frames 3",
    "quadadapt export runs/identify --format csv": None,
    "quadadapt figures runs/identify --format png,pdf --dpi 150": "figures runs/identify --format png --dpi 30",
    "quadadapt benchmark --estimators rls,iv,my_estimators:Frozen":
        (SLOW, "benchmark --quick --estimators rls,iv,my_estimators:Frozen --out runs/bm-module"),
    "quadadapt benchmark --estimators rls,path/to/my_estimators.py:Frozen":
        (SLOW, "benchmark --quick --estimators my_estimators.py:Frozen --out runs/bm-file"),
    "quadadapt benchmark":
        "the standard suite's 600 flights take about 6 minutes on 2 cores; its --quick form is run (slow)",
    "quadadapt benchmark --quick": (SLOW, "benchmark --quick"),
    "quadadapt benchmark coverage": "benchmark coverage --quick --out runs/bm-coverage",  # 50 flights of 2 s
    "quadadapt benchmark --quick --workers 2":
        "the quick suite again on a local Dask cluster; tests/test_benchmark.py compares its scoreboard with the "
        "local run's",
    "quadadapt bench identify --duration 10 --rounds 5": "bench identify --duration 0.5 --rounds 1",
    "quadadapt bench --duration 5 --rounds 3": "bench --duration 0.05 --rounds 1",
    "quadadapt bench identify payload-drop --duration 2 --rounds 3 --json runs/bench.json":
        "bench identify payload-drop --duration 0.5 --rounds 1 --json runs/bench.json",
    "quadadapt bench hover --duration 0.5 --rounds 3 --sweep sweeps/inertia-1000.yaml --flights 500 --sweep-duration 2":
        "bench hover --duration 0.2 --rounds 1 --sweep sweeps/inertia-1000.yaml --flights 4 --sweep-duration 0.2",
    "quadadapt sweep sweeps/inertia-1000.yaml": (SLOW, "sweep sweeps/inertia-1000.yaml"),
    "quadadapt sweep sweeps/inertia-1000.yaml --workers 2":
        "the same 1,000 flights on a local Dask cluster; tests/test_sweep.py checks that Dask gives the local "
        "run's results",
    "quadadapt identify-log log15_55_90 --out runs/log15":
        "identify-log log15_55_90 --segment 55:58 --out runs/log15",
    "quadadapt identify-log log16_45_49 --segment 45:47 --out runs/log16-yaw": None,
    "quadadapt identify-log log10_35_65 --out runs/log10":
        "identify-log log10_35_65 --segment 35:37 --out runs/log10",
    "quadadapt identify-log log16_32_38 --out runs/log16a":
        "identify-log log16_32_38 --segment 32:34 --out runs/log16a",
    "quadadapt identify-log log16_45_49 --out runs/log16b":
        "identify-log log16_45_49 --segment 45:47 --out runs/log16b",
    "quadadapt schema > scenario.schema.json": None,
    "quadadapt schema --sweep > sweep.schema.json": None,
}


def test_every_readme_command_is_known():
    """A command added to (or changed in) the README must be added here, so that it is run."""
    concrete = [c for c in readme_commands() if not is_synopsis(c)]
    unknown = [c for c in concrete if c not in COMMANDS]
    stale = [c for c in COMMANDS if c not in concrete]
    assert not unknown, f"README commands that tests/test_readme.py does not run: {unknown}"
    assert not stale, f"tests/test_readme.py lists commands the README no longer has: {stale}"


def _subparsers() -> dict:
    parser = build_parser()
    (action,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    return action.choices


SYNOPSES = [c for c in readme_commands() if is_synopsis(c)]


@pytest.mark.parametrize("synopsis", SYNOPSES)
def test_every_synopsis_matches_the_parser(synopsis):
    words = synopsis.split()
    sub = _subparsers()
    assert words[0] == "quadadapt" and words[1] in sub, f"{synopsis}: no command {words[1]!r}"
    options = {s: a for a in sub[words[1]]._actions for s in a.option_strings}
    for flag in re.findall(r"--[a-z][a-z-]*", synopsis):
        assert flag in options, f"{synopsis}: quadadapt {words[1]} has no {flag}"
    for flag, shown in re.findall(r"(--[a-z-]+)[ =]([a-z0-9]+(?:\|[a-z0-9]+)+)", synopsis):
        assert set(shown.split("|")) == set(options[flag].choices), f"{synopsis}: {flag} takes {options[flag].choices}"


def test_the_command_summary_lists_every_command():
    """docs/running.md's summary (a generated sample) has one line per command of the parser."""
    summary = TEXTS["docs/running.md"].split("<!-- sample: commands -->", 1)[1].split("```", 2)[1]
    listed = {line.split()[1] for line in summary.splitlines() if line.startswith("quadadapt ")}
    assert set(_subparsers()) <= listed, f"missing from the summary: {set(_subparsers()) - listed}"
    assert "--version" in listed


def test_the_readme_shows_install_run_view_and_benchmark_within_one_screen():
    """A new user finds the four things in the README's first 50 lines (one screen)."""
    first = "\n".join(README.splitlines()[:50])
    for needed in (".venv/bin/pip install -e .", "quadadapt run identify", "quadadapt view runs/identify",
                   "quadadapt benchmark"):
        assert needed in first, needed
    assert len(README.splitlines()) <= 250


def test_the_synopses_are_found():
    assert len(SYNOPSES) >= 12 and len(COMMANDS) >= 25  # the extraction itself cannot go silently empty


# ---------------------------------------------------------------------------- running commands
def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # --version, argparse
            code = exc.code if isinstance(exc.code, int) else 2
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A user's working folder: the repository's scenarios, sweeps and suites beside it, the run
    folders the README's commands read (identify and its fixed-nominal baseline, payload-drop as
    runs/pd), and the README's user-estimator module."""
    root = tmp_path_factory.mktemp("readme")
    for name in ("scenarios", "sweeps", "benchmarks"):
        shutil.copytree(REPO / name, root / name)
    (root / "my_estimators.py").write_text(_module_block())
    from quadadapt import load_scenario, run_scenario

    identify = load_scenario("identify")
    run_scenario(identify, root / "runs" / "identify")
    run_scenario(identify.with_variant("fixed-nominal"), root / "runs" / "identify-fixed-nominal")
    run_scenario(load_scenario("payload-drop"), root / "runs" / "pd")  # a plant that changes: events
    return root


def _argv(command: str) -> list[str]:
    how = COMMANDS[command]
    if isinstance(how, tuple):
        how = how[1]
    text = command.removeprefix("quadadapt ") if how is None else how
    return text.split()


def _run_in(workdir: Path, command: str, monkeypatch) -> str:
    monkeypatch.chdir(workdir)
    monkeypatch.syspath_prepend(str(workdir))  # module:Class is imported from sys.path, as from a shell here
    argv = _argv(command)
    target = None
    if ">" in argv:
        argv, target = argv[: argv.index(">")], argv[argv.index(">") + 1]
    code, out, err = _cli(argv)
    if argv[0] == "video" and code == 2 and re.search(r"EGL|OpenGL|OSMesa|imageio|ffmpeg", err):
        pytest.skip(f"no offscreen renderer here: {err.strip()}")
    assert code == 0, f"{command}: exit {code}\n{err}"
    assert "Traceback" not in err
    if target is not None:
        Path(target).write_text(out)
    return out


EVERY_SCENARIO = "quadadapt bench --duration 5 --rounds 3"  # its own test below
RUN = [c for c, how in COMMANDS.items()
       if c != EVERY_SCENARIO and (how is None or (isinstance(how, str) and how.split()[0] in _subparsers()))]
RUN_SLOW = [c for c, how in COMMANDS.items() if isinstance(how, tuple)]
SKIPPED = [c for c in COMMANDS if c not in RUN and c not in RUN_SLOW and c != EVERY_SCENARIO]


def test_the_commands_not_run_say_why():
    assert all(len(str(COMMANDS[c])) > 40 for c in SKIPPED)
    assert len(SKIPPED) <= 5


@pytest.mark.parametrize("command", RUN)
def test_readme_command_runs(command, workdir, monkeypatch):
    out = _run_in(workdir, command, monkeypatch)
    argv = _argv(command)
    # What the README says each prints or writes, checked where it is a fact and not a timing.
    if argv[0] == "scenarios":
        assert re.search(r"^identify\s", out, re.M) and re.search(r"^small\s", out, re.M) and "quadadapt sweep NAME" in out
    elif argv[0] == "sweep":
        assert "ok                   6" in out and (workdir / "runs" / "sweep-small" / "results.csv").is_file()
    elif argv[0] == "bench":
        json_file = workdir / (argv[argv.index("--json") + 1] if "--json" in argv else "runs/bench.json")
        report = json.loads(json_file.read_text())
        assert report["results"] and report["table"]
        for row in report["table"]:  # measured, or refused with its reason in the printed table
            assert (row["refused"] is None) != (row["ratio"] is None), row
            assert row["refused"] is None or f"{row['path']} " in out and f"refused: {row['refused']}" in out
        if "payload-drop" in argv:
            assert "note: payload-drop: its events at 15 s are left out of the 0.5 s flight" in out
        if "--sweep" in argv:
            assert report["sweep"]["flights"] == 4
    elif argv[0] == "schema":
        assert json.loads((workdir / argv[-1]).read_text() if ">" in argv else out)["$schema"]
    elif argv[0] == "compare" and "--format" in argv and argv[argv.index("--format") + 1] == "markdown":
        assert "| axis | true | initial |" in out and re.search(r"^\| Ix \| 0\.0", out, re.M)  # a markdown table
    elif argv[0] == "run" and "--baselines" in argv:
        assert "tracking by controller variant" in out and (workdir / "runs" / "identify-fixed-true" / "summary.json").is_file()
    elif argv[0] == "validate":
        assert "ok: sweeps/small.yaml (sweep small, 6 flights)" in out
    elif argv[0] == "figures":
        assert len(list((workdir / argv[1] / "figures").glob("*.png"))) >= 9


def test_bench_of_every_shipped_scenario_measures_each(workdir, monkeypatch):
    """The README's 'bench every shipped scenario': a row per scenario and path, none crashes; a
    path a flight cannot take is refused with its reason in plain words, never flown elsewhere
    (tests/test_bench.py checks each row against the flight's own choice)."""
    from quadadapt.assets import shipped_scenarios

    out = _run_in(workdir, EVERY_SCENARIO, monkeypatch)
    report = json.loads((workdir / "runs" / "bench.json").read_text())
    assert [r["scenario"] for r in report["results"]] == list(shipped_scenarios())
    assert [(r["scenario"], r["path"]) for r in report["table"]] == \
        [(n, p) for n in shipped_scenarios() for p in ("python", "compiled")]
    refused = [r for r in report["table"] if r["refused"] is not None]
    assert all(r["path"] == "compiled" for r in refused)  # the reference path flies everything
    assert all(line.rstrip().endswith(f"refused: {r['refused']}") for r in refused
               for line in out.splitlines() if line.split()[:2] == [r["scenario"], "compiled"])
    assert not re.search(r": (io|sensors|wind|events)$", out, re.M)  # plain words, not the stage's name


@pytest.mark.slow
@pytest.mark.parametrize("command", RUN_SLOW)
def test_readme_long_command_runs(command, workdir, monkeypatch):
    out = _run_in(workdir, command, monkeypatch)
    if "Frozen" in command:
        assert re.search(r"\| frozen \|", out)


@pytest.mark.slow
def test_readme_samples_are_up_to_date():
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "readme_samples.py"), "--check"], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr


# ---------------------------------------------------------------------------- the Python blocks
def _module_block() -> str:
    (text,) = [t for _, t in code_blocks("python") if t.startswith(MODULE_BLOCK)]
    return text


CHECK = re.compile(r"^(?P<expr>\S.*?)\s+# -> (?P<value>[^;]+?)\s*(;.*)?$")


def _expected(text: str):
    if re.fullmatch(r"\[[-+\d.eE ]+\]", text) and "," not in text:  # numpy's print form
        return [float(x) for x in text[1:-1].split()]
    return ast.literal_eval(text)


def check(actual, text: str, line: int = 0) -> None:
    """Assert that ``actual`` is what ``# -> text`` says: equal, or for numbers equal to the
    digits written (0.00966 stands for anything that rounds to it)."""
    expected = _expected(text)
    numbers = re.findall(r"\d+\.(\d+)", text)
    if numbers:
        atol = 0.5 * 10.0 ** -max(len(d) for d in numbers) * (1 + 1e-9)
        np.testing.assert_allclose(np.asarray(actual, dtype=float), np.asarray(expected, dtype=float), rtol=0, atol=atol,
                                   err_msg=f"README line {line}: # -> {text}")
    else:
        same = np.array_equal(actual, expected) if isinstance(actual, np.ndarray) else actual == expected
        assert same, f"README line {line}: got {actual!r}, the README says {text}"


def with_checks(source: str) -> str:
    """The block with each ``expr  # -> VALUE`` line turned into ``check(expr, "VALUE")``."""
    lines = []
    for i, line in enumerate(source.splitlines(), 1):
        m = CHECK.match(line)
        lines.append(f"check({m['expr']}, {m['value']!r}, {i})" if m else line)
    return "\n".join(lines) + "\n"


PYTHON_BLOCKS = [t for _, t in code_blocks("python") if not t.startswith(MODULE_BLOCK)]


def test_the_checker_can_fail():
    check(np.array([0.00966, 0.00897, 0.00903]), "[0.00966 0.00897 0.00903]")
    with pytest.raises(AssertionError):
        check(np.array([0.00966, 0.00897, 0.00913]), "[0.00966 0.00897 0.00903]")
    with pytest.raises(AssertionError):
        check("diverged", "'ok'")
    with pytest.raises(AssertionError):
        check((1000, 4), "(1000, 3)")
    assert with_checks("x  # -> 1; one") == "check(x, '1', 1)\n"


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=[f"python-block-{i}" for i in range(len(PYTHON_BLOCKS))])
def test_readme_python_block_runs_and_says_what_it_gives(block, tmp_path, monkeypatch):
    assert "# -> " in block  # a block that shows results shows them checkably
    monkeypatch.chdir(tmp_path)
    exec(compile(with_checks(block), "README.md", "exec"), {"check": check, "__name__": "__readme__"})


def test_the_users_estimator_module_flies_as_a_shadow(tmp_path, monkeypatch):
    """The README's Frozen class, from its file, as a shadow: it keeps its start times the factor."""
    (tmp_path / "my_estimators.py").write_text(_module_block())
    monkeypatch.syspath_prepend(str(tmp_path))
    from quadadapt import build_summary, fly, load_scenario

    hover = load_scenario("hover").replace({"simulation.duration_s": 0.1, "estimators": [
        {"type": "custom", "name": "frozen-1.4", "class_path": "my_estimators:Frozen", "params": {"factor": 1.4}}]})
    summary = build_summary(fly(hover))
    start = np.asarray(summary["inertia_initial_estimate_kg_m2"])
    np.testing.assert_allclose(summary["estimators"]["frozen-1.4"]["final_kg_m2"], 1.4 * start, rtol=1e-12)


# ---------------------------------------------------------------------------- the public API
def test_importing_quadadapt_is_cheap_and_the_api_resolves():
    code = (
        "import sys, quadadapt\n"
        # (yaml comes with numba, whose config reads it: the kernels are compiled at import)
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('pydantic', 'rerun', 'matplotlib')"
        " or m.startswith(('quadadapt.config', 'quadadapt.sim', 'quadadapt.results', 'quadadapt.campaign'))]\n"
        "assert not heavy, heavy\n"
        "import inspect\n"
        "for name in quadadapt.__all__:\n"
        "    obj = getattr(quadadapt, name)\n"
        "    assert inspect.getdoc(obj), name\n"
        "    if inspect.isfunction(obj):\n"
        "        assert inspect.signature(obj).return_annotation is not inspect.Signature.empty, name\n"
        "try:\n"
        "    quadadapt.no_such_name\n"
        "except AttributeError:\n"
        "    pass\n"
        "else:\n"
        "    raise SystemExit('no AttributeError')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert done.returncode == 0, done.stderr


def test_load_scenario_takes_a_name_or_a_path(tmp_path, monkeypatch):
    import quadadapt

    monkeypatch.chdir(tmp_path)
    assert quadadapt.load_scenario("hover") == quadadapt.load_scenario(REPO / "scenarios" / "hover.yaml")
    with pytest.raises(quadadapt.ScenarioError):
        quadadapt.load_scenario("no-such-scenario")


# ---------------------------------------------------------------------------- bench and sweeps by name
def test_bench_json_into_a_missing_folder_is_written(tmp_path):
    code, out, err = _cli(["bench", "hover", "--duration", "0.05", "--rounds", "1", "--paths", "python",
                           "--json", str(tmp_path / "new" / "deeper" / "b.json")])
    assert code == 0, err
    assert json.loads((tmp_path / "new" / "deeper" / "b.json").read_text())["results"][0]["scenario"] == "hover"
    assert not list((tmp_path / "new" / "deeper").glob(".*partial*"))  # written through a temporary sibling


@pytest.mark.parametrize("target", ["b.txt", "folder", "afile/b.json"])
def test_bench_json_target_is_refused_before_measuring(target, tmp_path, monkeypatch):
    (tmp_path / "folder").mkdir()
    (tmp_path / "afile").write_text("a user's file\n")
    import quadadapt.campaign.bench as bench

    def never(*args, **kwargs):
        raise AssertionError("measured before checking --json")

    monkeypatch.setattr(bench, "run_bench", never)
    code, out, err = _cli(["bench", "hover", "--json", str(tmp_path / target)])
    assert code == 2 and err.startswith("error: --json ") and err.count("\n") == 1, err
    assert (tmp_path / "afile").read_text() == "a user's file\n"


def test_bench_default_json_is_inside_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _cli(["bench", "hover", "--duration", "0.05", "--rounds", "1", "--paths", "python"])
    assert code == 0, err
    assert (tmp_path / "runs" / "bench.json").is_file() and not (tmp_path / "bench.json").exists()
    assert "(default: runs/bench.json)" in " ".join(_subparsers()["bench"].format_help().split())
    assert out.rstrip().endswith("written: runs/bench.json")


def test_bench_compiled_only_refuses_per_scenario_with_its_reason(tmp_path):
    """``--paths compiled``: each scenario is flown on the compiled path or refused with the
    flight's reason, never flown on the Python path instead."""
    from quadadapt import load_scenario
    from quadadapt.campaign.bench import _with_duration, plain_reason
    from quadadapt.sim import compiled
    from quadadapt.sim.flight import Flight

    code, out, err = _cli(["bench", "identify", "excitation", "--duration", "0.05", "--rounds", "1", "--paths", "compiled",
                           "--json", str(tmp_path / "b.json")])
    assert code == 0, err
    rows = {r["scenario"]: r for r in json.loads((tmp_path / "b.json").read_text())["results"]}
    for name in ("identify", "excitation"):
        try:
            Flight(_with_duration(load_scenario(name), 0.05)[0], path="compiled").choose_path()
            assert rows[name]["paths"] == ["compiled"] and rows[name]["refused"] == {}
        except compiled.Unavailable as exc:
            why = plain_reason(str(exc), load_scenario(name))
            assert rows[name]["paths"] == [] and rows[name]["refused"] == {"compiled": why}
            assert f"refused: {why}" in out


def test_plain_reasons_name_what_the_scenario_has():
    from quadadapt import load_scenario
    from quadadapt.campaign.bench import plain_reason

    realistic = load_scenario("identify-realistic")
    assert plain_reason("unsupported configuration: io", realistic) == "realism (sensors) is not compiled yet"
    # only what the flight names: not widened to the other parts the scenario has
    assert plain_reason("unsupported configuration: shadow estimators", realistic) == "shadow estimators are not compiled yet"
    assert plain_reason("unsupported configuration: io", load_scenario("gusty")) == "realism (wind) is not compiled yet"
    assert plain_reason("unsupported configuration: a modified control loop") == "a modified control loop is not compiled yet"
    assert plain_reason("no C compiler ('cc' not found)") == "no C compiler ('cc' not found)"


def test_a_duration_cut_leaves_out_only_the_events_after_it():
    from quadadapt import load_scenario
    from quadadapt.campaign.bench import _with_duration

    drop = load_scenario("payload-drop")
    cut, note = _with_duration(drop, 2.0)
    assert cut.simulation.duration_s == 2.0 and all(e.t_s < 2.0 for e in cut.events)
    assert len(cut.events) == sum(e.t_s < 2.0 for e in drop.events) < len(drop.events)
    assert note == "its events at 15 s are left out of the 2 s flight"
    assert _with_duration(drop, 20.0)[1] is None and _with_duration(drop, None) == (drop, None)


def test_sweep_names_resolve_like_scenario_names(tmp_path, monkeypatch):
    from quadadapt.assets import find_sweep, shipped_sweeps

    monkeypatch.chdir(tmp_path)
    assert set(shipped_sweeps()) == {p.stem for p in (REPO / "sweeps").glob("*.yaml")}
    assert find_sweep("small") == shipped_sweeps()["small"]
    (tmp_path / "small").write_text("a user's file named small\n")  # a path that exists wins
    assert find_sweep("small") == Path("small")
    code, out, err = _cli(["sweep", "no-such-sweep", "--out", str(tmp_path / "sw")])
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1, err


def test_validate_takes_a_shipped_sweep_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _cli(["validate", "small", "identify"])
    assert code == 0, err
    assert out.splitlines()[0].endswith("small.yaml (sweep small, 6 flights)") and "(identify)" in out
