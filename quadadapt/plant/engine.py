"""The MuJoCo library the bindings loaded, and its process-wide profiler.

Importing ``mujoco`` (4.0.1) installs a C timer as MuJoCo's ``mjcb_time``, which switches on the
engine's built-in profiler (``MjData.timer``): it reads the clock about a hundred times per RK4
step. ``mujoco.get_mjcb_time()`` still answers None and ``mujoco.set_mjcb_time(None)`` leaves it
in place. On the Table 1 model it is about 30 % of a step (``quadadapt bench`` prints both
floors). Nothing in quadadapt reads ``MjData.timer``, so every flight and every floor steps with
the profiler off (:func:`profiler_off`), and puts it back afterwards.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import threading
from pathlib import Path
from typing import Iterator

import mujoco


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The ``libmujoco`` shared library next to the bindings (the one they loaded: dlopen hands
    back the same handle, the same code and globals)."""
    folder = Path(mujoco.__file__).parent
    names = sorted(p.name for p in folder.glob("libmujoco.so*")) or sorted(p.name for p in folder.glob("libmujoco*.dylib"))
    if not names:
        raise OSError(f"no libmujoco shared library next to {mujoco.__file__}")
    return ctypes.CDLL(os.fspath(folder / names[-1]))


@functools.lru_cache(maxsize=1)
def _timer_slot() -> ctypes.c_void_p | None:
    try:
        return ctypes.c_void_p.in_dll(library(), "mjcb_time")
    except (OSError, ValueError):  # a build without the symbol exported: leave the engine as it is
        return None


_lock = threading.Lock()
_depth = 0
_saved: int | None = None


def profiler_installed() -> bool:
    """Whether MuJoCo's ``mjcb_time`` is set now (the engine's profiler on)."""
    slot = _timer_slot()
    return slot is not None and slot.value is not None


@contextlib.contextmanager
def profiler_off() -> Iterator[None]:
    """MuJoCo's profiler off for the duration, and as it was afterwards (even on error).

    A timer a user installed through ``mujoco.set_mjcb_time`` is theirs and stays. Nested and
    concurrent uses (flights in threads) share one count: the first in takes the timer out, the
    last out puts it back."""
    global _depth, _saved
    slot = _timer_slot()
    if slot is None or mujoco.get_mjcb_time() is not None:
        yield
        return
    with _lock:
        if _depth == 0:
            _saved = slot.value
            slot.value = None
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                slot.value = _saved
                _saved = None
