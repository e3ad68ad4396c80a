"""Regenerate the sample outputs in README.md from real runs, so that they cannot drift.

    python scripts/readme_samples.py           # rewrite the blocks in README.md
    python scripts/readme_samples.py --check   # exit 1 if README.md differs (wall times aside)

Each sample is a fenced block between ``<!-- sample: NAME -->`` and ``<!-- /sample -->`` in
README.md; NAME is a key of what :func:`samples` returns. The runs are flown into a temporary
folder (about 40 s on 2 cores).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from quadadapt.cli import main as cli  # noqa: E402


def _run(argv: list[str], root: Path) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        cli(argv)
    text = out.getvalue().replace(str(root) + "/", "runs/").replace(str(root), "runs")
    return f"$ quadadapt {' '.join(a.replace(str(root) + '/', 'runs/') for a in argv)}\n{text}"


def samples(root: Path) -> dict[str, str]:
    run, base = root / "identify", root / "identify-fixed-nominal"
    got = {"run": _run(["run", "identify", "--out", str(run)], root)}
    from quadadapt.assets import find_scenario
    from quadadapt.results.run_folder import run_scenario
    from quadadapt.scenario import load_scenario

    run_scenario(load_scenario(find_scenario("identify")).with_variant("fixed-nominal"), base)
    got["view"] = _run(["view", str(run), str(base), "--save", str(root / "comparison.rrd")], root)
    got["video"] = _run(["video", str(run), "--fps", "15", "--speed", "2", "--width", "480", "--height", "360"], root)
    got["export"] = _run(["export", str(run), "--format", "csv"], root)
    figures = _run(["figures", str(run), "--format", "png,pdf", "--dpi", "150"], root).splitlines()
    got["figures"] = "\n".join(figures[:4] + [f"... ({len(figures) - 4} more)"]) + "\n"
    got["sweep"] = _run(["sweep", "small", "--out", str(root / "sweep-small")], root)
    got["bench"] = _run(["bench", "identify", "payload-drop", "--duration", "2", "--rounds", "3",
                         "--json", str(root / "bench.json")], root)
    return got


# Lines whose numbers are timings: a bench table row, a throughput, a wall time.
_TIMED = re.compile(r"wall|sim-steps/s|^\S+\s+(python|compiled)\s+\d")


def _normal(text: str) -> str:
    """Wall-clock numbers vary from run to run: left out of --check."""
    return "\n".join(re.sub(r"\s*[\d.]+", " #", line) if _TIMED.search(line) else line
                     for line in text.splitlines())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="do not write; exit 1 if README.md is out of date")
    args = parser.parse_args()
    readme = REPO / "README.md"
    text = readme.read_text()
    with tempfile.TemporaryDirectory(prefix="quadadapt-samples-") as tmp:
        got = samples(Path(tmp))
    pattern = re.compile(r"(<!-- sample: (\w+) -->\n```\n)(.*?)(```\n<!-- /sample -->)", re.S)
    missing = set(got) - {m.group(2) for m in pattern.finditer(text)}
    if missing:
        print(f"README.md has no block for: {', '.join(sorted(missing))}", file=sys.stderr)
        return 1
    new = pattern.sub(lambda m: m.group(1) + got.get(m.group(2), m.group(3)) + m.group(4), text)
    if args.check:
        stale = _normal(new) != _normal(text)
        print("README.md samples are out of date" if stale else "README.md samples are up to date")
        return 1 if stale else 0
    readme.write_text(new)
    print(f"rewrote {len(got)} samples in {readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
