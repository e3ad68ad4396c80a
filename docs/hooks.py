"""MkDocs hooks (``hooks:`` in mkdocs.yml): the reference pages generated from the code.

A page asks for a generated part with a marker line of its own:

- ``<!-- generated: scenario-fields -->``: one table per section of the scenario file, from
  :func:`quadadapt.config.scenario_json_schema` (every key, its type and bounds, its default);
- ``<!-- generated: sweep-fields -->``: the same for sweep files (:func:`sweep_json_schema`);
- ``<!-- generated: cli -->``: every command of ``quadadapt``, from :func:`quadadapt.cli.build_parser`
  (usage, then one row per argument with its choices, default and help);
- ``<!-- generated: api -->``: a mkdocstrings directive for each name of ``quadadapt.__all__``,
  at the module where it is defined (the package resolves most names lazily, which a static
  reader of the source cannot follow).

A note between ``<!-- unbuilt -->`` and ``<!-- /unbuilt -->`` lines is for readers of the
markdown source and is left out of the site.

The functions are plain (no MkDocs object is needed), so ``tests/test_docs.py`` checks what they
produce against the schema and the parser directly.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from pathlib import Path
from typing import Any, Callable

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # the hook runs in mkdocs' process, from any working folder
    sys.path.insert(0, str(REPO))

MARKER = re.compile(r"^<!-- generated: ([a-z-]+) -->$", re.M)
# A note for whoever reads a page's markdown source (on GitHub, say), where nothing is generated:
# the built site leaves it out.
UNBUILT = re.compile(r"^<!-- unbuilt -->\n.*?^<!-- /unbuilt -->\n", re.M | re.S)


# ---------------------------------------------------------------------------- the schema
def _fmt(value: Any) -> str:
    """A JSON value as it would be written in a scenario file (compact; floats as Python prints them)."""
    return json.dumps(value, separators=(", ", ": "), ensure_ascii=False)


def _cell(text: str) -> str:
    """Text for a table cell: reST literals as markdown ones, no bar or newline to break the row."""
    return re.sub(r"``([^`]+)``", r"`\1`", text).replace("|", "\\|").replace("\n", " ")


def _strip_null(node: dict) -> tuple[dict, bool]:
    """(the node without a ``null`` alternative, whether null is allowed)."""
    alts = node.get("anyOf")
    if alts and any(a.get("type") == "null" for a in alts):
        rest = [a for a in alts if a.get("type") != "null"]
        merged = {k: v for k, v in node.items() if k != "anyOf"}
        if len(rest) == 1:
            merged.update(rest[0])
        else:
            merged["anyOf"] = rest
        return merged, True
    return node, False


def _bounds(node: dict) -> str:
    if "minimum" in node and "maximum" in node and node["minimum"] == -node["maximum"] != 0:
        return "within ±" + _num(node["maximum"])
    low = ("> " + _num(node["exclusiveMinimum"])) if "exclusiveMinimum" in node else \
        ("≥ " + _num(node["minimum"])) if "minimum" in node else ""
    high = ("< " + _num(node["exclusiveMaximum"])) if "exclusiveMaximum" in node else \
        ("≤ " + _num(node["maximum"])) if "maximum" in node else ""
    return ", ".join(b for b in (low, high) if b)


def _num(x: float) -> str:
    text = f"{x:g}" if isinstance(x, float) else str(x)
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + ("-" if m.group(1) == "-" else "") + m.group(2), text)


def _ref_name(node: dict) -> str | None:
    ref = node.get("$ref")
    return ref.rsplit("/", 1)[-1] if ref else None


def _type(node: dict, defs: dict) -> str:
    """What a value may be, in words: type, bounds, choices."""
    node, nullable = _strip_null(node)
    if "discriminator" in node:
        text = "an entry chosen by `type` (below)"
    elif "enum" in node:
        text = " | ".join(f"`{v}`" for v in node["enum"])
    elif "const" in node:
        text = f"`{node['const']}`"
    elif "anyOf" in node or "oneOf" in node:
        alts = node.get("anyOf", node.get("oneOf"))
        if len(alts) == 2 and alts[1].get("prefixItems") and all(i == alts[0] for i in alts[1]["prefixItems"]):
            # a vector field: one number for all axes, or one per axis, with the same bounds
            bounds = _bounds(alts[0])
            text = f"one number or {len(alts[1]['prefixItems'])}" + (f", each {bounds}" if bounds else "")
        else:
            parts = [_type(a, defs) for a in alts]
            text = " or ".join(dict.fromkeys(parts))
    elif _ref_name(node):
        text = f"section `{_ref_name(node)}`"
    elif node.get("type") == "array":
        items = node.get("prefixItems")
        if items:
            inner = dict.fromkeys(_type(i, defs) for i in items)
            text = f"{len(items)} × {' / '.join(inner)}"
        elif "items" in node:
            item = node["items"]
            if "oneOf" in item and "discriminator" in item:
                text = "list of entries chosen by `type` (below)"
            elif _ref_name(item) and "properties" in defs[_ref_name(item)]:
                text = "list of entries (below)"
            else:
                text = f"list of {_type(item, defs)}"
            if "maxItems" in node:
                text += f" (at most {node['maxItems']})"
        else:
            text = "list"
    elif node.get("type") == "object":
        text = _mapping(node, defs)
    else:
        kind = node.get("type", "any")
        text = {"number": "number", "integer": "integer", "string": "text", "boolean": "true/false"}.get(kind, kind)
        bounds = _bounds(node)
        if bounds:
            text += f" {bounds}"
        if "maxLength" in node:
            text += f", at most {node['maxLength']} characters"
    return text + (" or `null`" if nullable else "")


def _inline(node: dict) -> str:
    """A small object written out as YAML would show it: ``{low, high}``; a list as ``[...]``."""
    if node.get("type") == "object" and "properties" in node:
        return "{" + ", ".join(f"{k}: {_inline(v)}" if v.get("type") in ("object", "array") else k
                               for k, v in node["properties"].items()) + "}"
    return "[...]" if node.get("type") == "array" else "value"


def _mapping(node: dict, defs: dict) -> str:
    """A free mapping (a sweep's ``grid`` or ``vary``): what each of its entries may be."""
    extra = node.get("additionalProperties")
    if not isinstance(extra, dict):
        return "mapping"
    if "oneOf" in extra:
        forms = [_inline(alt) for alt in extra["oneOf"]]
        return "mapping of dotted scenario keys, each one of " + ", ".join(f"`{f}`" for f in forms)
    if extra.get("type") == "array":
        return "mapping of dotted scenario keys, each a list of values"
    return "mapping"


def _sections(schema: dict) -> list[tuple[str, str, dict]]:
    """(dotted title, anchor-free note, object schema) of every table to print, depth first:
    the top level, each section, each sub-section and each ``type:`` variant of a union."""
    defs = schema.get("$defs", {})
    found: list[tuple[str, str, dict]] = []

    seen: set[tuple[str, str]] = set()

    def visit(title: str, note: str, obj: dict, within: str = "") -> None:
        # a sub-section shared by every variant of a union (an estimator's expect_error_pct) once
        if (title, obj.get("title", "")) in seen and not note:
            return
        seen.add((title, obj.get("title", "")))
        found.append((title, note, obj))
        for key, prop in obj.get("properties", {}).items():
            node, _ = _strip_null(prop)
            path = f"{title}.{key}" if title else key
            name = _ref_name(node)
            if name and "properties" in defs[name]:
                visit(path, "", defs[name])
                continue
            union = node.get("oneOf") if "discriminator" in node else None
            items = node.get("items", {}) if node.get("type") == "array" else {}
            if "discriminator" in items:
                union, path = items["oneOf"], f"{path}[]"
            elif _ref_name(items) and "properties" in defs[_ref_name(items)]:
                visit(f"{path}[]", "", defs[_ref_name(items)])
                continue
            if union:
                for alt in union:
                    sub = defs[_ref_name(alt)]
                    tag = sub["properties"].get("type", {})
                    value = tag.get("const", (tag.get("enum") or [tag.get("default")])[0])
                    visit(path, f"`type: {value}`", sub)

    visit("", "", schema)
    return found


def schema_reference(schema: dict, top: str) -> str:
    """Markdown: one table per section of ``schema`` (key, what it may be, default, description)."""
    defs = schema.get("$defs", {})
    out: list[str] = []
    for title, note, obj in _sections(schema):
        heading = f"`{title}`" if title else top
        out.append(f"### {heading}{' — ' + note if note else ''}\n")
        if obj.get("description") and title:
            out.append(_cell(obj["description"]).replace("\\|", "|") + "\n")
        required = set(obj.get("required", []))
        rows = []
        for key, prop in obj.get("properties", {}).items():
            node, _ = _strip_null(prop)
            name = _ref_name(node)
            is_section = bool(name and "properties" in defs[name])
            if is_section:
                value = "section (below)"
                default = "`null` (off)" if "default" in prop and prop["default"] is None else ""
            else:
                value = _type(prop, defs)
                default = "required" if key in required else f"`{_fmt(prop['default'])}`" if "default" in prop else ""
            rows.append((f"`{key}`", value, default, prop.get("description", "")))
        described = any(r[3] for r in rows)
        out.append("| key | value | default |" + (" description |" if described else ""))
        out.append("|---|---|---|" + ("---|" if described else ""))
        for row in rows:
            out.append("| " + " | ".join(_cell(c) for c in (row if described else row[:3])) + " |")
        out.append("")
    return "\n".join(out)


# ---------------------------------------------------------------------------- the command line
def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def _helps(parser: argparse.ArgumentParser) -> dict[str, str]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {a.dest: a.help or "" for a in action._choices_actions}


def _usage(parser: argparse.ArgumentParser) -> str:
    """The usage line, unwrapped (argparse wraps at the terminal's width: fixed here so the
    page does not depend on where it is built)."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "1000"
    try:
        text = parser.format_usage()
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old
    return " ".join(text.removeprefix("usage: ").split())


def _argument_row(action: argparse.Action) -> str:
    if action.option_strings:
        names = ", ".join(f"`{s}`" for s in action.option_strings)
        if action.nargs != 0:
            metavar = action.metavar or action.dest.upper()
            names = f"`{action.option_strings[-1]} {metavar}`" if not action.choices else names
    else:
        names = f"`{action.metavar or action.dest}`" + (" ..." if action.nargs in ("+", "*") else "")
    choices = " | ".join(f"`{c}`" for c in action.choices) if action.choices else ""
    default = action.default
    if isinstance(default, (list, tuple)):
        default = ",".join(map(str, default))
    shown = "" if default in (None, False, argparse.SUPPRESS) or action.nargs == 0 else f"`{default}`"
    help_text = (action.help or "").replace("%(default)s", str(default)).replace("%%", "%")
    return f"| {names} | {_cell(choices)} | {_cell(shown)} | {_cell(help_text)} |"


def cli_reference(parser: argparse.ArgumentParser | None = None) -> str:
    """Markdown: the summary of every command, then each command's usage and arguments."""
    if parser is None:
        from quadadapt.cli import build_parser

        parser = build_parser()
    subs, helps = _subparsers(parser), _helps(parser)
    out = ["| command | what it does |", "|---|---|"]
    out += [f"| [`quadadapt {name}`](#quadadapt-{name}) | {_cell(helps.get(name, ''))} |" for name in subs]
    out += ["| `quadadapt --version` | the versions of quadadapt, MuJoCo, Rerun and Python |", ""]
    for name, sub in subs.items():
        out.append(f"## quadadapt {name}\n")
        if helps.get(name):
            out.append(helps[name][0].upper() + helps[name][1:] + ".\n")
        out.append(f"```\n{_usage(sub)}\n```\n")
        rows = [a for a in sub._actions if not isinstance(a, argparse._HelpAction)]
        if rows:
            out += ["| argument | choices | default | what |", "|---|---|---|---|"]
            out += [_argument_row(a) for a in rows]
            out.append("")
    return "\n".join(out)


# ---------------------------------------------------------------------------- the Python API
def api_reference() -> str:
    """Markdown: one mkdocstrings directive per public name, at its defining module."""
    import quadadapt

    out = []
    for name in quadadapt.__all__:
        obj = getattr(quadadapt, name)
        module = getattr(obj, "__module__", None) or "quadadapt"
        out.append(f"::: {module}.{name}\n    options:\n      heading_level: 2\n")
    return "\n".join(out)


def scenario_fields() -> str:
    from quadadapt.config import scenario_json_schema

    return schema_reference(scenario_json_schema(), "top level")


def sweep_fields() -> str:
    from quadadapt.config.sweepfile import sweep_json_schema

    return schema_reference(sweep_json_schema(), "top level")


GENERATORS: dict[str, Callable[[], str]] = {
    "scenario-fields": scenario_fields,
    "sweep-fields": sweep_fields,
    "cli": cli_reference,
    "api": api_reference,
}


def expand(markdown: str) -> str:
    """The page with each marker line replaced by what its generator gives; an unknown marker
    is an error (a misspelt marker would otherwise leave a silent hole in the page)."""
    def one(match: re.Match) -> str:
        name = match.group(1)
        if name not in GENERATORS:
            raise ValueError(f"unknown generated part {name!r} (known: {', '.join(GENERATORS)})")
        return GENERATORS[name]()

    return MARKER.sub(one, UNBUILT.sub("", markdown))


# The docstrings are written for Sphinx-style readers (``:class:`~quadadapt.config.Scenario```);
# mkdocstrings renders the role's text as code and leaves the role name in front of it.
_ROLE = re.compile(r":(?:meth|class|attr|func|mod|data|exc|obj):(<code>)~?")


def plain_roles(html: str) -> str:
    """The rendered API page without the Sphinx role names (``:meth:`` before a code span)."""
    return _ROLE.sub(r"\1", html)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:  # MkDocs hook
    return expand(markdown)


def on_page_content(html: str, page: Any, config: Any, files: Any) -> str:  # MkDocs hook
    return plain_roles(html)
