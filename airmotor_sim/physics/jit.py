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
