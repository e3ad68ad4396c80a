"""Regenerate the sample outputs in README.md and docs/*.md from real runs, so that they cannot drift.

    python scripts/readme_samples.py           # rewrite the sample blocks
    python scripts/readme_samples.py --check   # exit 1 if a page differs (wall times aside)
    python scripts/readme_samples.py --scoreboard runs/benchmark-standard/scoreboard.md [--check]
                                               # the benchmark tables, from a scoreboard

Each sample is a fenced block between ``<!-- sample: NAME -->`` and ``<!-- /sample -->`` in
README.md or a page of docs/; NAME is a key of what :func:`samples` returns, and every key has a
block somewhere (the same NAME may stand in several pages). The runs are flown into a temporary
folder (about 40 s on 2 cores; the real-flights sample adds about 30 s).

The estimator zoo's closed-loop table (docs/estimation.md) comes from the eight ``zoo-*`` scenarios
(30 s each, about 4 minutes): ``--zoo`` flies them and rewrites (or with ``--check`` compares) the
block between ``<!-- table: zoo -->`` and ``<!-- /table -->``; without it the block is left alone.

The benchmark's tables come from ``quadadapt benchmark`` (600 flights, about 6 minutes), too long
to fly here: a block between ``<!-- scoreboard: PART -->`` and ``<!-- /scoreboard -->`` is copied
from the ``scoreboard.md`` given with ``--scoreboard`` (PART ``overall``: its *Overall* table;
``tables``: everything below its heading; ``intervals``: its coverage table). Another suite's
blocks carry its name (``coverage-intervals``: ``quadadapt benchmark coverage``'s table, with
``--scoreboard runs/benchmark-coverage/scoreboard.md``). Without ``--scoreboard`` those blocks
are left alone.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from quadadapt.cli import build_parser, main as cli  # noqa: E402

SAMPLE = re.compile(r"(<!-- sample: ([\w-]+) -->\n```\n)(.*?)(```\n<!-- /sample -->)", re.S)
TABLE = re.compile(r"(<!-- table: ([\w-]+) -->\n)(.*?)(<!-- /table -->)", re.S)
SCOREBOARD = re.compile(r"(<!-- scoreboard: ([\w-]+) -->\n)(.*?)(<!-- /scoreboard -->)", re.S)


def pages() -> list[Path]:
    """The files whose blocks are kept: the README and every markdown page of the docs site."""
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def _run(argv: list[str], root: Path) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        cli(argv)
    text = out.getvalue().replace(str(root) + "/", "runs/").replace(str(root), "runs")
    text = text.replace(str(REPO) + "/", "./")  # where the shipped files are: the clone, as a reader's
    return f"$ quadadapt {' '.join(a.replace(str(root) + '/', 'runs/') for a in argv)}\n{text}"


def command_summary() -> str:
    """One usage line per command, from the parser (unwrapped; ``[-h]`` left out)."""
    parser = build_parser()
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "1000"  # argparse wraps at the terminal's width
    try:
        lines = [" ".join(sub.format_usage().removeprefix("usage: ").replace(" [-h]", "").split())
                 for sub in action.choices.values()]
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(lines + ["quadadapt --version"]) + "\n"


def samples(root: Path) -> dict[str, str]:
    run, base = root / "identify", root / "identify-fixed-nominal"
    got = {"run": _run(["run", "identify", "--out", str(run)], root)}
    from quadadapt.assets import find_scenario
    from quadadapt.results.run_folder import run_scenario
    from quadadapt.config import load_scenario

    run_scenario(load_scenario(find_scenario("identify")).with_variant("fixed-nominal"), base)
    got["commands"] = command_summary()
    flown = _run(["run", "identify", "--out", str(root / "baselines" / "identify"), "--baselines"], root).splitlines()
    got["baselines"] = "\n".join(["$ quadadapt run identify --baselines", "..."]
                                 + flown[flown.index("tracking by controller variant"):]) + "\n"
    got["scenarios"] = _run(["scenarios"], root)
    got["view"] = _run(["view", str(run), str(base), "--save", str(root / "comparison.rrd")], root)
    got["video"] = _run(["video", str(run), "--fps", "15", "--speed", "2", "--width", "480", "--height", "360"], root)
    got["export"] = _run(["export", str(run), "--format", "csv"], root)
    figures = _run(["figures", str(run), "--format", "png,pdf", "--dpi", "150"], root).splitlines()
    got["figures"] = "\n".join(figures[:4] + [f"... ({len(figures) - 4} more)"]) + "\n"
    got["sweep"] = _run(["sweep", "small", "--out", str(root / "sweep-small")], root)
    got["bench"] = _run(["bench", "identify", "payload-drop", "--duration", "2", "--rounds", "3",
                         "--json", str(root / "bench.json")], root)
    # The README's Real flights section and docs/real-flights.md (about 30 s: 35 s of log, sim vs real).
    got["real-flights"] = _run(["identify-log", "log15_55_90", "--out", str(root / "log15")], root)
    return got


def scoreboard_parts(text: str) -> dict[str, str]:
    """The parts of a ``scoreboard.md`` that pages copy: ``overall`` (the *Overall* table),
    ``intervals`` (the 95 % interval coverage table, where there is one) and ``tables``
    (everything below the heading line). The standard suite's parts go by these names; another
    suite's (the heading's ``suite NAME``) by ``NAME-overall``, ``NAME-intervals``,
    ``NAME-tables``, so that each board rewrites only its own blocks."""
    heading = text.split("\n", 1)[0] if text.startswith("#") else ""
    body = text.split("\n", 1)[1].lstrip("\n") if text.startswith("#") else text
    match = re.search(r"\*\*Overall[^\n]*\*\*\n\n((?:\|[^\n]*\n)+)", body)
    if match is None:
        raise ValueError("no **Overall** table in the scoreboard")
    parts = {"overall": match.group(1), "tables": body.rstrip("\n") + "\n"}
    intervals = re.search(r"\*\*95 % interval coverage[^\n]*\*\*\n\n((?:\|[^\n]*\n)+)", body)
    if intervals is not None:
        parts["intervals"] = intervals.group(1)
    suite = re.search(r"suite (\S+)", heading)
    name = suite.group(1) if suite else "standard"
    if name == "standard":
        return parts
    return {f"{name}-{k}": v for k, v in parts.items()}


def part_suite(part: str) -> str:
    """The suite a scoreboard block's part belongs to: ``NAME-part``'s NAME, else the standard suite."""
    return part.rsplit("-", 1)[0] if "-" in part else "standard"


# The zoo scenarios in the table's order, with what the row's label adds to the name.
ZOO_ROWS = [("zoo-identify", ""), ("zoo-figure8", ""), ("zoo-lissajous", ""), ("zoo-helix", ""),
            ("zoo-circle-yaw", ""), ("zoo-com-offset", " (1 cm; `bias: true`)"),
            ("zoo-products", " (5 % of Ix; `products: true`)"), ("zoo-lag40", " (40 ms lag)")]
ZOO_COLUMNS = ["rls", "iv", "drem", "composite"]


def zoo_table() -> str:
    """The closed-loop zoo table: per scenario the worst |error| over the three axes after the
    flight, in %, of the offline fit, the control-role estimator and each shadow type."""
    from quadadapt import build_summary, fly, load_scenario

    def worst(errors) -> str:
        return f"{max(abs(e) for e in errors):.2f}"

    lines = ["| scenario | offline fit | control role | " + " | ".join(ZOO_COLUMNS) + " |",
             "|---|---|---|" + "---|" * len(ZOO_COLUMNS)]
    for name, label in ZOO_ROWS:
        summary = build_summary(fly(load_scenario(name)))
        estimators = summary["estimators"]
        (control,) = [k for k, v in estimators.items() if v["role"] == "control"]
        cells = [worst(summary["offline_inertia_error_pct"]), f"{control}: {worst(estimators[control]['error_pct'])}"]
        cells += [worst(estimators[c]["error_pct"]) for c in ZOO_COLUMNS]
        lines.append(f"| {name}{label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# Lines whose numbers are timings: a bench table row, a throughput, a wall time.
_TIMED = re.compile(r"wall|sim-steps/s|^\S+\s+(python|compiled)\s+\d")


def _normal(text: str) -> str:
    """Wall-clock numbers vary from run to run: left out of --check."""
    return "\n".join(re.sub(r"\s*[\d.]+", " #", line) if _TIMED.search(line) else line
                     for line in text.splitlines())


def rewrite(text: str, got: dict[str, str], board: dict[str, str] | None, tables: dict[str, str] | None = None) -> str:
    """``text`` with every sample block (given ``board``, every scoreboard block; given ``tables``,
    every table block) rewritten."""
    text = SAMPLE.sub(lambda m: m.group(1) + got.get(m.group(2), m.group(3)) + m.group(4), text)
    if tables is not None:
        text = TABLE.sub(lambda m: m.group(1) + tables.get(m.group(2), m.group(3)) + m.group(4), text)
    if board is not None:
        suites = {part_suite(k) for k in board}

        def part(m: re.Match) -> str:
            name = m.group(2)
            if name not in board:
                if part_suite(name) not in suites:
                    return m.group(0)  # another suite's block: that suite's scoreboard writes it
                raise ValueError(f"unknown scoreboard part {name!r} (known: {', '.join(board)})")
            return m.group(1) + board[name] + m.group(4)

        text = SCOREBOARD.sub(part, text)
    return text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="do not write; exit 1 if a page is out of date")
    parser.add_argument("--scoreboard", type=Path, metavar="FILE",
                        help="a benchmark's scoreboard.md: copy (or with --check, compare) the scoreboard blocks; "
                             "the sample runs are then not flown")
    parser.add_argument("--zoo", action="store_true",
                        help="fly the eight zoo-* scenarios (about 4 minutes) and rewrite (or check) the zoo table; "
                             "the sample runs are then not flown")
    args = parser.parse_args()
    texts = {p: p.read_text(encoding="utf-8") for p in pages()}
    board = tables = None
    if args.zoo:
        tables = {"zoo": zoo_table()}
        got = {}
    elif args.scoreboard is not None:
        try:
            board = scoreboard_parts(args.scoreboard.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            print(f"error: --scoreboard {args.scoreboard}: {exc}", file=sys.stderr)
            return 2
        got: dict[str, str] = {}
    else:
        with tempfile.TemporaryDirectory(prefix="quadadapt-samples-") as tmp:
            got = samples(Path(tmp))
        found = {m.group(2) for t in texts.values() for m in SAMPLE.finditer(t)}
        if set(got) - found:
            print(f"no page has a block for: {', '.join(sorted(set(got) - found))}", file=sys.stderr)
            return 1
        if found - set(got):
            print(f"blocks that no sample fills: {', '.join(sorted(found - set(got)))}", file=sys.stderr)
            return 1
    stale = []
    for path, text in texts.items():
        new = rewrite(text, got, board, tables)
        if _normal(new) != _normal(text):
            stale.append(path.relative_to(REPO))
            if not args.check:
                path.write_text(new, encoding="utf-8")
    what = "zoo table" if tables is not None else "scoreboard tables" if board is not None else "samples"
    if args.check:
        print(f"{what}: out of date in {', '.join(map(str, stale))}" if stale else f"{what}: up to date")
        return 1 if stale else 0
    print(f"rewrote the {what} in {len(stale)} file(s)" + (f": {', '.join(map(str, stale))}" if stale else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
