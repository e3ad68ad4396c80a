"""Where quadadapt may write: one rule for every command that writes a folder or a file.

Every folder quadadapt writes (a run folder, a sweep's or a benchmark's output folder, a run's
``figures/``) carries a marker file, :data:`MARKER`, naming its kind and listing every file
quadadapt wrote there with its size and modification time (the folder's manifest; a folder
inside it with its own marker lists its own files). A command writes into or replaces an
existing folder only when that folder

- is empty, or
- carries the marker of the same kind and holds nothing but the files its manifest lists,
  unchanged (same size and modification time), and the marked folders under it, each by the
  same rule: a file a user added, whatever its name, or a file of ours the user edited, keeps
  the folder from being replaced; or
- carries the marker of the same kind written before manifests existed (no ``files`` in it) and
  holds nothing but that kind's own entries by name (:data:`KNOWN_ENTRIES`, down into its
  ``flights/`` and ``figures/``); a folder without a marker is never ours, whatever it holds,

and is neither the working folder nor one of its parents. Anything else (``.``, ``..``, a
folder holding a user's file, a file) is refused with one line before any work starts, so no
user file is ever replaced or deleted.

A folder is written whole (:func:`stage_folder`, :func:`commit_folder`): into a hidden sibling
``.NAME.partial-PID`` and renamed into place when complete, so the target is the earlier folder or
the new one, never a mix of the two.

A file target (``export --out``, ``video --out``, ``bench --json``) must carry a suffix of its
format and must not be a folder; it is written through a temporary sibling and renamed into
place (:func:`atomic_path`), so it is either the old file or the complete new one.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shutil
from pathlib import Path
from typing import Iterable, Iterator

from quadadapt.errors import OutputError

MARKER = ".quadadapt"

# What each kind of folder held before it carried a marker (top-level names only): a folder
# holding only these is recognised as quadadapt's own output.
KNOWN_ENTRIES: dict[str, frozenset[str]] = {
    "run": frozenset({"summary.json", "flight.npz", "recording.rrd", "scenario.yaml", "model.xml", "model-end.xml",
                      "figures", "flight.mp4", "flight.gif", "flight.csv", "flight.parquet"}),
    "sweep": frozenset({"flights", "results.csv", "sweep.json", "sweep.yaml"}),
    "benchmark": frozenset({"flights", "suite.yaml", "scoreboard.md", "scoreboard.csv", "scoreboard.json", "figures",
                            "report.html"}),
    "figures": frozenset({"figures.json"}),
    "identify-log": frozenset({"summary.json", "signals.npz", "estimators.yaml", "recording.rrd"}),  # results/identify_log.py
}
_FIGURE_SUFFIXES = (".png", ".pdf", ".svg")
# The names quadadapt gives its figures: a run's fig1_... to fig9_..., a benchmark's errors,
# heatmap and (before one errors figure) error-CASE; a user's own picture is none of these.
_FIGURE_PREFIXES = ("fig", "error", "heatmap")


def _oserror(exc: OSError) -> str:
    return exc.strerror or str(exc).splitlines()[0]


def folder_kind(folder: str | Path) -> str | None:
    """The kind named by ``folder``'s marker, or None where there is no readable marker."""
    data = _read_marker(Path(folder))
    kind = data.get("kind") if data is not None else None
    return kind if isinstance(kind, str) else None


FOLDER_STAMP = ["folder"]  # a marked subfolder's entry in its parent's list (its files are in its own)

# Where a marked folder may hold another marked folder, and of which kind.
_NESTED = {("run", "figures"): "figures", ("benchmark", "figures"): "figures"}
_NESTED_IN_FLIGHTS = ("sweep", "benchmark")


def _unrecorded(folder: Path, kind: str, files: dict, rel: str = "") -> str | None:
    """The first entry under ``folder/rel`` that its manifest ``files`` does not account for
    (relative path), or None: every file listed with the same stamp, every marked folder under
    it of the kind expected there and its own by the same rule."""
    for entry in sorted(_listing(folder / rel if rel else folder) or [], key=lambda e: e.name):
        name = f"{rel}/{entry.name}" if rel else entry.name
        if name == MARKER:
            continue
        if entry.is_symlink():
            return name
        if entry.is_dir():
            if (entry / MARKER).exists():
                # A marked folder must be one this folder's writer put there (listed), of the kind
                # expected there, and its own by the same rule: a run folder of the user's copied
                # into a sweep's flights/ is theirs.
                expect = "run" if rel == "flights" and kind in _NESTED_IN_FLIGHTS else _NESTED.get((kind, name))
                if (expect is None or files.get(name + "/") != FOLDER_STAMP or folder_kind(entry) != expect
                        or not _only_own(entry, expect)):
                    return name
                continue
            inner = _unrecorded(folder, kind, files, name)
            if inner is not None:
                return inner
            continue
        stamp = files.get(name)
        if not (isinstance(stamp, list) and stamp == _stamp(entry)):
            return name
    return None


