"""The kernels' two low-level helpers (quadadapt/jit.py): ``stack_zeros`` (scratch in the calling
kernel's frame) and ``unowned`` (borrowed views without reference counts), compiled against
their interpreted meaning (``np.zeros`` and the identity)."""

from __future__ import annotations

import numpy as np
import pytest

from quadadapt.jit import ENABLED, stack_zeros, unowned

if ENABLED:
    from numba import njit
    from numba.core.errors import TypingError

pytestmark = pytest.mark.skipif(not ENABLED, reason="kernels are not compiled here")

WIDTH = 9  # a module constant, as the kernels' PMAX


def _fill(out1, out2, x):
    for j in range(3):
        out1[j] = x[j]
        out2[j] = 2.0 * x[j]


def _scratch(x):
    """Fresh zeros at every call (also in a loop), written through a callee and through the
    arrays taken out of a tuple in a loop."""
    total = np.zeros(4)
    for k in range(x.shape[0]):
        a = stack_zeros(3)
        b = stack_zeros(3)
        big = stack_zeros((3, WIDTH))
        total[3] += a.sum() + b.sum() + big.sum()  # zeros again, though the slot is reused
        _fill(a, b, x[k])
        for rates, scale in ((a, 10.0), (b, 100.0)):
            for j in range(3):
                rates[j] = rates[j] * scale
        big[2, WIDTH - 1] = a[0] + b[2]
        total[0] += a[1]
        total[1] += b[1]
        total[2] += big[2, WIDTH - 1] + big.shape[0] * 1000.0 + big.shape[1]
    return total


def test_stack_zeros_compiled_is_np_zeros():
    glb = dict(_scratch.__globals__, _fill=njit(_fill))  # the same source, its callee compiled too
    compiled = njit(type(_scratch)(_scratch.__code__, glb))
    x = np.arange(12.0).reshape(4, 3) + 1.0
    np.testing.assert_array_equal(compiled(x), _scratch(x))
    assert compiled(x)[3] == 0.0


def test_stack_zeros_refuses_a_shape_known_only_at_run_time():
    @njit
    def bad(n):
        return stack_zeros(n).sum()

    with pytest.raises(TypingError):
        bad(3)


def test_unowned_writes_through_to_the_owner_and_is_the_identity_interpreted():
    @njit
    def bump(a, t):
        a[0] += 1.0
        t[1][0, 0] += 2.0

    def run(a, t, n):
        a, t = unowned(a), unowned(t)
        for _ in range(n):
            bump(a, t)
        return a[0] + t[1][0, 0] + t[0][1]

    compiled = njit(run)
    a, t = np.zeros(3), (np.arange(3.0), np.zeros((2, 2)))
    assert compiled(a, t, 5) == 5.0 + 10.0 + 1.0
    assert a[0] == 5.0 and t[1][0, 0] == 10.0
    b = np.zeros(3)
    assert unowned(b) is b
