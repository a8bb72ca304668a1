"""Optional compilation of the model's hot path with numba.

The physics is written once, as plain functions over floats and tuples of floats. When
numba is installed those functions are compiled (``njit``, cached on disk next to the
package); without numba, or with ``NUMBA_DISABLE_JIT=1``, the very same functions run as
plain Python. Each compiled function keeps the plain one as ``.py_func``, which the tests
use to check that both paths give the same results.
"""

from __future__ import annotations

from typing import Callable, TypeVar

F = TypeVar('F', bound=Callable)

try:
    import numba
except ImportError:  # pragma: no cover - exercised by a subprocess test
    numba = None

#: True when the hot path is compiled.
COMPILED = numba is not None and not numba.config.DISABLE_JIT


def kernel(function: F) -> F:
    """Compile ``function`` with numba if available, else return it unchanged.

    Parameters
    ----------
    function : callable
        A function of floats, ints, bools and tuples of them, with no Python objects.

    Returns
    -------
    callable
        The compiled function (its plain version as ``.py_func``) or ``function``.
    """
    if numba is None:
        return function
    return numba.njit(cache=True, nogil=True)(function)


def specialised(function: Callable, *args: object) -> Callable:
    """Return ``function`` compiled for the types of ``args``, to be called without dispatch.

    A call through a numba dispatcher first works out the types of its arguments: for a
    kernel of motor_node's physics loop, whose constants are nested tuples with an
    array, that is most of the cost of a call from a thread that has just woken (about
    15 us of the 40 of a tick's integration call here). The compiled entry point of
    one signature skips it; it must then be called with arguments of the same types as
    ``args`` (it converts numbers as a compiled call does).

    Parameters
    ----------
    function : callable
        A :func:`kernel`.
    *args
        Arguments of the calls to come; ``function`` is called once with them.

    Returns
    -------
    callable
        The entry point for these argument types, or ``function`` itself when it is
        not compiled.
    """
    function(*args)
    if not COMPILED:
        return function
    signature = tuple(function.typeof_pyval(arg) for arg in args)
    return function.overloads[signature].entry_point