def _only_own(folder: Path, kind: str) -> bool:
    """True when every entry of ``folder`` is one that quadadapt wrote into a ``kind`` folder:
    with a manifest (the marker's ``files``), the files it lists, unchanged, and marked folders
    that are their own by the same rule; without one (a folder written before manifests), its
    known names, a ``flights/`` of run folders, a ``figures/`` of figure files (checked down to
    the files), and nothing else. A marker alone is not enough: a user's file put into a folder
    quadadapt wrote is still the user's."""
    return _foreign_entry(folder, kind) is None


def _foreign_entry(folder: Path, kind: str) -> str | None:
    """The first entry of ``folder`` that keeps it from being quadadapt's own ``kind`` folder
    ("" where the folder itself cannot be read or is another kind), or None."""
    data = _read_marker(folder)
    if data is None or data.get("kind") != kind:
        return ""  # no marker (or another kind's): names alone do not make a folder ours
    if isinstance(data.get("files"), dict):
        if _listing(folder) is None:
            return ""
        return _unrecorded(folder, kind, data["files"])
    return None if _only_own_by_name(folder, kind) else ""


def _only_own_by_name(folder: Path, kind: str, marked_ns: int | None = None) -> bool:
    """The rule for a folder an older version wrote (its marker lists no files): every entry one
    of the kind's names, and no file newer than the marker (quadadapt wrote the marker last, when
    the folder was complete, so a file added or edited since is the user's, whatever its name).
    An unmarked subfolder is held to its parent's marker."""
    known = KNOWN_ENTRIES[kind]
    entries = _listing(folder)
    if entries is None or folder_kind(folder) not in (None, kind):
        return False
    own = _stamp(folder / MARKER)
    marked_ns = own[1] if own is not None else marked_ns
    if marked_ns is None:
        return False
    for entry in entries:
        name = entry.name
        if entry.is_symlink():
            return False
        if name == MARKER:
            continue
        if entry.is_file() and entry.lstat().st_mtime_ns > marked_ns:
            return False
        if kind == "figures":
            if not (entry.is_file() and (name in known or (name.startswith(_FIGURE_PREFIXES) and name.endswith(_FIGURE_SUFFIXES)))):
                return False
            continue
        # Inside an older version's marked folder, its subfolders go by the same rule: a marked
        # one by its own marker, an unmarked one (older still) by its names.
        if name == "figures" and kind in ("run", "benchmark"):
            if not (entry.is_dir() and _nested_own(entry, "figures", marked_ns)):
                return False
            continue
        if name == "flights" and kind in ("sweep", "benchmark"):
            flights = _listing(entry) if entry.is_dir() else None
            if flights is None or not all(f.is_dir() and not f.is_symlink() and _nested_own(f, "run", marked_ns)
                                          for f in flights):
                return False
            continue
        if name not in known or entry.is_dir() != (name in _FOLDER_ENTRIES):
            return False
    return True


_FOLDER_ENTRIES = frozenset({"figures", "flights"})


def _nested_own(folder: Path, kind: str, marked_ns: int) -> bool:
    """A subfolder of an older version's folder: by its marker where it has one, else by names
    and the parent's marker time."""
    return _only_own(folder, kind) if (folder / MARKER).exists() else _only_own_by_name(folder, kind, marked_ns)


def _listing(folder: Path) -> list[Path] | None:
    """``folder``'s entries, or None where it cannot be read."""
    try:
        return list(folder.iterdir())
    except OSError:
        return None


def _contains_cwd(folder: Path) -> bool:
    try:
        cwd = Path.cwd().resolve()
    except OSError:
        return False
    return cwd == folder or folder in cwd.parents


