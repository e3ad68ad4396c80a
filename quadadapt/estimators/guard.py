"""Runtime isolation of estimators: whatever an estimator raises or returns becomes one line
naming it (``estimators[i] (name, class)``) and the method, never a traceback and never a NaN
that steers the vehicle.

The rule (documented in the README, tested in tests/test_isolation.py):

- **Before flying** (import of a user's module, its constructor, ``reset``, and a first probe of
  ``w1``, ``inertia_kg_m2`` and the optional answers right after ``reset``): a failure is an
  :class:`EstimatorError` (a :class:`~quadadapt.errors.ScenarioError`: ``error: …``, exit 2, no
  run folder).
- **Mid-flight, the control role**: an exception or a bad value (wrong shape, not numbers, not
  finite) ends the flight as *diverged*, its reason naming the estimator, the method and the
  simulated time (:class:`EstimatorFault`, caught by the flight).
- **Mid-flight, a shadow**: it never touches the flight. From the first update at which it
  raises (in any method) or answers a non-finite or malformed estimate, it is *failed* in that
  flight: it is not called again after an exception, its estimates from then on (log column and
  final answer) are NaN, so null in ``summary.json``, and the summary names the method, the time
  and the reason. In a batch an exception fails the shadow in every flight still flying (its
  state is shared); a non-finite row fails it only in that flight.

Ctrl-C: while :func:`watch_sigint` is active (the flight and the import hold it, in the main
thread), a genuine SIGINT is counted before it raises ``KeyboardInterrupt``; a
``KeyboardInterrupt`` that arrives with no SIGINT counted was raised by the estimator itself and
is that estimator's failure. Outside the main thread (a Dask worker's task thread) Python runs
no signal handler, so every ``KeyboardInterrupt`` there is the estimator's own. In the main
thread under a caller's own SIGINT handler (no watch), every ``KeyboardInterrupt`` is taken as a
Ctrl-C and interrupts the run.

Pure Python and numpy: no MuJoCo, YAML or Rerun.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from typing import Any, Callable, Iterator

import numpy as np

from quadadapt.errors import Interrupted, ScenarioError

MESSAGE_MAX = 240  # characters of a user's exception text kept in one line


def one_line(text: Any, limit: int = MESSAGE_MAX) -> str:
    """``text`` on one line (runs of whitespace, newlines included, become one space), at most
    ``limit`` characters (cut with an ellipsis)."""
    try:
        s = " ".join(str(text).split())
    except Exception:  # noqa: BLE001 - a user's __str__ may raise too
        s = "<unprintable>"
    return s if len(s) <= limit else s[: limit - 1] + "…"


def describe_exception(exc: BaseException) -> str:
    """``Type: message`` of a user's exception, one line (``SystemExit(3)`` names its code)."""
    if isinstance(exc, SystemExit):
        return f"SystemExit({one_line(repr(exc.code), 60)})"
    text = one_line(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class EstimatorError(ScenarioError):
    """An estimator failed before the flight started (import, constructor, reset, first probe)."""


class EstimatorFault(Exception):
    """An estimator failed mid-flight: ``label`` (which one), ``method``, ``detail`` (one line),
    ``t_s`` (the simulated time of the update, s)."""

    def __init__(self, label: str, method: str, detail: str, t_s: float | None) -> None:
        self.label, self.method, self.detail, self.t_s = label, method, detail, t_s
        super().__init__(f"{label}: {method} {detail}")


# ---------------------------------------------------------------------------- Ctrl-C
_sigint = {"count": 0, "installed": 0}
_lock = threading.Lock()


_signals = {"count": 0, "last": None}  # every stopping signal (SIGINT, SIGTERM) a handler saw, the last one


def _on_sigint(signum: int, frame: Any) -> None:
    _sigint["count"] += 1
    note_signal(KeyboardInterrupt())
    if dropped_here(frame):
        return  # raising would print "Exception ignored ..." and lose it: the flight's loop raises it
    raise KeyboardInterrupt


def dropped_here(frame: Any, depth: int = 8) -> bool:
    """Whether an exception raised by a signal handler at ``frame`` would be dropped by Python: the
    handler runs inside a ``__del__`` or one of llvmlite's ctypes callbacks (numba loading its
    cache), where Python prints "Exception ignored ..." instead of raising."""
    while frame is not None and depth > 0:
        code = frame.f_code
        if code.co_name == "__del__" or "llvmlite" in code.co_filename:
            return True
        frame, depth = frame.f_back, depth - 1
    return False


def note_signal(exc: BaseException) -> None:
    """Record, from a signal handler, the exception it is about to raise: Python drops an exception
    raised from a handler that ran inside a ``__del__`` or a ctypes callback ("Exception
    ignored ..."), and :func:`raise_lost_signal` raises it again where it is safe."""
    _signals["count"] += 1
    _signals["last"] = exc


def signal_count() -> int:
    return _signals["count"]


def signal_behind(exc: BaseException, since: int) -> BaseException | None:
    """The stopping signal's exception when ``exc`` is what a signal turned into: numba converts a
    KeyboardInterrupt raised while it unboxes a kernel's arguments into a TypeError (or a
    SystemError), measured on about 1 in 8 Ctrl-Cs of a sweep. None when no signal arrived after
    ``since`` (the error is a real one)."""
    if isinstance(exc, (TypeError, SystemError)) and _signals["count"] != since:
        last = _signals["last"]
        return last if isinstance(last, BaseException) else KeyboardInterrupt()
    return None


def raise_lost_signal(since: int) -> None:
    """Raise the stopping signal's exception (KeyboardInterrupt, or Interrupted) that arrived
    after ``since`` (:func:`signal_count`) but never reached the loop calling this: a loop that
    is still running after a handler raised lost it. Measured: 2 of 60 Ctrl-Cs early in a run
    landed in numba's cache loading and were dropped, and the flight ran to its end with exit 0."""
    if _signals["count"] != since:
        exc = _signals["last"]
        raise exc if isinstance(exc, BaseException) else KeyboardInterrupt


@contextlib.contextmanager
def watch_sigint() -> Iterator[None]:
    """Count genuine SIGINTs while active (re-entrant; a no-op outside the main thread or when
    the caller installed its own SIGINT handler)."""
    installed = False
    if threading.current_thread() is threading.main_thread():
        with _lock:
            current = signal.getsignal(signal.SIGINT)
            if current is _on_sigint:
                _sigint["installed"] += 1
                installed = True
            elif current is signal.default_int_handler:
                signal.signal(signal.SIGINT, _on_sigint)
                _sigint["installed"] = 1
                installed = True
    try:
        yield
    finally:
        if installed:
            with _lock:
                _sigint["installed"] -= 1
                if _sigint["installed"] == 0 and signal.getsignal(signal.SIGINT) is _on_sigint:
                    signal.signal(signal.SIGINT, signal.default_int_handler)


def genuine(exc: BaseException, sigints_before: int) -> bool:
    """Whether ``exc`` must pass through an estimator's guard: a Ctrl-C (a SIGINT arrived since
    ``sigints_before``, or nothing watches SIGINT) or a signal's :class:`Interrupted`."""
    if isinstance(exc, Interrupted):
        return True
    if isinstance(exc, KeyboardInterrupt):
        if threading.current_thread() is not threading.main_thread():
            return False  # Python runs signal handlers in the main thread only: this one was raised
        return _sigint["count"] != sigints_before or _sigint["installed"] == 0
    return not isinstance(exc, (Exception, SystemExit))  # GeneratorExit and the like


def sigint_count() -> int:
    return _sigint["count"]


def call_user(fn: Callable[[], Any], on_error: Callable[[BaseException], BaseException]) -> Any:
    """``fn()``, with any exception it raises (SystemExit and a self-raised KeyboardInterrupt
    included) replaced by ``on_error(exc)``; a genuine Ctrl-C or signal passes through."""
    before = _sigint["count"]
    try:
        return fn()
    except BaseException as exc:  # noqa: BLE001 - a user's code: anything, reported in one line
        if genuine(exc, before):
            raise
        raise on_error(exc) from None


# ---------------------------------------------------------------------------- values
def _kind(value: Any) -> str:
    if value is None:
        return "None"
    if isinstance(value, (str, bytes)):
        return f"a {type(value).__name__} {one_line(repr(value), 40)}"
    return f"a {type(value).__name__}"


class BadValue(ValueError):
    """An estimator's answer is not what the interface asks for (the message says why)."""


def components(value: Any, n: int | None) -> tuple:
    """An estimator's answer as three components: floats for one flight (``n`` None), floats or
    (n,) arrays for a batch of n. Raises :class:`BadValue` with what is wrong (one line)."""
    if value is None or isinstance(value, (str, bytes, dict)):
        raise BadValue(f"returned {_kind(value)}, expected 3 numbers")
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001 - a ragged or exotic value
        raise BadValue(f"returned {_kind(value)} that is not an array of numbers, expected 3 numbers") from None
    if arr.dtype.kind not in "biuf":
        raise BadValue(f"returned {_kind(value)} of {arr.dtype.kind!r} values (dtype {arr.dtype}), expected 3 numbers")
    if n is None:
        if arr.shape != (3,):
            raise BadValue(f"returned shape {arr.shape}, expected (3,)")
        a = arr.astype(float)
        return float(a[0]), float(a[1]), float(a[2])
    if arr.shape == (3,):
        a = arr.astype(float)
        return float(a[0]), float(a[1]), float(a[2])
    if arr.shape not in ((3, n), (3, 1)):
        raise BadValue(f"returned shape {arr.shape}, expected (3,) or (3, {n})")
    a = arr.astype(float)
    return tuple(a[i] if arr.shape[1] == n else float(a[i, 0]) for i in range(3))


def finite_components(values: tuple) -> bool:
    """Every entry of the components is finite (floats: one sum, then exact on doubt)."""
    try:
        s = sum(values)
        if isinstance(s, float) and math.isfinite(s):
            return True
    except TypeError:
        pass
    return all(bool(np.all(np.isfinite(c))) for c in values)


def nonfinite_rows(values: tuple, n: int) -> np.ndarray:
    """(n,) mask of the flights where some component is not finite."""
    bad = np.zeros(n, dtype=bool)
    for c in values:
        bad |= ~np.isfinite(np.broadcast_to(np.asarray(c, dtype=float), (n,)))
    return bad


def fmt(values: tuple, row: int | None = None) -> str:
    def one(c):
        return float(c if np.ndim(c) == 0 else (c[row] if row is not None and len(c) > 1 else c[0]))
    try:
        return "(" + ", ".join(f"{one(c):.6g}" for c in values) + ")"
    except Exception:  # noqa: BLE001
        return "(?)"


# ---------------------------------------------------------------------------- the guard
OPTIONAL = ("ci95_kg_m2", "products_kg_m2", "torque_bias_nm")


def unguarded(est: Any) -> Any:
    """The estimator behind a guard (or the estimator itself)."""
    return est.inner if isinstance(est, Guarded) else est


class Guarded:
    """An estimator behind a guard (see the module docstring for the rule). ``role``:
    ``control`` (faults raise :class:`EstimatorFault`) or ``shadow`` (faults mark it failed).
    ``n``: flights (None: one flight, float components). ``check_values``: validate the type and
    shape of every answer (a user's class); built-in estimators are only checked for finiteness."""

    def __init__(self, inner: Any, label: str, role: str, n: int | None, check_values: bool,
                 name: str | None = None) -> None:
        self.inner, self.label, self.role = inner, label, role
        self.check_values = check_values
        self.name = name if name is not None else inner.name
        self.t_s: float | None = None  # the last update's time
        self.dead = False  # raised: not called again (its state is unknown)
        self._size(n)

    def _size(self, n: int | None) -> None:
        self.n = n
        self.failures: list[dict | None] = [None] * (1 if n is None else n)  # per flight: method, at_s, reason
        self._nan = (math.nan,) * 3 if n is None else tuple(np.full(n, np.nan) for _ in range(3))

    # -- failure bookkeeping ----------------------------------------------------------------
    def _fault(self, method: str, detail: str, rows: np.ndarray | None = None, dead: bool = True) -> None:
        if self.role == "control":
            raise EstimatorFault(self.label, method, detail, self.t_s)
        when = self.t_s
        idx = range(len(self.failures)) if rows is None else np.flatnonzero(rows)
        for j in idx:
            if self.failures[j] is None:
                self.failures[j] = {"method": method, "at_s": when, "reason": f"{self.label}: {method} {detail}"}
        # Failed in every flight: nothing left to compute (and nothing it does can matter).
        self.dead = self.dead or dead or all(f is not None for f in self.failures)

    def failed_mask(self) -> np.ndarray:
        return np.array([f is not None for f in self.failures])

    def failure(self, j: int = 0) -> dict | None:
        return self.failures[j if len(self.failures) > 1 else 0]

    def _call(self, method: str, fn: Callable[[], Any]) -> Any:
        def on_error(exc: BaseException) -> _Raised:
            if isinstance(exc, BadValue):
                return _Raised(method, str(exc))
            return _Raised(method, f"raised {describe_exception(exc)}")
        return call_user(fn, on_error)

    def _answer(self, method: str, getter: Callable[[], Any], optional: bool = False) -> tuple | None:
        """A guarded, checked answer (components), or NaN for a failed shadow."""
        if self.dead:
            return None if optional else self._nan

        def checked() -> Any:  # the check too runs the user's code (__array__, __len__, ...)
            value = getter()
            if (optional and value is None) or not self.check_values:
                return value
            return components(value, self.n)

        try:
            value = self._call(method, checked)
            if optional and value is None:
                return None
        except _Raised as bad:
            self._fault(bad.method, bad.detail)
            return None if optional else self._nan
        if not optional and self.role == "shadow":
            value = self._mask_failed(method, value)
        return value

    def _mask_failed(self, method: str, value: tuple) -> tuple:
        """A shadow's estimate with its failed flights (now or before) set to NaN."""
        if self.n is None:
            if self.failures[0] is None and not finite_components(value):
                self._fault(method, f"returned a non-finite estimate {fmt(value)}", dead=False)
            return self._nan if self.failures[0] is not None else value
        if finite_components(value) and not any(self.failures):
            return value
        bad = nonfinite_rows(value, self.n)
        new = bad & ~self.failed_mask()
        if new.any():
            j = int(np.flatnonzero(new)[0])
            self._fault(method, f"returned a non-finite estimate {fmt(value, j)}", rows=new, dead=False)
        failed = self.failed_mask()
        return tuple(np.where(failed, np.nan, np.broadcast_to(np.asarray(c, dtype=float), (self.n,))) for c in value)

    # -- the interface ----------------------------------------------------------------------
    def reset(self, w1_0: Any, inertia_0_kg_m2: Any) -> None:
        """Reset, then probe every answer once: any failure here is an :class:`EstimatorError`."""
        first = inertia_0_kg_m2[0]
        self._size(None if np.ndim(first) == 0 else len(first))  # one flight: floats; a batch: (N,)
        role, self.role = self.role, "control"  # before the flight every failure is fatal
        try:
            self._call("reset()", lambda: self.inner.reset(w1_0, inertia_0_kg_m2))
            for method in ("w1", "inertia_kg_m2"):
                value = self._answer(method, lambda m=method: getattr(self.inner, m))
                if not finite_components(value):
                    raise _Raised(method, f"returned a non-finite value {fmt(value)} right after reset()")
            for method in OPTIONAL:
                self._answer(f"{method}()", lambda m=method: getattr(self.inner, m)(), optional=True)
        except (_Raised, EstimatorFault) as exc:
            method, detail = (exc.method, exc.detail)
            raise EstimatorError(f"{self.label}: {method} {detail}") from None
        finally:
            self.role = role

    def update(self, sig: Any, dt_s: float) -> None:
        # The hot path (every control period, every estimator): one try, no extra calls.
        self.t_s = sig.t_s
        if self.dead:
            return
        before = _sigint["count"]
        try:
            self.inner.update(sig, dt_s)
        except BaseException as exc:  # noqa: BLE001 - an estimator's failure, reported in one line
            if genuine(exc, before):
                raise
            self._fault("update()", f"raised {describe_exception(exc)}")
            return
        if self.role != "shadow":
            return
        if self.check_values:  # a user's class: the full check
            self.inertia_kg_m2  # noqa: B018 - the check is the point
            return
        try:  # a built-in shadow: found non-finite at the update that made it so
            value = self.inner.inertia_kg_m2
        except BaseException as exc:  # noqa: BLE001
            if genuine(exc, before):
                raise
            self._fault("inertia_kg_m2", f"raised {describe_exception(exc)}")
            return
        if not finite_components(value) or (self.n is not None and any(self.failures)):
            self._mask_failed("inertia_kg_m2", value)

    @property
    def w1(self) -> Any:
        return self._answer("w1", lambda: self.inner.w1)

    @property
    def inertia_kg_m2(self) -> Any:
        return self._answer("inertia_kg_m2", lambda: self.inner.inertia_kg_m2)

    def ci95_kg_m2(self) -> Any:
        return self._optional("ci95_kg_m2")

    def products_kg_m2(self) -> Any:
        return self._optional("products_kg_m2")

    def torque_bias_nm(self) -> Any:
        return self._optional("torque_bias_nm")

    def _optional(self, method: str) -> Any:
        fn = getattr(self.inner, method, None)
        if fn is None:
            return None
        value = self._answer(f"{method}()", fn, optional=True)
        if value is not None and self.role == "shadow" and any(self.failures):
            failed = self.failed_mask()
            if self.n is None:
                return self._nan
            value = tuple(np.where(failed, np.nan, np.broadcast_to(np.asarray(c, dtype=float), (self.n,))) for c in value)
        return value

    @property
    def adapting(self) -> Any:
        if self.dead:
            return False
        try:
            value = self._call("adapting", lambda: getattr(self.inner, "adapting", True))
            if self.check_values and not (isinstance(value, (bool, int, float, np.bool_, np.number))
                                          or (isinstance(value, np.ndarray) and value.dtype.kind in "biuf")):
                raise _Raised("adapting", f"returned {_kind(value)}, expected a bool")
        except _Raised as bad:
            self._fault(bad.method, bad.detail)
            return False
        return value

    def diagnostics(self) -> dict[str, Any]:
        try:
            return self._call("diagnostics()", lambda: dict(self.inner.diagnostics()))
        except _Raised:
            return {}


class _Raised(Exception):
    def __init__(self, method: str, detail: str) -> None:
        super().__init__(f"{method} {detail}")
        self.method, self.detail = method, detail


def guard(est: Any, label: str, role: str, n: int | None, check_values: bool = False) -> Guarded:
    """``est`` behind a guard (an already guarded one gets the role; its label and size stay)."""
    if isinstance(est, Guarded):
        est.role = role
        return est
    return Guarded(est, label, role, n, check_values)
