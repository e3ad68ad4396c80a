"""MuJoCo's ``mj_step`` called from compiled kernels: the driver steps the engine inside one
compiled loop over a block of control periods, with no Python between the periods.

The call goes through the C function's address, passed in as an integer (an intrinsic that
emits an indirect call), not through a ctypes object baked into the compiled code, so the
kernels stay cacheable across processes (the library's address changes from run to run).
``mjcb_control`` must be unset while a kernel steps (a Python callback would be entered from
compiled code): :func:`no_control_callback` sees to it.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
from typing import Iterator

import mujoco

from quadadapt.jit import ENABLED
from quadadapt.plant.engine import library

if ENABLED:
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def _indirect_step(typingctx, fn_addr, m_addr, d_addr):
        """Call ``void f(const mjModel*, mjData*)`` at address ``fn_addr``."""
        sig = types.void(types.int64, types.int64, types.int64)

        def codegen(context, builder, signature, args):
            fa, ma, da = args
            vp = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
            builder.call(builder.inttoptr(fa, fnty.as_pointer()), [builder.inttoptr(ma, vp), builder.inttoptr(da, vp)])
            return context.get_dummy_value()

        return sig, codegen

    from quadadapt.jit import kernel

    @kernel
    def step_engine(fn_addr: int, m_addr: int, d_addr: int, nstep: int) -> None:
        """``nstep`` calls of ``mj_step(m, d)`` (addresses as integers)."""
        for _ in range(nstep):
            _indirect_step(fn_addr, m_addr, d_addr)
else:  # the reference path: the same call through ctypes
    def step_engine(fn_addr: int, m_addr: int, d_addr: int, nstep: int) -> None:
        """``nstep`` calls of ``mj_step(m, d)`` (addresses as integers)."""
        f = _ctypes_step(fn_addr)
        for _ in range(nstep):
            f(m_addr, d_addr)


@functools.lru_cache(maxsize=None)
def _ctypes_step(fn_addr: int):
    return ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(fn_addr)


@functools.lru_cache(maxsize=1)
def mj_step_address() -> int:
    """The address of ``mj_step`` in the MuJoCo library the bindings loaded."""
    return int(ctypes.cast(library().mj_step, ctypes.c_void_p).value)


@contextlib.contextmanager
def no_control_callback() -> Iterator[None]:
    """No ``mjcb_control`` for the duration (put back afterwards, even on error)."""
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(None)
    try:
        yield
    finally:
        mujoco.set_mjcb_control(previous)
