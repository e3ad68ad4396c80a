"""Command line: ``quadadapt run | validate | compare | figures``.

Exit codes: 0 the scenario's expectations hold (or every file is valid), 1 they do not,
2 bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

from quadadapt.errors import QuadadaptError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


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


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors: one line and exit 2
        self.exit(EXIT_BAD_INPUT, f"error: {message}\n")


def _cmd_run(args: argparse.Namespace) -> int:
    from quadadapt.assets import find_scenario
    from quadadapt.results.run_folder import RECORDING, run_scenario
    from quadadapt.scenario import load_scenario
    from quadadapt.results.summary import format_table

    scenario = load_scenario(find_scenario(args.scenario))
    for warning in scenario.stability_warnings():
        print(f"warning: {warning}", file=sys.stderr)
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    print(f"flying {scenario.name}: {scenario.simulation.duration_s:g} s, {scenario.rotors.mode} rotors, "
          f"{scenario.simulation.integrator} at {scenario.simulation.timestep_s:g} s, control {scenario.simulation.control_rate_hz:g} Hz",
          flush=True)
    duration = scenario.simulation.duration_s

    def progress(t_s: float) -> None:
        sys.stderr.write(f"\r  t = {t_s:6.1f} / {duration:g} s")
        sys.stderr.flush()

    summary = run_scenario(scenario, out, progress if sys.stderr.isatty() else None)
    if sys.stderr.isatty():
        sys.stderr.write("\r" + " " * 30 + "\r")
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
            base = run_scenario(scenario.with_variant(variant), folder)
            print(f"baseline {variant}: position RMSE {base['position_rmse_m']:.4f} m, {base['status']} -> {folder}")
            folders.append(str(folder))
        print(render(compare(folders), "table"), end="")
    if recording and (args.spawn or args.serve):
        viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
        command = [viewer, recording] if args.spawn else [viewer, "--serve-web", recording]
        subprocess.Popen(command)
    return EXIT_OK if passed else EXIT_FAILED


def _cmd_compare(args: argparse.Namespace) -> int:
    from quadadapt.results.compare import compare, render

    print(render(compare(args.runs), args.format), end="")
    return EXIT_OK


def _cmd_figures(args: argparse.Namespace) -> int:
    from quadadapt.results.figures import make_figures

    manifest = make_figures(args.run)
    for name, entry in manifest["figures"].items():
        print(f"{Path(args.run) / 'figures' / entry['file']}")
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    from quadadapt.campaign.bench import format_bench, run_bench, write_bench
    from quadadapt.scenario import load_scenario

    from quadadapt.assets import find_scenario, shipped_scenarios

    paths = args.scenarios or [str(p) for p in shipped_scenarios().values()]
    scenarios = [load_scenario(find_scenario(p)) for p in paths]
    report = run_bench(scenarios, args.duration, args.rounds, args.path, args.sweep, args.flights, args.sweep_duration)
    print(format_bench(report))
    write_bench(report, args.json)
    print(f"written: {args.json}")
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from quadadapt.results.run_folder import run_scenario
    from quadadapt.campaign.sweep import Sweep, dask_client, run_sweep

    sweep = Sweep(args.sweep)
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{sweep.name}"
    distributed = args.scheduler is not None or args.workers is not None
    print(f"sweep {sweep.name}: {len(sweep.flights)} flights in {len(sweep.chunks())} chunks of up to {sweep.chunk_size}"
          + (" on Dask" if distributed else ""), flush=True)
    client = dask_client(args.scheduler, args.workers) if distributed else None
    try:
        info = run_sweep(sweep, out, client=client)
    finally:
        if client is not None:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None:
                cluster.close()
    print(f"{info['flights']} flights in {info['wall_time_s']:.1f} s wall; statuses {info['statuses']}")
    print(f"throughput {info['sim_steps_per_s'] / 1e6:.3f} M sim-steps/s ({info['control_path']} control path); "
          f"engine batch alone {info['engine_sim_steps_per_s'] / 1e6:.3f} M sim-steps/s, measured beside each chunk; "
          f"fraction {100 * info['fraction_of_engine_throughput']:.0f} % (median over chunks), "
          f"{info['threads']} batch thread(s)")
    for i in args.full_logs:
        if not 0 <= i < len(sweep.flights):
            raise QuadadaptError(f"--full-logs: no flight {i} (the sweep has {len(sweep.flights)})")
        run_scenario(sweep.scenarios[i], out / "flights" / f"{i:05d}")
        print(f"full log of flight {i}: {out / 'flights' / f'{i:05d}'}")
    print(f"results: {out / 'results.csv'}")
    return EXIT_OK


def _cmd_validate(args: argparse.Namespace) -> int:
    from quadadapt.scenario import load_scenario

    from quadadapt.campaign.sweep import Sweep, is_sweep_file

    from quadadapt.assets import find_scenario

    worst = EXIT_OK
    for name in args.scenarios:
        path = find_scenario(name)
        try:
            if is_sweep_file(path):
                sweep = Sweep(path)
                print(f"ok: {path} (sweep {sweep.name}, {len(sweep.flights)} flights)")
                continue
            scenario = load_scenario(path)
        except QuadadaptError as exc:
            print(f"error: {exc}", file=sys.stderr)
            worst = EXIT_BAD_INPUT
            continue
        for warning in scenario.stability_warnings():
            print(f"warning: {path}: {warning}", file=sys.stderr)
        print(f"ok: {path} ({scenario.name})")
    return worst


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from quadadapt.assets import describe_shipped, scenario_dir

    rows = describe_shipped()
    width = max(len(name) for name, _ in rows)
    for name, text in rows:
        print(f"{name:<{width}}  {text}")
    print(f"(in {scenario_dir()}; fly one with: quadadapt run NAME)")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="quadadapt", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="fly a scenario and write a run folder")
    run.add_argument("scenario", help="scenario YAML file, or the name of a shipped scenario (see: quadadapt scenarios)")
    run.add_argument("--out", help="run folder (default: runs/<scenario name>)")
    viewer = run.add_mutually_exclusive_group()
    viewer.add_argument("--spawn", action="store_true", help="open the recording in a Rerun viewer afterwards")
    viewer.add_argument("--serve", action="store_true", help="serve the recording to a web viewer afterwards")
    run.add_argument("--baselines", action="store_true",
                     help="also fly the fixed-nominal and fixed-true baselines into OUT-fixed-nominal and OUT-fixed-true, and compare")
    run.set_defaults(func=_cmd_run)
    cmp = sub.add_parser("compare", help="estimated against true inertia across run folders")
    cmp.add_argument("runs", nargs="+", metavar="RUN_DIR")
    cmp.add_argument("--format", choices=("table", "markdown", "json"), default="table")
    cmp.set_defaults(func=_cmd_compare)
    figures = sub.add_parser("figures", help="PNG figures (the paper's Figs. 1-8 and the inertia) from a run folder")
    figures.add_argument("run", metavar="RUN_DIR")
    figures.set_defaults(func=_cmd_figures)
    bench = sub.add_parser("bench", help="closed-loop cost against plain MuJoCo stepping")
    bench.add_argument("scenarios", nargs="*", help="scenario files (default: every shipped scenario)")
    bench.add_argument("--duration", type=positive_float, help="fly each for this many seconds instead of its own duration")
    bench.add_argument("--rounds", type=positive_int, default=3,
                       help="interleaved rounds of floor and flights (default 3); medians and spreads are over these")
    bench.add_argument("--path", choices=("both", "python", "compiled"), default="both",
                       help="which control path(s) to measure (default both)")
    bench.add_argument("--sweep", help="also measure a chunk of this sweep on mujoco.batch against the engine alone")
    bench.add_argument("--flights", type=positive_int, help="flights of --sweep to fly (default: its chunk size)")
    bench.add_argument("--sweep-duration", type=positive_float, help="fly the sweep's flights for this many seconds")
    bench.add_argument("--json", default="bench.json", help="where to write the numbers (default bench.json)")
    bench.set_defaults(func=_cmd_bench)
    sweep = sub.add_parser("sweep", help="a campaign of flights on mujoco.batch, locally or on Dask")
    sweep.add_argument("sweep", help="sweep YAML file")
    sweep.add_argument("--out", help="output folder (default: runs/sweep-<name>)")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a Dask scheduler")
    where.add_argument("--workers", type=int, help="start a local Dask cluster of N worker processes")
    sweep.add_argument("--full-logs", type=lambda v: [int(x) for x in v.split(",") if x], default=[],
                       help="comma-separated flight numbers to also fly alone with a full run folder")
    sweep.set_defaults(func=_cmd_sweep)
    scenarios = sub.add_parser("scenarios", help="list the shipped scenarios, one line each")
    scenarios.set_defaults(func=_cmd_scenarios)
    validate = sub.add_parser("validate", help="check scenario files without flying them")
    validate.add_argument("scenarios", nargs="+")
    validate.set_defaults(func=_cmd_validate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except QuadadaptError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # output piped into a reader that stopped early (e.g. head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
