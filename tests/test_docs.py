"""The docs site builds with warnings as errors, its generated references are complete, and the
README's links lead somewhere.

- ``mkdocs build --strict`` into a temporary folder (a broken link between pages, a page missing
  from the nav, a bad anchor or a failing hook fails the build);
- the generated parts (docs/hooks.py) hold every key of the scenario and sweep schemas, every
  command and option of the parser and every public name of ``quadadapt``;
- every relative link and picture of README.md points at a file of the repository;
- the benchmark tables copied from a scoreboard (scripts/readme_samples.py ``--scoreboard``) are
  copied right, and the README's copy is the docs page's.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


hooks = _load(REPO / "docs" / "hooks.py", "quadadapt_docs_hooks")
samples = _load(REPO / "scripts" / "readme_samples.py", "quadadapt_readme_samples")


# ---------------------------------------------------------------------------- the build
@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("material") is None:
        pytest.skip("mkdocs and mkdocs-material are not installed (pip install -e '.[docs]'; the test extra has them)")
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(REPO / "mkdocs.yml"),
                           "--site-dir", str(out)], capture_output=True, text=True, cwd=REPO, timeout=300,
                          env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    return out


def _page(site: Path, name: str) -> str:
    return (site / name / "index.html").read_text(encoding="utf-8")


def test_the_site_builds_strict_with_every_page(site):
    nav = {p.stem for p in (REPO / "docs").glob("*.md")}
    built = {p.parent.name for p in site.glob("*/index.html")} | {"index"}
    assert nav <= built, f"pages not built: {nav - built}"
    assert not (site / "hooks.py").exists()  # the hook is code, not a page's file


def test_the_built_cli_page_has_every_command_and_option(site):
    html = _page(site, "cli")
    for name, sub in hooks._subparsers(_parser()).items():
        assert f'id="quadadapt-{name}"' in html, name
        for action in sub._actions:
            for flag in action.option_strings:
                assert flag in html, f"{name} {flag}"


def test_the_built_api_page_documents_every_public_name(site):
    import quadadapt

    html = _page(site, "api")
    for name in quadadapt.__all__:
        assert re.search(rf'id="[\w.]*\b{name}"', html), name
    assert "Base class of an online inertia estimator" in html  # a docstring, rendered
    assert not re.search(r":(meth|class|attr|func|mod):<code>", html)  # Sphinx roles read as plain code
    assert hooks.plain_roles(":class:<code>~quadadapt.X</code>") == "<code>quadadapt.X</code>"


def test_the_built_scenarios_page_has_the_field_reference(site):
    html = _page(site, "scenarios")
    assert "noise_density_rad_s_sqrt_hz" in html and "inertia_scale" in html and "chunk_size" in html


# ---------------------------------------------------------------------------- the generators
def _parser():
    from quadadapt.cli import build_parser

    return build_parser()


def _all_keys(schema: dict, inline: bool = False) -> set[str]:
    """Every property name of every object in the schema (its $defs included): those of a section
    (a table row each), or with ``inline`` those inside a free mapping's entries (a sweep's
    ``vary: {KEY: {uniform: {low, high}}}``, written out in the mapping's row)."""
    keys: set[str] = set()

    def walk(node, within: bool = False):
        if isinstance(node, dict):
            if within == inline:
                keys.update(node.get("properties", {}))
            for key, value in node.items():
                walk(value, within or key == "additionalProperties")
        elif isinstance(node, list):
            for value in node:
                walk(value, within)

    walk(schema)
    return keys


@pytest.mark.parametrize("which", ["scenario", "sweep"])
def test_the_field_reference_has_every_key_of_the_schema(which):
    from quadadapt.config import scenario_json_schema
    from quadadapt.config.sweepfile import sweep_json_schema

    schema = scenario_json_schema() if which == "scenario" else sweep_json_schema()
    text = hooks.schema_reference(schema, "top level")
    rows = set(re.findall(r"^\| `([^`]+)` \|", text, re.M))
    assert _all_keys(schema) <= rows, f"keys missing: {_all_keys(schema) - rows}"
    assert all(re.search(rf"\b{k}\b", text) for k in _all_keys(schema, inline=True))
    # every table is a well-formed markdown table: each row has as many cells as its header
    for table in re.findall(r"(?:^\|.*\|\n)+", text, re.M):
        lines = table.splitlines()
        width = len(re.split(r"(?<!\\)\|", lines[0]))
        assert all(len(re.split(r"(?<!\\)\|", line)) == width for line in lines), table


