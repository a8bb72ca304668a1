"""Optional compilation of the model's hot path with numba.

The physics is written once, as plain functions over floats and tuples of floats. When
numba is installed those functions are compiled (``njit``) and cached on disk; without
numba, or with ``NUMBA_DISABLE_JIT=1``, the very same functions run as plain Python. Each
compiled function keeps the plain one as ``.py_func``, which the tests use to check that
both paths give the same results.

Where the compiled code is cached is numba's choice, first that applies:
``NUMBA_CACHE_DIR`` if set; ``__pycache__`` next to the installed modules if writable;
else numba's user-wide cache, ``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba`` (an install
the user cannot write, such as ``/opt/ros``, so compiles once per user and machine).
Where none is writable the kernels are compiled without a cache, at every start.
Compiling all kernels takes several seconds; loading them from the cache a fraction of
one. :func:`on_first_compile` tells a caller when a compilation starts (a cache miss).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterator, TypeVar

F = TypeVar('F', bound=Callable)

try:
    import numba
    from numba.core import event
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
    try:
        return numba.njit(cache=True, nogil=True)(function)
    except RuntimeError as exc:            # no writable cache directory at all
        if 'cannot cache function' not in str(exc):
            raise
        return numba.njit(nogil=True)(function)


@contextmanager
def on_first_compile(callback: Callable[[str | None], None]) -> Iterator[None]:
    """Call ``callback`` once, as the first of this package's kernels starts compiling.

    numba compiles a kernel when it is first called and the on-disk cache does not hold
    it (loading from the cache compiles nothing), so the callback runs only when the
    block is going to take seconds: on the first start after an install, or at every
    start without a writable cache directory. Without numba the block just runs.

    Parameters
    ----------
    callback : callable
        Called with the directory the kernel will be cached in (None: no cache).

    Yields
    ------
    None
    """
    if not COMPILED:
        yield
        return
    listener = _FirstCompile(callback)
    with event.install_listener('numba:compile', listener):
        yield


if numba is not None:
    class _FirstCompile(event.Listener):
        """A numba compile-event listener that calls back on its first kernel of ours."""

        def __init__(self, callback: Callable[[str | None], None]) -> None:
            self._callback: Callable[[str | None], None] | None = callback

        def on_start(self, compile_event: event.Event) -> None:
            dispatcher = compile_event.data['dispatcher']
            if (self._callback is not None
                    and dispatcher.py_func.__module__.startswith(__package__)):
                callback, self._callback = self._callback, None
                callback(dispatcher.stats.cache_path)

        def on_end(self, compile_event: event.Event) -> None:
            """Nothing to do when a compilation ends."""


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
