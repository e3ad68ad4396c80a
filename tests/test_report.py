"""The benchmark's report.html (self-contained, the headline, sortable tables with every estimator
and case, the heat map embedded; written without matplotlib too), ``quadadapt view`` of a
benchmark folder grouped by case, and the scoreboard unchanged by how the campaign draws its
figures. One tiny suite (2 cases x 2 seeds, 0.3 s flights) flown once for the module."""

from __future__ import annotations

import base64
import contextlib
import io
import json
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest
import yaml

from quadadapt.cli import main

SUITE = {
    "name": "tiny-report",
    "base": {"vehicle": {"perturbation": {"inertia_scale": [1.4, 1.3, 0.7]}},
             "controller": {"alpha": 80.0, "gamma1": 30.0, "gamma2": 0.1},
             "simulation": {"integrator": "rk4", "timestep_s": 0.0005, "control_rate_hz": 1000, "duration_s": 0.3},
             "logging": {"rate_hz": 100}},
    "paths": {"lissajous": {"trajectory": {"type": "lissajous", "center_m": [0, 0, 1], "amplitude_m": [1.0, 0.6, 0.2],
                                           "frequency_hz": [0.2, 0.4, 0.3]}}},
    "conditions": {"ideal": {"rotors": {"mode": "ideal"}},
                   "lag-drop": {"rotors": {"mode": "limited", "tau_m_s": 0.02},
                                "events": [{"type": "payload", "t_s": 0.0, "action": "attach", "mass_kg": 0.1,
                                            "inertia_kg_m2": [0.0015, 0.0015, 0.0005]},
                                           {"type": "payload", "t_s": 0.15, "action": "drop", "mass_kg": 0.1,
                                            "inertia_kg_m2": [0.0015, 0.0015, 0.0005]}]}},
    "seeds": {"count": 2},
    "estimators": [{"type": "rls"}, {"type": "iv"}],
}
CASES = ("lissajous/ideal", "lissajous/lag-drop")
ESTIMATORS = ("paper", "rls", "iv")


class _Page(HTMLParser):
    """What a test needs of the page: tags with their attributes, the tables' header and first-column texts."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.tables: dict[str, dict[str, list[str]]] = {}
        self._table: str | None = None
        self._cell: str | None = None
        self._text = ""
        self._col = 0
        self.text = ""

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "table":
            self._table = a.get("id", "")
            self.tables[self._table] = {"headers": [], "first": [], "classes": (a.get("class") or "").split()}
        elif tag == "tr":
            self._col = 0
        elif tag in ("th", "td") and self._table is not None:
            self._cell, self._text = tag, ""

    def handle_endtag(self, tag):
        if tag in ("th", "td") and self._cell == tag and self._table is not None:
            t = self.tables[self._table]
            if tag == "th":
                t["headers"].append(self._text.strip())
            elif self._col == 0:
                t["first"].append(self._text.strip())
            self._col += 1
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        self.text += data
        if self._cell is not None:
            self._text += data


def _page(path: Path) -> tuple[str, _Page]:
    text = path.read_text(encoding="utf-8")
    page = _Page()
    page.feed(text)
    return text, page


def _cli(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The tiny suite flown once through the command line: (its folder, the suite file)."""
    root = tmp_path_factory.mktemp("report")
    suite = root / "suite.yaml"
    suite.write_text(yaml.safe_dump(SUITE))
    code, printed, err = _cli("benchmark", str(suite), "--out", str(root / "bench"))
    assert code == 0, err
    return root / "bench", suite


# ---------------------------------------------------------------------------- report.html
def test_the_report_is_self_contained(flown):
    folder, _ = flown
    text, page = _page(folder / "report.html")
    for tag, a in page.tags:
        for attr in ("src", "href"):
            if attr not in a:
                continue
            value = a[attr] or ""
            assert not re.match(r"\s*(https?:)?//", value), (tag, attr, value[:80])  # nothing fetched from a network
            if attr == "src":
                assert value.startswith("data:"), (tag, value[:80])  # every image inline
            if attr == "href":
                assert value.startswith("#"), value  # links only within the page
        assert tag not in ("link", "iframe", "object", "embed"), tag
        if tag == "script":
            assert "src" not in a  # the sorting script is inline
    assert not re.search(r"url\(\s*['\"]?https?:", text) and "@import" not in text


