"""Compile the 1 kHz kernels with numba when it is installed (the ``cobot`` extra brings it).

One source for each kernel: compiled (``nopython``, cached on disk next to the module)
with numba, plain Python without it. Plain Python gives the same numbers about ten times
slower (a cycle 187 µs p50 with ``NUMBA_DISABLE_JIT=1`` against 13-25 µs compiled, same
machine and load, ``benchmarks/cobot_cycle.py``): too slow for the 1 kHz cycle.
``CobotController.compiled`` says which one runs.
"""

from __future__ import annotations

from typing import Any, Callable, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

try:
    from numba import njit as _njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - the cobot extra installs numba
    HAVE_NUMBA = False
    _njit = None


def jit(fn: F) -> F:
    """``numba.njit(cache=True, nogil=True)`` or the function itself."""
    if _njit is None:
        return fn
    return _njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]
