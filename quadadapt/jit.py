"""The stage form: every per-update stage (sensors, attitude filter, mocap, delays, wind, the
control law and mixer, every estimator, the recorder's bookkeeping) is written once, as plain
Python functions over numpy arrays, and compiled with numba.

A *kernel* is a function decorated with :func:`kernel`:

* its arguments are numpy arrays (float64, int64 or bool), Python floats/ints/bools, or tuples
  of those; no objects, no None, no dicts: what a stage needs is packed into arrays by the
  stage's own ``pack``/``reset`` code in Python;
* it loops over the N flights of a batch explicitly (``for i in range(n)``) and updates its
  state arrays in place (state: float64 ``(N, width)`` with named column offsets in its module);
* it draws random numbers only from pre-drawn blocks (:class:`quadadapt.seeding.BlockNormal`:
  the caller runs ``ensure()``, the kernel reads ``buffer[i, cursor[0], :]`` and increments
  ``cursor[0]`` once);
* it uses ``math`` functions and arithmetic in the order the reference writes them, so that the
  compiled and the interpreted runs of the same function agree bit for bit.

The Python classes of each stage (``Gyro``, ``MahonyFilter``, ``RLSEstimator``, ...) hold the
arrays and call their kernels: one source. The compiled driver (:mod:`quadadapt.sim.compiled`)
calls the same kernels inside one compiled period update. ``NUMBA_DISABLE_JIT=1`` (or numba
missing) runs every kernel as the plain Python it is written in: the reference path, to read
and to debug.

numba compiles with ``cache=True`` (the first run of a fresh install compiles for a few
seconds and writes ``__pycache__``; later runs load the cache), ``error_model="numpy"``
(a division by zero gives inf/NaN as numpy does, instead of raising) and no fast-math (IEEE
arithmetic, no fused multiply-add contraction), so results are those of the interpreted code.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)

try:  # numba is a dependency; without it (or with NUMBA_DISABLE_JIT=1) kernels run interpreted
    import numba as _numba
except ImportError:  # pragma: no cover - exercised by the reference-path test through the env var
    _numba = None


def source_digest() -> str:
    """A digest of every Python source of the package (16 hex digits)."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where compiled kernels are cached: per numba version and per digest of the package's
    sources. numba checks only a cached function's own file, not the kernels it calls in other
    files, so one folder per source digest is what keeps a changed callee from running stale."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    version = _numba.__version__ if _numba is not None else "none"
    return base / "quadadapt" / "numba" / f"{version}-{source_digest()}"


if _numba is not None and not os.environ.get("NUMBA_CACHE_DIR"):
    # Read when each kernel is decorated (numba's cache locator), so set before any of them.
    _numba.config.CACHE_DIR = os.fspath(cache_dir())

ENABLED: bool = _numba is not None and os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")
"""True when kernels are compiled (numba importable and NUMBA_DISABLE_JIT unset)."""


def kernel(fn: F) -> F:
    """Compile ``fn`` as a stage kernel (see the module docstring); identity when disabled."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


def _zeros(shape):
    import numpy as np
    return np.zeros(shape)


if ENABLED:
    from llvmlite import ir as _ir
    from numba import types as _types
    from numba.core import cgutils as _cgutils
    from numba.core.extending import _Intrinsic
    from numba.np.arrayobj import make_array as _make_array
    from numba.np.arrayobj import populate_array as _populate_array

    def _stack_typing(typingctx, shape):
        if isinstance(shape, _types.IntegerLiteral):
            dims = (shape.literal_value,)
        elif isinstance(shape, _types.BaseTuple) and shape.types and all(
                isinstance(t, _types.IntegerLiteral) for t in shape.types):
            dims = tuple(t.literal_value for t in shape.types)
        else:
            return None  # numba then says no implementation matches: the shape must be constant
        arrty = _types.Array(_types.float64, len(dims), "C")

        def codegen(context, builder, sig, args):
            count = 1
            for d in dims:
                count *= d
            # In the function's entry block (alloca_once): one slot per call site, not per call.
            ptr = _cgutils.alloca_once(builder, _ir.DoubleType(), size=_ir.Constant(_ir.IntType(64), max(count, 1)))
            _cgutils.memset(builder, ptr, _ir.Constant(_ir.IntType(64), 8 * count), 0)
            ary = _make_array(arrty)(context, builder)
            intp = context.get_value_type(_types.intp)
            strides, step = [], 8
            for d in reversed(dims):
                strides.insert(0, _ir.Constant(intp, step))
                step *= d
            _populate_array(ary, data=ptr, shape=_cgutils.pack_array(builder, [_ir.Constant(intp, d) for d in dims]),
                            strides=_cgutils.pack_array(builder, strides), itemsize=_ir.Constant(intp, 8), meminfo=None)
            return ary._getvalue()

        return arrty(shape), codegen

    class _StackZeros(_Intrinsic):
        """numba's intrinsic, also callable from Python (where it is np.zeros), so that a
        kernel's ``.py_func`` (the interpreted reference) runs as it is written."""

        def __call__(self, shape):
            return _zeros(shape)

    stack_zeros = _StackZeros("stack_zeros", _stack_typing)
    stack_zeros._register()

    def _strippable(ty) -> bool:
        if isinstance(ty, _types.Array):
            return True
        return isinstance(ty, _types.BaseTuple) and all(_strippable(t) for t in ty.types)

    def _strip(context, builder, ty, val):
        if isinstance(ty, _types.Array):
            ary = _make_array(ty)(context, builder, value=val)
            ary.meminfo = _cgutils.get_null_value(ary.meminfo.type)
            ary.parent = _cgutils.get_null_value(ary.parent.type)
            return ary._getvalue()
        for i, t in enumerate(ty.types):
            val = builder.insert_value(val, _strip(context, builder, t, builder.extract_value(val, i)), i)
        return val

    def _unowned_typing(typingctx, x):
        if not _strippable(x):
            return None
        return x(x), lambda context, builder, sig, args: _strip(context, builder, sig.args[0], args[0])

    class _Unowned(_Intrinsic):
        def __call__(self, x):
            return x

    unowned = _Unowned("unowned", _unowned_typing)
    unowned._register()
else:
    stack_zeros = _zeros

    def unowned(x):
        return x

unowned.__doc__ = """``unowned(x)``: the array ``x`` (or a tuple of arrays, nested) as a borrowed view, the same
data without numba's reference to its owner, so that passing it on costs no atomic reference
counts (numba counts a reference for every array argument of every kernel call: measured, about
1,000 a control period of zoo-identify, a fifth of its time). Only for a kernel's own use while
the owner (its caller's argument) lives: never returned or stored. Interpreted: ``x`` itself."""

stack_zeros.__doc__ = """``stack_zeros(shape)``: a float64 C-order array of zeros of a *constant* shape (an int,
or a tuple of ints known when the kernel compiles: literals or module constants such as PMAX),
a kernel's scratch. Compiled, it lives in the calling kernel's stack frame, without numba's heap
allocation and its reference counts (measured: 40 ns against 4 ns for two arrays);
interpreted, it is ``np.zeros(shape)``. It must not outlive the kernel that asks for it (never
returned or stored), and each call gives zeros again (one slot per call site, reused in a loop)."""