def test_the_report_opens_with_the_headline_and_embeds_the_heatmap(flown):
    folder, _ = flown
    text, page = _page(folder / "report.html")
    board = json.loads((folder / "scoreboard.json").read_text())
    headline, figures, tables = (text.index(f'<section id="{s}"') for s in ("headline", "figures", "tables"))
    assert headline < figures < tables  # the headline first, then the figures, then the tables
    assert "Recommended:" in text[headline:figures]
    overall = page.tables["overall"]
    assert overall["first"] == list(ESTIMATORS)
    by_condition = page.tables["best-per-condition"]
    assert by_condition["first"] == ["ideal", "lag-drop"]
    # the overall row's numbers are the scoreboard's
    for name in ESTIMATORS:
        o = board["overall"][name]
        assert f"{o['cases_within_2pct']}/{o['cases_scored']}" in text[headline:figures]
    # the heat map and the error panels embedded: the same bytes as the files in figures/
    imgs = {a.get("alt"): a["src"] for tag, a in page.tags if tag == "img"}
    for name in ("heatmap.png", "errors.png"):
        data = imgs[name]
        assert data.startswith("data:image/png;base64,")
        assert base64.b64decode(data.split(",", 1)[1]) == (folder / "figures" / name).read_bytes()
    assert text.index('alt="heatmap.png"') < text.index('alt="errors.png"')


def test_the_tables_are_sortable_with_every_estimator_and_case(flown):
    folder, _ = flown
    text, page = _page(folder / "report.html")
    for table_id in ("final-error-table", "time-table", "tracking-table", "reconvergence-table"):
        t = page.tables[table_id]
        assert "sortable" in t["classes"], table_id
        if table_id != "tracking-table":
            assert all(n in t["headers"] for n in ESTIMATORS), (table_id, t["headers"])
        if table_id == "reconvergence-table":
            assert set(t["first"]) == {"lissajous/lag-drop"}  # only the case with events
        else:
            assert t["first"] == list(CASES), (table_id, t["first"])
    coverage = page.tables["coverage-table"]
    assert {"rls", "iv"} <= set(coverage["headers"]) and coverage["first"] == list(CASES)
    # the inline script sorts on a click of a header, by the cells' numbers
    script = text[text.index("<script>"):text.index("</script>")]
    assert "addEventListener('click'" in script and "data-v" in script
    # every number cell of the final-error table carries its sort key
    board = json.loads((folder / "scoreboard.json").read_text())
    w = board["cases"]["lissajous/ideal"]["estimators"]["rls"]["final_error_pct"]["worst_median"]
    assert f'data-v="{w!r}"' in text


def test_without_matplotlib_the_report_is_written_with_the_tables_and_one_line(tmp_path, monkeypatch):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib: ImportError
    raw = {**SUITE, "conditions": {"ideal": SUITE["conditions"]["ideal"]}, "seeds": {"count": 1}}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(raw))
    code, _, err = _cli("benchmark", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "b"))
    assert code == 0, err
    assert "pip install 'quadadapt[figures]'" in err
    text, page = _page(tmp_path / "b" / "report.html")
    assert not [a for tag, a in page.tags if tag == "img"]
    notes = [line for line in text.splitlines() if "pip install" in line]
    assert len(notes) == 1 and 'class="note"' in notes[0] and "matplotlib is not installed" in notes[0]
    assert page.tables["final-error-table"]["first"] == ["lissajous/ideal"]
    assert page.tables["overall"]["first"] == list(ESTIMATORS)


def test_the_report_is_replaced_whole_and_no_temporary_is_left(flown):
    folder, _ = flown
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".") and p.name != ".quadadapt"]


