"""How mjlos compiles: the ``njit`` decorator every compiled function uses, and a fast ``exp``.

Every equation of the method is one small function decorated with :func:`njit`; the compiled
controller step composes them. ``NUMBA_DISABLE_JIT=1`` runs the very same functions as plain
Python (slow, but steppable in a debugger); only :func:`exp_fast` is swapped for ``math.exp``
there, because its bit manipulation needs the compiler.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import struct
from pathlib import Path

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

__all__ = ["JIT_DISABLED", "exp_fast", "njit", "pin", "records"]

JIT_DISABLED = bool(numba.config.DISABLE_JIT)


def _numba_cache_dir() -> None:
    """Keep numba's on-disk cache in a folder named by a hash of mjlos's compiled sources.

    Numba checks a cached function against its own file only, not against the functions it
    inlined from other files; keying the folder on every source file means an edit anywhere
    recompiles, never reuses stale machine code. ``NUMBA_CACHE_DIR`` set by the user wins.
    Runs here, where numba is first imported, before anything is compiled.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    pkg = Path(__file__).resolve().parents[1]  # mjlos/: its compiled code is in core/, sim/
    h = hashlib.sha256()
    for d in (pkg / "core", pkg / "sim", pkg / "baselines", pkg.parent / "baselines"):
        for f in sorted(d.glob("*.py")) if d.is_dir() else ():
            h.update(f.name.encode() + f.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = base / "mjlos" / f"numba-{h.hexdigest()[:16]}"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # numba falls back to __pycache__ beside the sources
    numba.config.CACHE_DIR = str(path)


_numba_cache_dir()

# error_model="numpy": a division by zero gives inf/nan instead of raising, so loops with a
# division vectorise (every division in mjlos has a nonzero divisor or its lane is discarded).
njit = functools.partial(numba.njit, cache=True, nogil=True, error_model="numpy")


@intrinsic
def _f64_from_bits(typingctx, x):
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@intrinsic
def _bits_of_f64(typingctx, x):
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _fma(typingctx, a, b, c):
    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return types.float64(types.float64, types.float64, types.float64), codegen


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 split in two (fdlibm's constants)
_LN2_LO = 1.90821492927058770002e-10
_SHIFT = 6755399441055744.0  # 1.5 · 2^52: adding it rounds t·log2(e) to an integer in the low bits
_SCALE_ADD = 1023 - struct.unpack("<q", struct.pack("<d", _SHIFT))[0]  # bias minus _SHIFT's bits
_T_MIN = -708.39  # exp(-708.39) ≈ 2.2e-308, the smallest normal double
# exp(r) on |r| <= ln2/2: degree-11 interpolant at the Chebyshev nodes (relative error 1.7e-17).
_C = (
    1.0,
    1.0,
    0.5000000000000019,
    0.16666666666666688,
    0.04166666666648848,
    0.008333333333316305,
    0.0013888888952223396,
    0.00019841269896033603,
    2.480148556552001e-05,
    2.7557235967896475e-06,
    2.7632613796920517e-07,
    2.5111549891861688e-08,
)


@njit
def _exp_poly(t: float) -> float:
    tc = max(t, _T_MIN)
    kf = _fma(tc, _LOG2E, _SHIFT)
    k = kf - _SHIFT
    r = _fma(k, -_LN2_LO, _fma(k, -_LN2_HI, tc))
    p = _C[11]
    p = _fma(r, p, _C[10])
    p = _fma(r, p, _C[9])
    p = _fma(r, p, _C[8])
    p = _fma(r, p, _C[7])
    p = _fma(r, p, _C[6])
    p = _fma(r, p, _C[5])
    p = _fma(r, p, _C[4])
    p = _fma(r, p, _C[3])
    p = _fma(r, p, _C[2])
    p = _fma(r, p, _C[1])
    p = _fma(r, p, _C[0])
    y = p * _f64_from_bits((_bits_of_f64(kf) + _SCALE_ADD) << 52)
    return 0.0 if t < _T_MIN else y


def _exp_python(t: float) -> float:
    return math.exp(t) if t >= _T_MIN else 0.0


if JIT_DISABLED:
    exp_fast = _exp_python
else:
    exp_fast = _exp_poly
exp_fast.__doc__ = """``exp(t)`` for ``t <= 709`` within 1 ulp (the soft-min and softmax terms).

Compiled, it is a branch-free polynomial, so the loops of eq. 14 over S × N samples vectorise;
below the smallest normal double (``t < −708.39``) it returns 0.
"""


def pin(dispatcher, *example_args) -> None:
    """Compile ``dispatcher`` for the types of ``example_args`` (or load it from the cache), then
    allow no other specialisation: a call with other types raises ``TypeError`` at once instead
    of compiling for seconds (callers convert their input and retry)."""
    if JIT_DISABLED or not dispatcher._can_compile:
        return
    dispatcher.compile(tuple(numba.typeof(a) for a in example_args))
    dispatcher.disable_compile()


def records(n: int, dtype) -> np.ndarray:
    """``n`` zeroed records of a structured ``dtype`` for the compiled code, which reads their
    fields by name (``p.kappa``). Interpreted (``NUMBA_DISABLE_JIT=1``) they are a ``recarray``,
    whose records allow the same attribute access in plain Python."""
    out = np.zeros(n, dtype)
    return out.view(np.recarray) if JIT_DISABLED else out