def check_folder_target(out: str | Path, kind: str, flag: str = "--out") -> Path:
    """Check that ``out`` may become (or be replaced by) a folder of ``kind``; returns it
    resolved. Raises :class:`OutputError` (one line naming ``flag``) when it may not."""
    if kind not in KNOWN_ENTRIES:
        raise ValueError(f"unknown output kind {kind!r}")
    path = Path(out)
    if path.is_symlink():
        raise OutputError(f"{flag} {out}: is a symbolic link; give the folder itself")
    try:
        resolved = path.resolve()
    except (OSError, RuntimeError) as exc:
        raise OutputError(f"{flag} {out}: not a usable path ({exc})") from None
    if path.exists() and not path.is_dir():
        raise OutputError(f"{flag} {out}: exists and is not a folder; choose another {flag}")
    for parent in resolved.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{flag} {out}: {parent} is a file, not a folder; choose another {flag}")
            break
    if _contains_cwd(resolved):
        raise OutputError(f"{flag} {out}: is the working folder or one of its parents; choose a new folder "
                          f"(for example runs/NAME)")
    if not path.exists():
        return resolved
    try:
        empty = not any(path.iterdir())
    except OSError as exc:
        raise OutputError(f"{flag} {out}: cannot read the folder: {_oserror(exc)}") from None
    if empty:
        return resolved
    found = folder_kind(path)
    foreign = _foreign_entry(path, kind) if found in (kind, None) else ""
    if foreign is None:
        return resolved
    if found in KNOWN_ENTRIES and found != kind:
        what = f"a quadadapt {found} folder, not a {kind} folder"
    elif found == kind:
        which = f" ({foreign[:80]!r} is not a file it wrote, or was changed since)" if foreign else ""
        what = f"a quadadapt {kind} folder that also holds files quadadapt did not write{which}"
    else:
        what = f"a folder that quadadapt did not write (it holds files that are not a {kind} folder's)"
    raise OutputError(f"{flag} {out}: is {what}; quadadapt replaces only its own {kind} folders; "
                      f"choose a new or empty folder")


@functools.lru_cache(maxsize=None)
def _marker_text(kind: str) -> str:
    """The marker's content for ``kind``: looked up once per process (finding the installed
    version scans the import path, about 1 ms, and a campaign marks hundreds of flight folders)."""
    from importlib import metadata

    try:
        version = metadata.version("quadadapt")
    except metadata.PackageNotFoundError:  # run from a source tree without an install
        version = "unknown"
    return json.dumps({"kind": kind, "writer": f"quadadapt {version}"}) + "\n"


def _stamp(path: Path) -> list[int] | None:
    """A file's (size, modification time in ns) as the manifest records it; None if unreadable."""
    try:
        st = path.lstat()
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def _scan(folder: Path, rel: str = "") -> dict[str, list[int]]:
    """Every file under ``folder`` with its stamp, by relative path, leaving out the marker and
    the folders that carry a marker of their own (their manifests list their files)."""
    files: dict[str, list[int]] = {}
    for entry in _listing(folder / rel if rel else folder) or []:
        name = f"{rel}/{entry.name}" if rel else entry.name
        if name == MARKER or entry.is_symlink():
            continue
        if entry.is_dir():
            if (entry / MARKER).exists():
                files[name + "/"] = FOLDER_STAMP  # a marked folder of ours: listed, its files in its own list
            else:
                files.update(_scan(folder, name))
            continue
        stamp = _stamp(entry)
        if stamp is not None:
            files[name] = stamp
    return files


def _read_marker(folder: Path) -> dict | None:
    """``folder``'s marker as a mapping (its kind, writer and file list), or None where there is
    no readable one. Read whole up to 16 MiB: a campaign's list names every flight folder."""
    try:
        data = json.loads((folder / MARKER).read_text(encoding="utf-8", errors="replace")[:2**24])
    except (OSError, ValueError, RecursionError):
        return None
    return data if isinstance(data, dict) else None


def mark_folder(folder: str | Path, kind: str) -> None:
    """Write ``folder``'s marker, which lets a later command recognise it as quadadapt's ``kind``:
    its kind, the writer, and the manifest of every file in it now (call it when the folder is
    complete; a file added later is recorded with :func:`record_file`)."""
    folder = Path(folder)
    head = json.loads(_marker_text(kind))
    (folder / MARKER).write_text(json.dumps({**head, "files": _scan(folder)}, sort_keys=True) + "\n")


def record_file(path: str | Path) -> None:
    """Add the file ``path``, just written by quadadapt into a marked folder (a run's exported log
    or video, a figure), to that folder's manifest, so that a later rerun still recognises the
    folder as its own; nothing happens where the folder carries no manifest (not ours, or
    written before manifests)."""
    path = Path(path)
    folder = path.parent
    data = _read_marker(folder)
    if data is None or not isinstance(data.get("files"), dict):
        return
    if path.is_dir() and (path / MARKER).exists():
        key, stamp = path.name + "/", FOLDER_STAMP  # a marked folder of ours made inside (a run's figures/)
    else:
        key, stamp = path.name, _stamp(path)
    if stamp is None:
        return
    data["files"][key] = stamp
    try:
        write_text_atomic(folder / MARKER, json.dumps(data, sort_keys=True) + "\n")
    except OutputError:
        pass  # the file is written; a later rerun then refuses the folder, which loses nothing


