"""Reading a YAML input file in bounded time and memory, or refusing it with one line.

Bounds: the file size (1 MiB), the nesting depth (32 levels) and the number of nodes after
alias expansion (100,000): a 300-byte "billion laughs" file is refused before anything walks it.
Duplicate keys are errors (YAML would let the second silently replace the first); tags beyond
YAML's plain types are refused by the safe loader, as before.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from quadadapt.errors import ScenarioError

MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 32
MAX_NODES = 100_000


class _Refused(yaml.YAMLError):
    def __init__(self, problem: str, mark: Any = None) -> None:
        super().__init__(problem)
        self.problem, self.problem_mark = problem, mark


def _check_number_form(text: str, node: Node) -> None:
    """YAML 1.1 (PyYAML) reads ``010`` as octal 8 and ``1:30`` as base-60 90: a value that looks
    decimal would silently change (``duration_s: 010`` flew 8 s). Both forms are refused, with what
    YAML would make of them; ``0x..`` and ``0o..`` say what they are and stay as YAML reads them."""
    body = text.replace("_", "").lstrip("+-")
    if ":" in body:
        raise _Refused(f"{text!r} is a base-60 number in YAML 1.1 (1:30 means 90); write the plain number",
                       node.start_mark)
    if len(body) > 1 and body[0] == "0" and body.isdigit():
        raise _Refused(f"{text!r} has a leading zero, which YAML 1.1 reads as an octal number; write it without",
                       node.start_mark)


class BoundedSafeLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader with a depth bound while composing (its composer recurses, so deep
    nesting would otherwise end in RecursionError), a bound on the expanded node count checked
    before construction, and duplicate keys refused."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        self._depth += 1
        self._nodes += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _Refused(f"nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark)
            if self._nodes > MAX_NODES:
                raise _Refused(f"more than {MAX_NODES:,} values", self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_document(self, node: Node) -> Any:
        _check_expanded_size(node)
        return super().construct_document(node)

    def construct_yaml_int(self, node: Node) -> Any:
        _check_number_form(self.construct_scalar(node), node)
        return super().construct_yaml_int(node)

    def construct_yaml_float(self, node: Node) -> Any:
        _check_number_form(self.construct_scalar(node), node)
        return super().construct_yaml_float(node)

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> Any:
        seen: set = set()
        for key_node, _ in node.value:
            if isinstance(key_node, ScalarNode):
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:
                    continue  # unhashable: the base class reports it
                if duplicate and key != "<<":
                    raise _Refused(f"duplicate key {str(key)[:40]!r}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


def _check_expanded_size(root: Node) -> None:
    """Nodes counted as if every alias were copied out (memoized per node, so linear in the
    file), and self-referencing aliases refused."""
    sizes: dict[int, int] = {}
    active: set[int] = set()

    def size(node: Node) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in active:
            raise _Refused("an alias refers to a node that contains it", node.start_mark)
        active.add(key)
        total = 1
        if isinstance(node, SequenceNode):
            total += sum(size(child) for child in node.value)
        elif isinstance(node, MappingNode):
            total += sum(size(k) + size(v) for k, v in node.value)
        active.discard(key)
        sizes[key] = total
        if total > MAX_NODES:
            raise _Refused(f"more than {MAX_NODES:,} values once aliases are expanded", node.start_mark)
        return total

    size(root)


def _shipped_hint(path: Path, kind: str) -> str:
    """For a bare name that is not a file: the closest shipped scenario or sweep name, if any."""
    if Path(path).suffix or len(Path(path).parts) != 1 or kind not in ("scenario", "sweep"):
        return ""
    import difflib

    from quadadapt.assets import shipped_scenarios, shipped_sweeps

    names = list((shipped_scenarios() if kind == "scenario" else shipped_sweeps()).keys())
    close = difflib.get_close_matches(str(path)[:100], names, n=1)
    what = "shipped scenario" if kind == "scenario" else "shipped sweep"
    return f" (did you mean the {what} {close[0]!r}?)" if close else f" nor a {what} name (quadadapt scenarios lists them)"


def read_text(path: Path, kind: str) -> str:
    """The file's text, or one line saying why not (missing, not a regular file, too large,
    not UTF-8 text)."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such {kind} file{_shipped_hint(path, kind)}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise ScenarioError(f"{path}: is a directory, not a {kind} file")
    if not stat.S_ISREG(info.st_mode):  # a FIFO would block, a device would never end
        raise ScenarioError(f"{path}: is not a regular file (a pipe or a device?), not a {kind} file")
    if info.st_size > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: is {info.st_size:,} bytes; {kind} files are limited to {MAX_FILE_BYTES:,} bytes")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:  # it grew since stat
        raise ScenarioError(f"{path}: {kind} files are limited to {MAX_FILE_BYTES:,} bytes")
    return decode(data, f"{path}: ")


def decode(data: bytes, prefix: str = "") -> str:
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ScenarioError(f"{prefix}is UTF-16 text; save it as UTF-8")
    if b"\x00" in data:
        raise ScenarioError(f"{prefix}is a binary file (it contains NUL bytes), not YAML text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{prefix}is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})") from None
    return text[1:] if text.startswith("\ufeff") else text


BoundedSafeLoader.add_constructor("tag:yaml.org,2002:int", BoundedSafeLoader.construct_yaml_int)
BoundedSafeLoader.add_constructor("tag:yaml.org,2002:float", BoundedSafeLoader.construct_yaml_float)


def parse_yaml(text: str, prefix: str = "") -> Any:
    """One YAML document from ``text`` through :class:`BoundedSafeLoader`."""
    loader = None
    try:
        loader = BoundedSafeLoader(text)  # its reader already refuses control characters
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ScenarioError(f"{prefix}not valid YAML{where}: {' '.join(str(problem).split())[:200]}") from None
    except (ValueError, OverflowError, RecursionError) as exc:  # e.g. an integer of 10,000 digits
        if "digits" in str(exc):
            raise ScenarioError(f"{prefix}not valid YAML: an integer with more than 4300 digits") from None
        raise ScenarioError(f"{prefix}not valid YAML: {' '.join(str(exc).split())[:200]}") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml(path: str | Path, kind: str = "scenario") -> Any:
    """Read, bound and parse one YAML file; every failure is one :class:`ScenarioError` line."""
    path = Path(path)
    return parse_yaml(read_text(path, kind), f"{path}: ")