def test_the_field_reference_says_bounds_choices_and_defaults():
    schema = {"type": "object", "$defs": {
        "Inner": {"type": "object", "title": "Inner", "description": "An ``inner`` part.",
                  "properties": {"gain": {"type": "number", "exclusiveMinimum": 0, "maximum": 1e6, "default": 2.5}}}},
        "properties": {
            "mode": {"enum": ["ideal", "limited"], "default": "limited"},
            "inner": {"anyOf": [{"$ref": "#/$defs/Inner"}, {"type": "null"}]},
            "base": {"type": "string"}},
        "required": ["base"]}
    text = hooks.schema_reference(schema, "top level")
    assert "| `mode` | `ideal` \\| `limited` | `\"limited\"` |" in text
    assert "### `inner`\n\nAn `inner` part." in text
    assert "| `gain` | number > 0, ≤ 1e6 | `2.5` |" in text
    assert "| `base` | text | required |" in text


def test_the_cli_reference_has_every_command_option_and_choice():
    text = hooks.cli_reference()
    for name, sub in hooks._subparsers(_parser()).items():
        assert f"## quadadapt {name}\n" in text and f"(#quadadapt-{name})" in text
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            shown = action.option_strings[-1] if action.option_strings else (action.metavar or action.dest)
            assert f"`{shown}" in text, f"{name}: {shown}"
            for choice in action.choices or ():
                assert f"`{choice}`" in text, f"{name}: {choice}"


def test_the_cli_reference_follows_a_changed_parser():
    parser = argparse.ArgumentParser(prog="quadadapt")
    sub = parser.add_subparsers()
    toy = sub.add_parser("toy", help="a toy command")
    toy.add_argument("--level", choices=["low", "high"], default="low", help="how much (default: %(default)s)")
    text = hooks.cli_reference(parser)
    assert "## quadadapt toy\n\nA toy command.\n" in text
    assert "| `--level` | `low` \\| `high` | `low` | how much (default: low) |" in text
    assert "quadadapt toy [-h] [--level {low,high}]" in text


def test_the_api_reference_names_each_public_name_where_it_is_defined():
    import quadadapt

    text = hooks.api_reference()
    directives = re.findall(r"^::: (\S+)$", text, re.M)
    assert [d.rsplit(".", 1)[1] for d in directives] == list(quadadapt.__all__)
    for target in directives:
        module, name = target.rsplit(".", 1)
        assert getattr(importlib.import_module(module), name) is getattr(quadadapt, name), target


def test_a_note_for_the_unbuilt_source_is_left_out_of_the_site():
    assert hooks.expand("a\n<!-- unbuilt -->\n(read --help)\n<!-- /unbuilt -->\nb\n") == "a\nb\n"


def test_an_unknown_generated_marker_fails_loudly():
    assert hooks.expand("a\n<!-- generated: cli -->\nb").startswith("a\n| command |")
    with pytest.raises(ValueError, match="unknown generated part 'clii'"):
        hooks.expand("<!-- generated: clii -->")


# ---------------------------------------------------------------------------- the README
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def test_every_relative_link_of_the_readme_exists():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    links = [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t)]
    assert len(links) >= 12  # the extraction cannot go silently empty
    missing = [t for t in links if not (REPO / t.split("#", 1)[0]).exists()]
    assert not missing, f"README links to files that do not exist: {missing}"
    assert any(t.startswith("docs/img/") for t in links)  # one picture


def test_the_link_check_can_fail(tmp_path):
    assert LINK.findall("see [x](docs/nope.md) and ![p](docs/img/a.png)") == ["docs/nope.md", "docs/img/a.png"]
    assert not (REPO / "docs/nope.md").exists()


# ---------------------------------------------------------------------------- the scoreboard copies
BOARD = """### Scoreboard: suite standard

1 cases × 2 seeds, 2 s flights.

**Final error, worst identifiable axis, % — median (90th percentile) over seeds**

| case | paper |
|---|---|
| a/b | 1.00 (2.00) |

**Overall (over cases)**

| estimator | median worst-axis error % |
|---|---|
| paper | 1.00 |
"""