_SUFFIX_ROOM = 40  # the temporary and old-folder names add at most this many bytes


def stage_folder(out: str | Path, kind: str, flag: str = "--out") -> Path:
    """Check ``out`` (:func:`check_folder_target`) and create the empty hidden sibling to write
    the new folder in, proving it writable; returns it. Raises :class:`OutputError` (one line
    naming ``flag``): a refused target, a name too long, a read-only or full file system."""
    resolved = check_folder_target(out, kind, flag)
    name = resolved.name
    if not name:
        raise OutputError(f"{flag} {out}: not a usable {kind} folder name")
    try:
        limit = os.pathconf(resolved.parent if resolved.parent.exists() else "/", "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    if len(name.encode()) + _SUFFIX_ROOM > limit:
        raise OutputError(f"{flag} {out}: the folder name is too long ({len(name.encode())} bytes; "
                          f"at most {limit - _SUFFIX_ROOM})")
    try:
        resolved.parent.mkdir(parents=True, exist_ok=True)
        tmp = _free_name(resolved.parent / f".{name}.partial-{os.getpid()}")  # never over what is there
        tmp.mkdir()
        probe = tmp / ".write-test"
        probe.write_bytes(b"0")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{flag} {out}: cannot write the {kind} folder here: {_oserror(exc)}") from None
    return tmp


_KEEP_EARLIER: set[Path] = set()
_COMMITTED: dict[Path, Path] = {}


def keep_earlier(tmp: str | Path) -> None:
    """Say that the folder being built in ``tmp`` is an interrupted one: on commit it does not
    replace a complete earlier folder at its target but is put beside it,
    ``NAME.interrupted-PID`` (:func:`committed_path` says where)."""
    _KEEP_EARLIER.add(Path(tmp))


def committed_path(out: str | Path) -> Path:
    """Where this process's last commit onto ``out`` put the folder: ``out`` itself, or the
    sibling an interrupted folder was put in to keep the earlier one (:func:`keep_earlier`)."""
    path = Path(out)
    return _COMMITTED.get(path.resolve(), path)


def _free_name(base: Path) -> Path:
    """``base``, or ``base-1``, ``base-2``, ... : the first name nothing has (an earlier process of
    the same id may have left one, or a user may have made one: neither is removed)."""
    k, candidate = 1, base
    while candidate.exists() or candidate.is_symlink():
        candidate, k = base.with_name(f"{base.name}-{k}"), k + 1
    return candidate


def _interrupted_sibling(target: Path) -> Path:
    return _free_name(target.with_name(f"{target.name}.interrupted-{os.getpid()}"))


def commit_folder(tmp: str | Path, out: str | Path, kind: str, flag: str = "--out") -> None:
    """Mark the finished folder ``tmp`` (from :func:`stage_folder`) as ``kind`` and rename it onto
    ``out``, replacing the earlier folder there; the target is checked again first (it may have
    changed while the folder was being made). On failure ``tmp`` is removed and ``out`` is left
    as it was; OS errors become :class:`OutputError`. Where the target became something
    quadadapt may not replace (a user's file put there meanwhile), the finished folder is kept
    beside it as ``NAME.new-PID`` and the error names it: hours of flights are not thrown away.
    An interrupted folder (:func:`keep_earlier`) never replaces a folder with something in it:
    it goes beside it as ``NAME.interrupted-PID``, so a rerun stopped half way loses neither the
    earlier run nor what the stopped one flew."""
    tmp, out = Path(tmp), Path(out)
    old = None
    keep = tmp in _KEEP_EARLIER
    _KEEP_EARLIER.discard(tmp)
    with _discarding(tmp, out, kind, flag):
        mark_folder(tmp, kind)
        if keep and out.is_dir() and any(out.iterdir()):
            beside = _interrupted_sibling(out.resolve())
            tmp.rename(beside)
            _COMMITTED[out.resolve()] = beside
            return
        try:
            target = check_folder_target(out, kind, flag)
        except OutputError as exc:
            kept = tmp.parent / f"{tmp.name.removeprefix('.').split('.partial-')[0]}.new-{os.getpid()}"
            tmp.rename(kept)
            raise OutputError(f"{exc} (it changed while this {kind} was made; the new {kind} folder is kept as "
                              f"{kept})") from None
        if target.exists():
            old = _free_name(target.parent / f".{target.name}.old-{os.getpid()}")
            target.rename(old)
        try:
            tmp.rename(target)
        except OSError:
            if old is not None:  # put the earlier folder back
                old.rename(target)
            raise
        _COMMITTED[target] = out
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def _discarding(tmp: Path, out: str | Path, kind: str, flag: str) -> Iterator[None]:
    """On any exception inside the block, remove the temporary folder ``tmp`` (``out`` is left as
    it was); OS errors become one :class:`OutputError` line."""
    try:
        yield
    except OSError as exc:
        discard_folder(tmp)
        raise OutputError(f"{flag} {out}: could not write the {kind} folder: {_oserror(exc)}") from None
    except BaseException:
        discard_folder(tmp)
        raise


@contextlib.contextmanager
def building_folder(out: str | Path, kind: str, staged: str | Path | None = None, flag: str = "--out") -> Iterator[Path]:
    """Yield the hidden folder to build a ``kind`` folder in (``staged``, from
    :func:`stage_folder`, or a new one); when the block ends normally it is committed onto
    ``out`` (:func:`commit_folder`); on any exception it is removed and ``out`` is left as it
    was, with OS errors as one :class:`OutputError` line."""
    tmp = Path(staged) if staged is not None else stage_folder(out, kind, flag)
    with _discarding(tmp, out, kind, flag):
        yield tmp
    commit_folder(tmp, out, kind, flag)


def discard_folder(tmp: str | Path) -> None:
    """Remove a temporary folder from :func:`stage_folder` (nothing else is ever removed)."""
    shutil.rmtree(tmp, ignore_errors=True)


def check_file_target(out: str | Path, suffixes: Iterable[str], flag: str = "--out") -> Path:
    """Check that ``out`` may be written as a file of one of ``suffixes`` (like ``".csv"``);
    returns the path. Raises :class:`OutputError` (one line naming ``flag``)."""
    path = Path(out)
    allowed = tuple(s.lower() for s in suffixes)
    if path.suffix.lower() not in allowed:
        raise OutputError(f"{flag} {out}: expected a file name ending in {' or '.join(allowed)}")
    if path.is_dir():
        raise OutputError(f"{flag} {out}: is a folder; give a file name")
    if path.exists() and not path.is_file():
        raise OutputError(f"{flag} {out}: exists and is not a regular file")
    parent = path.parent if str(path.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"{flag} {out}: {parent} is not a folder")
    probe_dir = parent
    while not probe_dir.exists():
        probe_dir = probe_dir.parent
    if not os.access(probe_dir, os.W_OK | os.X_OK):
        raise OutputError(f"{flag} {out}: cannot write in {probe_dir} (permission denied)")
    return path


def check_own_file(path: str | Path, flag: str) -> Path:
    """Check that ``path``, a default target inside a folder quadadapt wrote (``export``'s
    RUN/flight.csv, ``video``'s RUN/flight.mp4), is new or the very file quadadapt wrote there
    (listed in the folder's manifest, unchanged): a hand-corrected export or a user's own file of
    that name is refused in one line, not overwritten. Returns the path."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return path
    data = _read_marker(path.parent)
    files = data.get("files") if data is not None else None
    if not (isinstance(files, dict) and files.get(path.name) == _stamp(path)):
        raise OutputError(f"{flag} {path}: exists and is not the file quadadapt wrote there (a file of yours, or "
                          f"ours changed since); give --out, or move it away")
    return path


@contextlib.contextmanager
def atomic_path(out: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``out`` to write the whole file to; on success it is
    renamed onto ``out`` (creating the parent folders), on any failure it is removed and
    ``out`` is left as it was. OS errors become :class:`OutputError` (one line)."""
    path = Path(out)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path}: cannot create its folder: {_oserror(exc)}") from None
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
        if path.name != MARKER:
            record_file(path)  # a file of ours in a marked folder: into its manifest
    except OSError as exc:
        _remove(tmp)
        raise OutputError(f"{path}: could not write the file: {_oserror(exc)}") from None
    except BaseException:
        _remove(tmp)
        raise


def write_text_atomic(out: str | Path, text: str) -> None:
    """Write ``text`` to ``out`` through :func:`atomic_path`."""
    with atomic_path(out) as tmp:
        tmp.write_text(text)


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()
