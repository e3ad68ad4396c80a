"""Command line: ``quadadapt run | scenarios | validate | schema | compare | figures | view | replay | video | export | bench | sweep``.

Exit codes: 0 the scenario's expectations hold (or every file is valid), 1 they do not,
2 bad input (one line on stderr, no traceback), 130/143 interrupted (SIGINT/SIGTERM), 141 the
output pipe was closed by its reader (``quadadapt schema | head``: quietly, like any Unix tool).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from pathlib import Path

from quadadapt.errors import QuadadaptError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SIGINT, EXIT_SIGTERM = 130, 143
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: the reader of our output closed the pipe early


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (``--duration 0`` is bad input: one line, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def text(value: str) -> str:
    """argparse type of a name, path or list: not empty (an empty ``--out ''`` used to mean the
    default silently) and one line (a folder name with a newline in it is refused too)."""
    if not value.strip():
        raise argparse.ArgumentTypeError("must not be empty (leave the option out for its default)")
    if any(ord(c) < 32 or ord(c) == 127 for c in value):
        raise argparse.ArgumentTypeError(f"must not hold control characters, got {value[:80]!r}")
    return value


def full_logs(value: str) -> list[int]:
    """argparse type of ``sweep --full-logs``: comma-separated flight indices (whole numbers >= 0)."""
    out = []
    for item in (x.strip() for x in value.split(",")):
        if not item:
            continue
        try:
            index = int(item)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated flight indices (whole numbers >= 0), got {value[:80]!r}") from None
        if index < 0:
            raise argparse.ArgumentTypeError(f"expected flight indices >= 0, got {index}")
        out.append(index)
    if not out:
        raise argparse.ArgumentTypeError("expected at least one flight index")
    return out


DEFAULT_BENCH_DURATION_S = 2.0  # = quadadapt.campaign.bench.DEFAULT_DURATION_S (a test holds them equal)


def _bench_duration(text: str) -> float | None:
    """argparse type of ``bench --duration``: seconds > 0, or ``own`` (None: each scenario's own)."""
    return None if text == "own" else positive_float(text)


def _bench_paths(text: str) -> tuple[str, ...]:
    """argparse type of ``bench --paths``: a comma-separated list of control paths."""
    from quadadapt.campaign.bench import parse_paths

    try:
        return parse_paths(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def bounded(low: float | str, high: float | str, kind: type = float, module: str | None = None):
    """argparse type: a finite number of ``kind`` from ``low`` to ``high``; bounds given as names
    are read from ``module`` when an argument is given (so that parsing imports nothing heavy)."""
    def parse(text: str):
        import importlib

        lo, hi = (getattr(importlib.import_module(module), b) if isinstance(b, str) else b for b in (low, high))
        what = "a whole number" if kind is int else "a number"
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (math.isfinite(value) and lo <= value <= hi):
            raise argparse.ArgumentTypeError(f"expected {what} from {lo:g} to {hi:g}, got {text!r}")
        return value

    parse.__name__ = kind.__name__
    return parse


def figure_formats(text: str) -> list[str]:
    """argparse type: comma-separated figure formats (png, pdf, svg)."""
    from quadadapt.results.figures import FORMATS

    formats = list(dict.fromkeys(f.strip().lower() for f in text.split(",") if f.strip()))
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise argparse.ArgumentTypeError(f"expected formats among {', '.join(FORMATS)}, got {text!r}")
    return formats


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors: one line and exit 2
        self.exit(EXIT_BAD_INPUT, f"error: {message}\n")


def _where(out: Path) -> str:
    """Where an interrupted folder went: ``out``, or beside an earlier folder there, kept."""
    from quadadapt.results.outputs import committed_path

    went = committed_path(out)
    return str(out) if went == out else f"{went} (the earlier one in {out} is kept)"


def _cmd_run(args: argparse.Namespace) -> int:
    from quadadapt.assets import find_scenario
    from quadadapt.results.run_folder import RECORDING, run_scenario
    from quadadapt.config import load_scenario

    if args.keep_serving and not args.serve:
        raise QuadadaptError("--keep-serving: only with --serve (the server it keeps running)")
    from quadadapt.results.summary import format_table

    try:
        scenario = load_scenario(find_scenario(args.scenario))
    except QuadadaptError:
        if not Path(args.scenario).is_dir():
            raise
        hint = " (a run folder: open it with quadadapt view)" if (Path(args.scenario) / "summary.json").is_file() else ""
        raise QuadadaptError(f"{args.scenario}: is a directory, not a scenario file{hint}") from None
    for warning in scenario.stability_warnings():
        print(f"warning: {warning}", file=sys.stderr)
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    from quadadapt.results.outputs import check_folder_target

    check_folder_target(out, "run")  # a refused --out is one line before anything is printed or flown
    if args.baselines:
        for variant in ("fixed-nominal", "fixed-true"):
            check_folder_target(out.with_name(f"{out.name}-{variant}"), "run")
    print(f"flying {scenario.name}: {scenario.simulation.duration_s:g} s, {scenario.rotors.mode} rotors, "
          f"{scenario.simulation.integrator} at {scenario.simulation.timestep_s:g} s, control {scenario.simulation.control_rate_hz:g} Hz",
          flush=True)
    summary = _fly_with_progress(run_scenario, scenario, out, scenario.name)
    if summary.get("interrupted"):
        print(f"interrupted ({summary['interrupted']}) at t = {summary['sim_time_s']:.3f} s of "
              f"{scenario.simulation.duration_s:g} s; partial run written to {_where(out)} (status: interrupted)", file=sys.stderr)
        return EXIT_SIGTERM if summary["interrupted"] == "SIGTERM" else EXIT_SIGINT
    recording = str(out / RECORDING) if "recording" in summary["files"] else None
    print(format_table(summary, recording))
    print(f"run folder: {out}")
    passed = summary["expectations_passed"]
    if args.baselines:
        from quadadapt.results.compare import compare, render

        folders = [str(out)]
        for variant in ("fixed-nominal", "fixed-true"):
            if variant == scenario.controller.variant:
                continue
            folder = out.with_name(f"{out.name}-{variant}")
            base = _fly_with_progress(run_scenario, scenario.with_variant(variant), folder, f"baseline {variant}")
            print(f"baseline {variant}: position RMSE {base['position_rmse_m']:.4f} m, {base['status']} -> {folder}")
            folders.append(str(folder))
        print(render(compare(folders), "table"), end="")
    if recording and (args.spawn or args.serve):
        from quadadapt.results.view import open_viewer

        # A spawned window stays open (the user closes it); a server stops with this command.
        try:
            open_viewer([recording], serve=args.serve, keep_serving=args.spawn or args.keep_serving)
        except QuadadaptError as exc:  # the flight is done and written: its verdict stands
            print(f"warning: {exc}", file=sys.stderr)
    return EXIT_OK if passed else EXIT_FAILED


def _progress_bar(total: float, desc: str, unit: str = "s"):
    """A tqdm bar with percentage and ETA on stderr; silent when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=False, leave=False, file=sys.stderr, disable=not sys.stderr.isatty(),
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:g} {unit} simulated [{elapsed}<{remaining}]")


def _fly_with_progress(run_scenario, scenario, out, desc: str):
    """Fly one scenario into ``out`` with a progress bar over simulated seconds."""
    bar = _progress_bar(scenario.simulation.duration_s, desc)

    def progress(t_s: float) -> None:
        bar.update(max(0.0, min(t_s, bar.total) - bar.n))

    try:
        return run_scenario(scenario, out, progress if not bar.disable else None)
    finally:
        bar.close()


def _cmd_compare(args: argparse.Namespace) -> int:
    from quadadapt.results.compare import compare, render

    result = compare(args.runs)
    for bad in result["unreadable"]:
        print(f"error: {bad['reason']}", file=sys.stderr)
    if result["runs"]:
        print(render(result, args.format), end="")
    return EXIT_BAD_INPUT if result["unreadable"] else EXIT_OK


def _cmd_figures(args: argparse.Namespace) -> int:
    from quadadapt.results.figures import make_figures

    worst = EXIT_OK
    for run in args.runs:
        try:
            manifest = make_figures(run, args.format, args.dpi, args.include_transient)
        except QuadadaptError as exc:  # one line per unreadable folder, then the others
            print(f"error: {exc}", file=sys.stderr)
            worst = EXIT_BAD_INPUT
            continue
        for name, entry in manifest["figures"].items():
            print("  ".join(str(Path(run) / "figures" / f) for f in entry["files"]))
    return worst


def _cmd_view(args: argparse.Namespace) -> int:
    import tempfile

    from quadadapt.results.outputs import check_file_target
    from quadadapt.results.view import expand_run_dirs, load_runs, open_viewer, view_files

    save = check_file_target(args.save, (".rrd",), "--save") if args.save else None
    for note in expand_run_dirs(args.runs)[1]:
        print(f"note: {note}", file=sys.stderr)
    errors: list[str] = []
    runs = load_runs(args.runs, errors)
    for message in errors:  # one line per unreadable folder; the others are shown
        print(f"error: {message}", file=sys.stderr)
    if not runs:
        return EXIT_BAD_INPUT
    out = save if save else Path(tempfile.mkdtemp(prefix="quadadapt-view-")) / "comparison.rrd"
    files = view_files(runs, out, args.include_transient, save=save is not None)
    rows = [[r.label, str(r.summary["scenario"]), str(r.summary["variant"]), str(r.summary.get("seed", "")), str(r.summary["status"]),
             "full log" if r.log is not None else "summary only (final estimates as markers)"] for r in runs]
    print(_table(["run", "scenario", "variant", "seed", "status", "shown"], rows))
    print("recording: " + " ".join(files))
    if save:
        return EXIT_BAD_INPUT if errors else EXIT_OK
    code = open_viewer(files, serve=args.serve, keep_serving=args.keep_serving, bind=args.bind, web_port=args.web_port, grpc_port=args.port)
    return EXIT_BAD_INPUT if errors else code


def _cmd_replay(args: argparse.Namespace) -> int:
    from quadadapt.results.replay import replay

    replay(args.run, speed=args.speed, loop=args.loop)  # NoDisplay is a QuadadaptError: one line, exit 2
    return EXIT_OK


def _cmd_video(args: argparse.Namespace) -> int:
    from quadadapt.results.replay import render_video

    out = Path(args.out) if args.out else Path(args.run) / "flight.mp4"
    if not args.out:  # the default target, inside the run folder: never over a file that is not ours
        from quadadapt.results.outputs import check_own_file

        check_own_file(out, "video")
    bar = None

    def progress(k: int, n: int) -> None:
        nonlocal bar
        if bar is None:
            from tqdm import tqdm

            bar = tqdm(total=n, desc="rendering", unit="frame", leave=False, file=sys.stderr, disable=not sys.stderr.isatty())
        bar.update(1)

    try:
        info = render_video(args.run, out, fps=args.fps, speed=args.speed, width=args.width, height=args.height,
                            max_frames=args.frames, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    print(f"{info['file']}: {info['frames']} frames at {info['fps']:g} fps, {info['width']}x{info['height']}, "
          f"{info['flight_s']:.2f} s of flight at {info['speed']:g}x")
    return EXIT_OK


def _cmd_export(args: argparse.Namespace) -> int:
    from quadadapt.results.export import export_log

    path, rows, columns = export_log(args.run, args.format, args.out, with_shape=True)
    print(f"{path}: {rows} rows x {columns} columns")
    return EXIT_OK


def _table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join(line.rstrip() for line in [fmt.format(*header)] + [fmt.format(*r) for r in rows])


def _version() -> str:
    from importlib import metadata

    def v(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "not installed"

    return f"quadadapt {v('quadadapt')} (mujoco {v('mujoco')}, rerun-sdk {v('rerun-sdk')}, Python {sys.version.split()[0]})"


def _cmd_bench(args: argparse.Namespace) -> int:
    from quadadapt.assets import find_scenario, find_sweep, shipped_scenarios
    from quadadapt.campaign.bench import format_bench, run_bench, write_bench
    from quadadapt.results.outputs import check_file_target
    from quadadapt.config import load_scenario

    # Where the numbers go is checked before anything is measured (minutes of flying).
    json_path = check_file_target(args.json, [".json"], "--json")
    names = list(args.scenarios)
    if args.pick is not None:
        names += [n.strip() for n in args.pick.split(",") if n.strip()]
    paths = names or [str(p) for p in shipped_scenarios().values()]
    scenarios = [load_scenario(find_scenario(p)) for p in paths]
    sweep = args.sweep
    flights, threads = args.flights, args.sweep_threads
    if sweep is None and not args.campaigns:
        for flag, value in (("--flights", flights), ("--sweep-duration", args.sweep_duration), ("--sweep-threads", threads)):
            if value is not None:
                raise QuadadaptError(f"{flag}: only with --sweep (or --campaigns), which it applies to")
    if args.campaigns:  # the table: the quick benchmark and 300 flights of inertia-1000 on one thread
        sweep = sweep or "inertia-1000"
        flights = flights or 300
        threads = threads or 1
    sweep = str(find_sweep(sweep)) if sweep is not None else None
    report = run_bench(scenarios, args.duration, args.rounds, args.paths, sweep, flights, args.sweep_duration,
                       benchmark=args.benchmark or args.campaigns, sweep_threads=threads)
    print(format_bench(report))
    write_bench(report, json_path)
    print(f"written: {json_path}")
    return EXIT_OK


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from quadadapt.campaign.benchmark import load_suite, run_benchmark
    from quadadapt.campaign.sweep import dask_session
    from quadadapt.results.outputs import discard_folder, stage_folder

    chosen = [x.strip() for x in args.estimators.split(",") if x.strip()] if args.estimators is not None else None
    suite = load_suite(args.suite, quick=args.quick, estimators=chosen, base=args.base)
    on = f"-{Path(args.base).stem}" if args.base else ""  # another base: its own default folder
    out = Path(args.out) if args.out else Path("runs") / f"benchmark-{suite.name}{on}{'-quick' if args.quick else ''}"
    tmp = stage_folder(out, "benchmark")  # refused or unwritable: one line, before anything starts
    distributed = args.scheduler is not None or args.workers is not None
    cases = len(suite.cases)
    try:
        print(f"benchmark {suite.name}{' (--quick)' if args.quick else ''}: {cases} cases x {suite.resolved['seeds']['count']} seeds, "
              f"{len(suite.flights)} flights, estimators {', '.join(suite.estimator_names)}" + (" on Dask" if distributed else ""),
              flush=True)
        with dask_session(args.scheduler, args.workers) as client:
            board = run_benchmark(suite, out, client=client, staged=tmp)
    finally:
        discard_folder(tmp)  # nothing left once the folder is in place; a failed start leaves no temporary
    from quadadapt.results.outputs import committed_path

    went = committed_path(out)  # beside an earlier folder when the figures were interrupted
    for note in board["run"].get("notes", []):
        print(f"note: {note}; the scores are in {went / 'scoreboard.json'}, .md and .csv"
              + (f" (the earlier folder in {out} is kept)" if went != out else ""), file=sys.stderr)
    if board.get("status") == "interrupted":
        print(f"interrupted ({board['run']['interrupted']}) after {board['flights_done']} of {board['flights']} flights; "
              f"what was flown is written to {_where(out)} (scoreboard.json: status interrupted, no scores)", file=sys.stderr)
        return EXIT_SIGTERM if board["run"]["interrupted"] == "SIGTERM" else EXIT_SIGINT
    print((went / "scoreboard.md").read_text())
    r = board["run"]
    steps = [("flying", "flying_wall_time_s"), ("scores", "scoring_wall_time_s"), ("flight folders", "writing_wall_time_s"),
             ("figures", "figures_wall_time_s"), ("report", "report_wall_time_s")]
    spent = ", ".join(f"{label} {r[key]:.1f} s" for label, key in steps if isinstance(r.get(key), (int, float)))
    total = sum(r[key] for key in ("wall_time_s", "figures_wall_time_s", "report_wall_time_s") if isinstance(r.get(key), (int, float)))
    print(f"{r['flights']} flights in {total:.1f} s wall ({spent}); scoreboard: {went / 'scoreboard.md'}; report: {went / 'report.html'}")
    if board["run"].get("interrupted"):  # while drawing the figures: the scores are complete
        return EXIT_SIGTERM if board["run"]["interrupted"] == "SIGTERM" else EXIT_SIGINT
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from quadadapt.campaign.sweep import Sweep, check_full_logs, dask_session, run_sweep
    from quadadapt.results.outputs import discard_folder, stage_folder

    from quadadapt.assets import find_sweep

    sweep = Sweep(find_sweep(args.sweep))
    full_logs = check_full_logs(sweep, args.full_logs)
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{sweep.name}"
    tmp = stage_folder(out, "sweep")  # refused or unwritable: one line, before anything starts
    distributed = args.scheduler is not None or args.workers is not None
    try:
        print(f"sweep {sweep.name}: {len(sweep.flights)} flights in {len(sweep.chunks())} chunks of up to {sweep.chunk_size}"
              + (" on Dask" if distributed else ""), flush=True)
        with dask_session(args.scheduler, args.workers) as client:
            info = run_sweep(sweep, out, client=client, full_logs=full_logs, staged=tmp)
    finally:
        discard_folder(tmp)  # nothing left once the folder is in place; a failed start leaves no temporary
    if info.get("interrupted"):
        print(f"interrupted ({info['interrupted']}) after {info.get('flights_done', info['flights'])} of {info['flights']} "
              f"flights; what was flown is written to {_where(out)} (sweep.json: status interrupted)", file=sys.stderr)
        return EXIT_SIGTERM if info["interrupted"] == "SIGTERM" else EXIT_SIGINT
    print(f"{info['flights']} flights in {info['wall_time_s']:.1f} s wall")
    print(_table(["status", "flights"], [[k, str(v)] for k, v in info["statuses"].items()]))
    print(f"throughput {info['sim_steps_per_s'] / 1e6:.3f} M sim-steps/s ({info['control_path']} control path); "
          f"engine batch alone {info['engine_sim_steps_per_s'] / 1e6:.3f} M sim-steps/s, measured beside each chunk; "
          f"fraction {100 * info['fraction_of_engine_throughput']:.0f} % (median over chunks), "
          f"{info['threads']} batch thread(s)")
    for i in full_logs:
        print(f"full log of flight {i}: {out / 'flights' / f'{i:05d}'}")
    print(f"results: {out / 'results.csv'}")
    failing = info["flights"] - info["statuses"].get("ok", 0)
    if failing and not args.allow_failures:
        print(f"{failing} of {info['flights']} flights did not meet their expectations (--allow-failures to exit 0)",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _cmd_validate(args: argparse.Namespace) -> int:
    """Each file as the command that takes it would see it: a scenario as ``run`` does, a sweep
    as ``sweep`` does (every flight validated, the batch rules applied), without flying."""
    from quadadapt.assets import find_scenario, find_sweep
    from quadadapt.config import load_scenario
    from quadadapt.config.sweepfile import is_sweep_file, validate_sweep

    worst = EXIT_OK
    for name in args.scenarios:
        path = find_scenario(name)
        path = path if path.exists() else find_sweep(name)  # a shipped sweep's name (small)
        try:
            if is_sweep_file(path):
                # Flight by flight, none kept: seconds and constant memory for the largest sweep.
                sweep_name, flights = validate_sweep(path)
                print(f"ok: {path} (sweep {sweep_name}, {flights} flights)")
                continue
            scenario = load_scenario(path)
            # Built as run builds it, nothing flown (milliseconds): the model compiles, and a
            # user's estimator is imported, constructed, reset and probed behind its guard.
            from quadadapt.sim.flight import Flight

            Flight(scenario)
        except QuadadaptError as exc:
            print(f"error: {exc}", file=sys.stderr)
            worst = EXIT_BAD_INPUT
            continue
        for warning in scenario.stability_warnings():
            print(f"warning: {path}: {warning}", file=sys.stderr)
        print(f"ok: {path} ({scenario.name})")
    return worst


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from quadadapt.assets import describe_shipped, describe_shipped_sweeps, scenario_dir, sweep_dir

    rows = describe_shipped()
    sweeps = describe_shipped_sweeps()
    width = max(len(name) for name, _ in rows + sweeps)
    for name, text in rows:
        print(f"{name:<{width}}  {text}")
    print(f"(in {scenario_dir()}; fly one with: quadadapt run NAME)")
    print("sweeps:")
    for name, text in sweeps:
        print(f"{name:<{width}}  {text}")
    print(f"(in {sweep_dir()}; fly one with: quadadapt sweep NAME)")
    return EXIT_OK


def _cmd_schema(args: argparse.Namespace) -> int:
    import json

    from quadadapt.config import scenario_json_schema
    from quadadapt.config.sweepfile import sweep_json_schema

    print(json.dumps(sweep_json_schema() if args.sweep else scenario_json_schema(), indent=2))
    return EXIT_OK


_REPLAY = "quadadapt.results.replay"  # where the bounds of replay's and video's arguments live


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="quadadapt", description="A MuJoCo testbed for adaptive quadrotor control with online inertia identification.",
                     epilog="Exit status: 0 expectations hold, 1 they do not (or a campaign has failing flights), 2 bad input, 130/143 interrupted (SIGINT/SIGTERM), 141 output pipe closed early (| head).")
    parser.add_argument("--version", action="version", version=_version(), help="print the versions of quadadapt, mujoco and rerun-sdk, and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    run = sub.add_parser("run", help="fly a scenario and write a run folder")
    run.add_argument("scenario", type=text, help="scenario YAML file, or the name of a shipped scenario (see: quadadapt scenarios)")
    run.add_argument("--out", type=text, help="run folder (default: runs/<scenario name>)")
    viewer = run.add_mutually_exclusive_group()
    viewer.add_argument("--spawn", action="store_true", help="open the recording in a Rerun viewer afterwards")
    viewer.add_argument("--serve", action="store_true", help="serve the recording to a web viewer on 127.0.0.1 afterwards, until Ctrl-C")
    run.add_argument("--keep-serving", action="store_true", help="with --serve: leave the server running when the command ends")
    run.add_argument("--baselines", action="store_true",
                     help="also fly the fixed-nominal and fixed-true baselines into OUT-fixed-nominal and OUT-fixed-true, and compare")
    run.set_defaults(func=_cmd_run)
    cmp = sub.add_parser("compare", help="estimated against true inertia across run folders")
    cmp.add_argument("runs", type=text, nargs="+", metavar="RUN_DIR", help="run folders (or sweep flight folders), in the order to list them")
    cmp.add_argument("--format", choices=("table", "markdown", "json"), default="table", help="output form (default: table)")
    cmp.set_defaults(func=_cmd_compare)
    figures = sub.add_parser("figures", help="figures (the paper's Figs. 1-8 and the inertia) from run folders, as PNG, PDF or SVG")
    figures.add_argument("runs", type=text, nargs="+", metavar="RUN_DIR", help="run folders with a flight.npz (each gets a figures/ folder)")
    figures.add_argument("--format", type=figure_formats, default=["png"], help="comma-separated formats among png, pdf, svg (default: png)")
    figures.add_argument("--dpi", type=bounded("MIN_DPI", "MAX_DPI", int, "quadadapt.results.figures"), default=200,
                         help="resolution of PNG output in dots per inch, 10 to 600 (default: 200)")
    figures.add_argument("--include-transient", action="store_true", help="let the y ranges include the first 0.5 s (left out by default)")
    figures.set_defaults(func=_cmd_figures)
    view = sub.add_parser("view", help="open one run's recording, or several runs compared in one Rerun viewer")
    view.add_argument("runs", type=text, nargs="+", metavar="RUN_DIR", help="run folders, sweep flight folders (summary only: shown by their final estimates) or a sweep's output folder (its flights)")
    view.add_argument("--serve", action="store_true", help="serve a web viewer instead of opening the native one")
    view.add_argument("--keep-serving", action="store_true", help="leave the viewer or server running when this command ends (default: stop it)")
    view.add_argument("--bind", type=text, default="127.0.0.1", help="address the viewer's servers bind to (default: 127.0.0.1, this machine only)")
    view.add_argument("--port", type=bounded(1, 65535, int), default=9876, help="gRPC port of the viewer (default: 9876)")
    view.add_argument("--web-port", type=bounded(1, 65535, int), default=9090, help="HTTP port of the web viewer with --serve (default: 9090)")
    view.add_argument("--include-transient", action="store_true", help="let the plots' y ranges include the first 0.5 s")
    view.add_argument("--save", type=text, metavar="FILE", help="write the recording that would be opened (one run's, or the comparison; .rrd) to FILE and open nothing")
    view.set_defaults(func=_cmd_view)
    replay = sub.add_parser("replay", help="replay a run in MuJoCo's passive viewer (needs a display)")
    replay.add_argument("run", type=text, metavar="RUN_DIR", help="run folder with model.xml and flight.npz")
    replay.add_argument("--speed", type=bounded("MIN_SPEED", "MAX_SPEED", float, _REPLAY), default=1.0,
                        help="flight seconds per wall second, 0.001 to 1000: 1 real time, 0.25 four times slower (default: 1)")
    replay.add_argument("--loop", action="store_true", help="start again at the end until the viewer is closed")
    replay.set_defaults(func=_cmd_replay)
    video = sub.add_parser("video", help="render a run to a video through MuJoCo's offscreen renderer (headless)")
    video.add_argument("run", type=text, metavar="RUN_DIR", help="run folder with model.xml and flight.npz")
    video.add_argument("--out", type=text, help="video file, .mp4 or .gif (also .mkv, .mov, .avi; default: RUN_DIR/flight.mp4)")
    video.add_argument("--fps", type=bounded("MIN_FPS", "MAX_FPS", float, _REPLAY), default=30.0,
                       help="frames per second of video, 0.1 to 240 (default: 30)")
    video.add_argument("--speed", type=bounded("MIN_SPEED", "MAX_SPEED", float, _REPLAY), default=1.0,
                       help="flight seconds per video second, 0.001 to 1000 (default: 1, real time)")
    video.add_argument("--width", type=bounded("MIN_SIZE_PX", "MAX_SIZE_PX", int, _REPLAY), default=640,
                       help="frame width in pixels, 16 to 4096 (default: 640)")
    video.add_argument("--height", type=bounded("MIN_SIZE_PX", "MAX_SIZE_PX", int, _REPLAY), default=480,
                       help="frame height in pixels, 16 to 4096 (default: 480)")
    video.add_argument("--frames", type=bounded(1, "MAX_FRAMES", int, _REPLAY),
                       help="stop after this many frames, at most 100000 (default: the whole flight; a video holds at "
                            "most 2e10 pixels in all)")
    video.set_defaults(func=_cmd_video)
    export = sub.add_parser("export", help="the flight log as a CSV or Parquet table")
    export.add_argument("run", type=text, metavar="RUN_DIR", help="run folder with a flight.npz")
    export.add_argument("--format", choices=("csv", "parquet"), default="csv", help="table format (parquet needs pyarrow; default: csv)")
    export.add_argument("--out", type=text, help="output file (default: RUN_DIR/flight.csv or flight.parquet)")
    export.set_defaults(func=_cmd_export)
    bench_help = ("what every scenario (and the campaigns) cost against plain MuJoCo stepping; the default (every "
                  "shipped scenario, both paths, 2 s each, 3 rounds) takes 1-2 minutes on 2 cores (more when they are busy)")
    bench = sub.add_parser("bench", help=bench_help, description=bench_help[0].upper() + bench_help[1:] + ".")
    bench.add_argument("scenarios", type=text, nargs="*", help="scenario files or names of shipped scenarios (default: every shipped "
                       "scenario); a path a flight cannot take is shown as refused, with its reason")
    bench.add_argument("--scenarios", type=text, dest="pick", metavar="A,B", help="the same as a comma-separated list")
    bench.add_argument("--duration", type=_bench_duration, default=DEFAULT_BENCH_DURATION_S,
                       help=f"seconds to fly each scenario, or 'own' for its own duration (default {DEFAULT_BENCH_DURATION_S:g}; "
                            "its events after that are left out, with a note)")
    bench.add_argument("--rounds", type=positive_int, default=3,
                       help="interleaved rounds of flights and floor (default 3); medians and spreads are over these")
    bench.add_argument("--paths", type=_bench_paths, default=("python", "compiled"), metavar="P,Q",
                       help="control paths to measure, comma-separated: python, compiled (default: both)")
    bench.add_argument("--benchmark", action="store_true",
                       help="also the benchmark campaign end to end ('quadadapt benchmark --quick', about a minute a "
                            "round) against mujoco.batch alone on the same steps")
    bench.add_argument("--sweep", type=text, help="also a cut of this sweep (a file, or the name of a shipped sweep) on mujoco.batch "
                                       "on each path and end to end, against the engine alone")
    bench.add_argument("--flights", type=positive_int, help="flights of --sweep to fly (default: its chunk size)")
    bench.add_argument("--sweep-duration", type=positive_float, help="fly the sweep's flights for this many seconds")
    bench.add_argument("--sweep-threads", type=positive_int, help="threads of the sweep's batches (default: the sweep's)")
    bench.add_argument("--campaigns", action="store_true",
                       help="--benchmark, and --sweep inertia-1000 --flights 300 --sweep-threads 1 (unless given): "
                            "several minutes a round")
    bench.add_argument("--json", type=text, default=str(Path("runs") / "bench.json"), metavar="FILE",
                       help="where to write the numbers, a .json file, checked before measuring (default: runs/bench.json)")
    bench.set_defaults(func=_cmd_bench)
    sweep = sub.add_parser("sweep", help="a campaign of flights on mujoco.batch, locally or on Dask")
    sweep.add_argument("sweep", type=text, help="sweep YAML file, or the name of a shipped sweep (see: quadadapt scenarios)")
    sweep.add_argument("--out", type=text, help="output folder (default: runs/sweep-<name>)")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--scheduler", type=text, help="address of a Dask scheduler")
    where.add_argument("--workers", type=int, help="start a local Dask cluster of N worker processes")
    sweep.add_argument("--allow-failures", action="store_true",
                       help="exit 0 even when some flights diverge or miss their expectations (default: exit 1)")
    sweep.add_argument("--full-logs", type=full_logs, default=[],
                       help="comma-separated flight numbers to also fly alone with a full run folder")
    sweep.set_defaults(func=_cmd_sweep)
    benchmark = sub.add_parser("benchmark", help="the online inertia-identification benchmark: a suite of cases x seeds, "
                                                 "every estimator on the same flights, a scoreboard")
    benchmark.add_argument("suite", type=text, nargs="?", help="suite file, or the name of a shipped suite (default: standard)")
    benchmark.add_argument("--estimators", type=text, help="comma-separated: suite entries' names, zoo types (rls, iv, ...), or "
                                                "module:Class / file.py:Class (default: the suite's list)")
    where = benchmark.add_mutually_exclusive_group()
    where.add_argument("--scheduler", type=text, help="address of a Dask scheduler")
    where.add_argument("--workers", type=int, help="start a local Dask cluster of N worker processes")
    benchmark.add_argument("--base", type=text, help="fly the suite on this scenario instead of its base: a scenario file or a shipped "
                                          "scenario's name (crazyflie-identify); sizes scale to its vehicle (the suite's scale:)")
    benchmark.add_argument("--quick", action="store_true", help="the suite's quick form (fewer seeds, shorter flights)")
    benchmark.add_argument("--out", type=text, help="output folder (default: runs/benchmark-<suite>[-quick]; with --base, "
                                          "runs/benchmark-<suite>-<base>[-quick])")
    benchmark.set_defaults(func=_cmd_benchmark)
    # identify-log: a real flight log through the estimators (the work: quadadapt/results/identify_log.py)
    identify_log = sub.add_parser("identify-log", help="identify the inertia from a recorded flight log (Crazyflie uSD, "
                                                       "CSV or Parquet) with the estimators and the offline fit")
    identify_log.add_argument("log", type=text, metavar="LOG", help="log file (Crazyflie uSD, PX4 ULog, or a CSV/Parquet table: see docs/real-flights.md), "
                                                         "or a shipped Crazyflie segment (log10_35_65, log15_55_90, log16_32_38, log16_45_49)")
    identify_log.add_argument("--vehicle", type=text, default="crazyflie2", help="vehicle whose models/<vehicle>/params.yaml gives the "
                                                                      "thrust curve, rotor geometry and motor lag (default: crazyflie2)")
    identify_log.add_argument("--segment", type=text, metavar="T0:T1", help="time slice of the log in its own clock, seconds (default: all)")
    identify_log.add_argument("--estimators", type=text, help="comma-separated: recommended (the preset), zoo types (rls, iv, ...), "
                                                   "module:Class, or a YAML file of scenario estimators: entries; the "
                                                   "row_std_nm of rls/iv/recommended follows the vehicle unless given "
                                                   "(default: recommended,rls,iv)")
    identify_log.add_argument("--motor-tau-s", type=bounded(0, 10), metavar="X",
                              help="first-order motor lag on the command, s (default: the vehicle's, 0.0716 for crazyflie2)")
    identify_log.add_argument("--out", type=text, help="run folder (default: runs/identify-log-<log name>)")

    def _identify_log(args: argparse.Namespace) -> int:
        from quadadapt.results.identify_log import command

        return command(args)

    identify_log.set_defaults(func=_identify_log)
    scenarios = sub.add_parser("scenarios", help="list the shipped scenarios and sweeps, one line each")
    scenarios.set_defaults(func=_cmd_scenarios)
    validate = sub.add_parser("validate", help="check scenario files without flying them")
    validate.add_argument("scenarios", type=text, nargs="+", metavar="FILE", help="scenario or sweep files, or names of shipped scenarios or sweeps")
    validate.set_defaults(func=_cmd_validate)
    schema = sub.add_parser("schema", help="print the JSON Schema of scenario files (or of sweep files with --sweep)")
    schema.add_argument("--sweep", action="store_true", help="the schema of sweep files instead")
    schema.set_defaults(func=_cmd_schema)
    return parser


def _on_sigterm(signum, frame) -> None:
    from quadadapt.errors import Interrupted
    from quadadapt.estimators.guard import note_signal

    from quadadapt.estimators.guard import dropped_here

    exc = Interrupted("SIGTERM", EXIT_SIGTERM)
    note_signal(exc)  # raised again by the flight's loop if it is lost here
    if not dropped_here(frame):
        raise exc


def _quiet_stdout() -> None:
    """After a closed pipe: point stdout at /dev/null, so that the interpreter's final flush of
    what is still buffered does not fail a second time (the message "Exception ignored ...")."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no real stdout (captured by a caller): nothing to flush there
        pass


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns its exit status. Output piped into a reader that stops early
    (``quadadapt schema | head``) ends the command quietly with :data:`EXIT_BROKEN_PIPE` (141,
    what a shell reports for a writer ended by SIGPIPE), whichever command and wherever the
    pipe closes, the interpreter's final flush included."""
    try:
        try:
            code = _main(argv)
        except SystemExit:  # --help, --version, argparse's errors: flush their output here too
            sys.stdout.flush()
            raise
        sys.stdout.flush()  # a pipe closed by the reader shows here, not at interpreter exit
        return code
    except BrokenPipeError:  # output piped into a reader that stopped early (e.g. head)
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:  # a Ctrl-C while the command starts (its imports), before _main's own
        print("interrupted (SIGINT)", file=sys.stderr)
        return EXIT_SIGINT


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    # MuJoCo's default warning handler appends to MUJOCO_LOG.TXT in the working directory; a
    # flight's warnings are in its MjData and summary already.
    import mujoco
    import numpy as np

    previous_warning = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    # A value that overflows (an estimate near the float range, a diverged log) is written as
    # inf/NaN, and null with a reason in summaries: numpy's multi-line RuntimeWarnings about it
    # would only clutter the one-line output this command promises.
    previous_np = np.seterr(all="ignore")
    previous = None
    if threading.current_thread() is threading.main_thread():
        # SIGTERM ends a command the way Ctrl-C does: cleanly, keeping what a flight has.
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return args.func(args)
    except BrokenPipeError:  # before ``except Exception``, which would re-raise it; main() handles it
        raise
    except QuadadaptError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted (SIGINT)", file=sys.stderr)
        return EXIT_SIGINT
    except Exception as exc:  # noqa: BLE001 - Interrupted, without importing the simulator here
        if type(exc).__name__ == "Interrupted":
            print(f"interrupted ({exc})", file=sys.stderr)
            return getattr(exc, "exit_code", EXIT_SIGTERM)
        raise
    finally:
        mujoco.set_mju_user_warning(previous_warning)
        np.seterr(**previous_np)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