def test_scoreboard_blocks_are_copied_from_the_scoreboard():
    parts = samples.scoreboard_parts(BOARD)
    assert parts["overall"] == "| estimator | median worst-axis error % |\n|---|---|\n| paper | 1.00 |\n"
    assert parts["tables"].startswith("1 cases × 2 seeds") and parts["tables"].endswith("| paper | 1.00 |\n")
    page = "x\n<!-- scoreboard: overall -->\n| stale |\n<!-- /scoreboard -->\ny\n"
    assert samples.rewrite(page, {}, parts) == f"x\n<!-- scoreboard: overall -->\n{parts['overall']}<!-- /scoreboard -->\ny\n"
    assert samples.rewrite(page, {}, None) == page  # without a scoreboard, left alone
    with pytest.raises(ValueError, match="unknown scoreboard part"):
        samples.rewrite("<!-- scoreboard: nope -->\n<!-- /scoreboard -->", {}, parts)
    with pytest.raises(ValueError, match="no \\*\\*Overall"):
        samples.scoreboard_parts("### Scoreboard\n\nnothing\n")
    # another suite's board: its parts carry its name, and each board rewrites only its own blocks
    other = BOARD.replace("suite standard", "suite coverage") + (
        "\n**95 % interval coverage: fraction of seeds (...)**\n\n| case | rls |\n|---|---|\n| a/b | 0.95 (0.92–0.97) |\n")
    theirs = samples.scoreboard_parts(other)
    assert set(theirs) == {"coverage-overall", "coverage-tables", "coverage-intervals"} and "intervals" not in parts
    assert theirs["coverage-intervals"] == "| case | rls |\n|---|---|\n| a/b | 0.95 (0.92–0.97) |\n"
    both = page + "<!-- scoreboard: coverage-intervals -->\n| stale |\n<!-- /scoreboard -->\n"
    mine = samples.rewrite(both, {}, theirs)
    assert mine.startswith(page) and theirs["coverage-intervals"] in mine  # the standard block left alone
    assert samples.rewrite(both, {}, parts).endswith("<!-- scoreboard: coverage-intervals -->\n| stale |\n<!-- /scoreboard -->\n")


def test_the_readme_overall_table_is_the_benchmark_pages():
    def block(text: str, part: str) -> str:
        (found,) = re.findall(rf"<!-- scoreboard: {part} -->\n(.*?)<!-- /scoreboard -->", text, re.S)
        return found

    readme = block((REPO / "README.md").read_text(encoding="utf-8"), "overall")
    tables = block((REPO / "docs" / "benchmark.md").read_text(encoding="utf-8"), "tables")
    assert readme.strip() and readme in tables and "| drem |" in readme


def test_sample_blocks_are_rewritten_and_a_stale_one_is_seen():
    page = "a\n<!-- sample: export -->\n```\n$ quadadapt export\n3000 rows\n```\n<!-- /sample -->\n"
    new = samples.rewrite(page, {"export": "$ quadadapt export\n3001 rows\n"}, None)
    assert "3001 rows" in new and "3000 rows" not in new
    assert samples._normal(new) != samples._normal(page)  # --check exits 1 on this page
    timed = page.replace("3000 rows", "6 flights in 0.2 s wall")
    assert samples._normal(samples.rewrite(timed, {"export": "$ quadadapt export\n6 flights in 0.9 s wall\n"}, None)) \
        == samples._normal(timed)  # a wall time alone is not a difference


def test_every_sample_block_names_a_sample_the_generator_makes():
    """The generator's names (read from its source, without flying) and the pages' blocks agree."""
    import inspect

    made = set(re.findall(r'got\["([\w-]+)"\]', inspect.getsource(samples.samples))) | {"run"}
    found = {m.group(2) for p in samples.pages() for m in samples.SAMPLE.finditer(p.read_text(encoding="utf-8"))}
    assert found == made, (found ^ made)


def test_the_zoo_table_block_is_rewritten_only_with_its_table():
    page = "a\n<!-- table: zoo -->\n| old |\n<!-- /table -->\nb\n"
    assert samples.rewrite(page, {}, None, None) == page
    assert samples.rewrite(page, {}, None, {"zoo": "| new |\n"}) == "a\n<!-- table: zoo -->\n| new |\n<!-- /table -->\nb\n"
    text = (REPO / "docs" / "estimation.md").read_text(encoding="utf-8")
    (block,) = re.findall(r"<!-- table: zoo -->\n(.*?)<!-- /table -->", text, re.S)
    rows = [line.split(" | ")[0].lstrip("| ") for line in block.splitlines()[2:]]
    assert rows == [name + label for name, label in samples.ZOO_ROWS]
    assert {n for n, _ in samples.ZOO_ROWS} == \
        {p.stem for p in (REPO / "scenarios").glob("zoo-*.yaml")}  # every zoo scenario has its row