# ---------------------------------------------------------------------------- view of a benchmark folder
def test_view_of_a_benchmark_folder_groups_its_flights_by_case(flown, tmp_path):
    from rerun.chunk import RrdReader

    folder, _ = flown
    rrd = tmp_path / "bench.rrd"
    code, printed, err = _cli("view", str(folder), "--save", str(rrd))
    assert code == 0, err
    assert "grouped by case" in err and "baseline" in err
    labels = [line.split()[0] + " " + line.split()[1] for line in printed.splitlines()[1:] if line.startswith("lissajous/")]
    assert labels == ["lissajous/ideal s0", "lissajous/ideal s1", "lissajous/lag-drop s0", "lissajous/lag-drop s1"]
    entities = {str(c.entity_path) for c in RrdReader(str(rrd)).stream()}
    finals = sorted(e for e in entities if e.startswith("/compare/inertia/Ix/") and e.endswith("/final"))
    # the viewer's tree: inertia axis -> case -> seed
    assert finals == [f"/compare/inertia/Ix/lissajous--{c}/s{s}/final" for c in ("ideal", "lag-drop") for s in (0, 1)]
    assert not [e for e in entities if "fixed" in e]  # the baseline's flights are left out


def test_a_benchmark_folder_shows_the_first_seeds_of_every_case_when_it_has_many(flown, monkeypatch):
    from quadadapt.results import view

    folder, _ = flown
    monkeypatch.setattr(view, "MAX_BENCHMARK_FLIGHTS", 2)
    folders, notes = view.expand_run_dirs([folder])
    assert [f.name for f in folders] == ["lissajous-ideal-s0", "lissajous-lag-drop-s0"]
    assert "2 of 4 flights" in notes[0] and "first 1 seeds" in notes[0]
    # a sweep's output folder is not taken for a benchmark
    assert view.benchmark_flights(folder / "flights") is None


# ---------------------------------------------------------------------------- the scoreboard, unchanged
def test_the_scoreboard_does_not_depend_on_figures_or_report(flown, tmp_path):
    """The scores come from the flights alone: flown again without figures they are the same,
    and recomputed from the flights' summaries they are what scoreboard.json holds."""
    from quadadapt.campaign.benchmark import load_suite, run_benchmark

    folder, suite_path = flown
    written = json.loads((folder / "scoreboard.json").read_text())
    again = run_benchmark(load_suite(str(suite_path)), tmp_path / "again", progress=False, make_figures=False)
    again = json.loads(json.dumps({k: v for k, v in again.items()}))
    for board in (written, again):
        board.pop("run")
    assert again == written
    assert (tmp_path / "again" / "report.html").is_file()  # the report comes without figures too


def test_two_benchmarks_with_the_same_cases_are_told_apart(flown, tmp_path):
    import shutil

    from quadadapt.results.view import load_runs

    folder, _ = flown
    other = tmp_path / "other"
    shutil.copytree(folder, other)
    runs = load_runs([folder, other])
    labels, slugs = [r.label for r in runs], [r.slug for r in runs]
    assert len(set(labels)) == len(labels) == 8 and len(set(slugs)) == 8
    assert labels[0] == "bench: lissajous/ideal s0" and labels[4] == "other: lissajous/ideal s0"
    assert slugs[4] == "other/lissajous--ideal/s0"
    twice = load_runs([folder, folder])  # one folder named twice: numbered
    assert len({r.slug for r in twice}) == 8


# ---------------------------------------------------------------------------- progress after the flying
def test_the_steps_after_the_flying_show_a_bar_on_a_terminal_only(monkeypatch):
    from quadadapt.campaign import benchmark

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    for stream, shown in ((Terminal(), True), (io.StringIO(), False)):
        monkeypatch.setattr(sys, "stderr", stream)
        bar = benchmark.StageBar(True)
        for step in benchmark.StageBar.STEPS:
            bar.start(step)
        bar.close()
        assert set(bar.times) == set(benchmark.StageBar.STEPS) and all(t >= 0 for t in bar.times.values())
        assert ("benchmark: report" in stream.getvalue()) is shown, stream.getvalue()


def test_the_command_prints_each_steps_wall_time(flown):
    folder, suite = flown
    code, printed, err = _cli("benchmark", str(suite), "--out", str(folder))  # replaces its own folder
    assert code == 0, err
    last = printed.strip().splitlines()[-1]
    for step in ("flying", "scores", "flight folders", "figures", "report"):
        assert re.search(rf"{step} \d+\.\d s", last), last
    assert str(folder / "report.html") in last
    assert "steps |" not in err  # piped: no bar
