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

Each kernel is a :class:`Kernel`: the compiled dispatcher and the plain function, and a
call runs the variant in force in the process. A process starts on the compiled ones;
:func:`use_plain` puts it on the plain ones, so that a node can go live at once on a
cold cache while the compiled ones are made elsewhere (:mod:`airmotor_sim.driver.warmup`
compiles them in a child process, which holds no lock of this one), then
:func:`load_signatures` loads them from the cache and :func:`use_compiled` switches
back between two ticks. Both variants are the same source functions; inside a plain one
the calls of other kernels are plain too, inside a compiled one they are compiled.
"""

from __future__ import annotations

import functools
import inspect
import time
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Mapping, TypeVar

import numpy as np

F = TypeVar('F', bound=Callable)

try:
    import numba
    from numba.core import event
    from numba.extending import overload, typeof_impl
except ImportError:  # pragma: no cover - exercised by a subprocess test
    numba = None

#: True when the hot path is compiled.
COMPILED = numba is not None and not numba.config.DISABLE_JIT


class Kernel:
    """A physics function with its two variants, called as the one in force.

    Parameters
    ----------
    py_func : callable
        The plain function.
    dispatcher : numba dispatcher
        Its compiled variant.

    Attributes
    ----------
    py_func : callable
        The plain function (its calls of other kernels run the variant in force, as
        every call does).
    dispatcher : numba dispatcher
        The compiled variant: numba types a kernel as this dispatcher, so compiled
        kernels call each other directly.
    called_from_python : bool
        Whether Python code called it before the first :func:`use_plain` (compiled code
        calls the dispatcher; a kernel called only from there is compiled into each
        caller's cached code).
    """

    def __init__(self, py_func: Callable, dispatcher: Any) -> None:
        functools.update_wrapper(self, py_func)
        self.py_func = py_func
        self.dispatcher = dispatcher
        self.called_from_python = False
        self._call: Callable = self._first_call

    def __call__(self, *args: Any) -> Any:
        return self._call(*args)

    def _first_call(self, *args: Any) -> Any:
        self.called_from_python = True
        self._call = self.dispatcher
        return self.dispatcher(*args)

    @property
    def name(self) -> str:
        """The module and qualified name of the function."""
        return f'{self.py_func.__module__}.{self.py_func.__qualname__}'


#: Every kernel of the package, by :attr:`Kernel.name`.
_KERNELS: dict[str, Kernel] = {}


def kernel(function: F) -> F:
    """Compile ``function`` with numba if available, else return it unchanged.

    Parameters
    ----------
    function : callable
        A function of floats, ints, bools and tuples of them, with no Python objects.

    Returns
    -------
    callable
        A :class:`Kernel` of ``function`` (its plain version as ``.py_func``), or
        ``function`` itself without numba.
    """
    if not COMPILED:
        return function
    try:
        dispatcher = numba.njit(cache=True, nogil=True)(function)
    except RuntimeError as exc:            # no writable cache directory at all
        if 'cannot cache function' not in str(exc):
            raise
        dispatcher = numba.njit(nogil=True)(function)
    wrapped = Kernel(function, dispatcher)
    _KERNELS[wrapped.name] = wrapped
    return wrapped


def by_state(argument: str) -> Callable[[F], F]:
    """Make a function one operation with an implementation per kind of model state.

    The lumped model's state is a tuple of floats, the cell model's a numpy array; the
    integrators' step loop is written once over operations of this kind. The decorated
    function (a stub: its name, arguments and docstring; its body is not run) calls the
    implementation registered with ``.register(array)`` for the kind of its argument
    ``argument``: chosen at the call in plain code, at compile time in compiled code (a
    numba overload, so that the callers stay cacheable and call it directly).

    Parameters
    ----------
    argument : str
        The name of the stub's argument whose kind selects the implementation.

    Returns
    -------
    callable
        The decorator.
    """
    def decorate(stub: F) -> F:
        position = list(inspect.signature(stub).parameters).index(argument)
        implementations: dict[bool, Callable] = {}

        @functools.wraps(stub)
        def operation(*args: Any) -> Any:
            return implementations[isinstance(args[position], np.ndarray)](*args)

        def register(array: bool) -> Callable[[F], F]:
            def add(implementation: F) -> F:
                implementations[array] = implementation
                return implementation
            return add

        operation.register = register                  # type: ignore[attr-defined]
        if numba is not None:
            @overload(operation, strict=False)
            def _typed(*types: Any) -> Callable:
                chosen = implementations[isinstance(types[position], numba.types.Array)]
                return getattr(chosen, 'py_func', chosen)
        return operation                               # type: ignore[return-value]
    return decorate


if numba is not None:
    @typeof_impl.register(Kernel)
    def _typeof_kernel(value: Kernel, _context: object) -> object:
        return numba.types.Dispatcher(value.dispatcher)


def compiled_in_force() -> bool:
    """Return True when calls of the kernels run their compiled variants."""
    return COMPILED and not _plain_in_force


def loaded() -> bool:
    """Return True once any kernel has a compiled variant in this process (compiled or
    loaded from the cache)."""
    return any(k.dispatcher.overloads for k in _KERNELS.values())


#: Whether the plain variants are in force (:func:`use_plain`, :func:`use_compiled`).
_plain_in_force = False


def use_plain() -> None:
    """Run the plain variants of every kernel from now on, in the whole process."""
    global _plain_in_force
    _plain_in_force = True
    for k in _KERNELS.values():
        k._call = k.py_func


def use_compiled() -> None:
    """Run the compiled variants of every kernel from now on (the start's default).

    Load them first (:func:`load_signatures`): a variant that is not there yet is
    compiled at its first call.
    """
    global _plain_in_force
    _plain_in_force = False
    for k in _KERNELS.values():
        k._call = k.dispatcher


def start_compiler() -> None:
    """Do numba's own start-up now: the tables of its code generator (half a second).

    The first compilation or cache load does it otherwise, holding the interpreter lock
    for long stretches (imports); a node does it before it goes live, so that loading the
    kernels beside its running loop later does not stall the loop.
    """
    if COMPILED:
        from numba.core.registry import cpu_target
        cpu_target.target_context.refresh()


def signatures() -> dict[str, list]:
    """Return the signatures of the kernels Python code called in this process.

    Only those need loading in another process: the cached code of each holds that of
    the kernels it calls (loading all would take the interpreter lock three times as
    long).

    Returns
    -------
    dict
        :attr:`Kernel.name` to the list of numba signatures (picklable), for
        :func:`load_signatures` in another process.
    """
    return {name: list(k.dispatcher.signatures) for name, k in _KERNELS.items()
            if k.called_from_python and k.dispatcher.signatures}


def load_signatures(compiled: Mapping[str, list]) -> None:
    """Make the compiled variants of :func:`signatures`' answer ready in this process.

    Each is loaded from numba's cache, where the process that compiled it left it (a
    fraction of a second for all), else compiled (seconds; with no writable cache
    directory). Holds numba's compiler lock, not the calls of the plain variants.

    Parameters
    ----------
    compiled : mapping
        :func:`signatures` of another process running the same package.
    """
    for name, sigs in compiled.items():
        for sig in sigs:
            _KERNELS[name].dispatcher.compile(sig)
            time.sleep(0)                # a thread waiting for the interpreter lock runs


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


class CacheMiss(Exception):
    """A kernel was about to compile where :func:`from_cache_only` allows loading only."""


def _refuse(cache_directory: str | None) -> None:
    raise CacheMiss(f'not in the kernel cache (cache directory: {cache_directory})')


def from_cache_only(run: Callable[[], None]) -> bool:
    """Run ``run`` on the compiled kernels if numba's cache holds every one it calls.

    Loading a kernel from the cache takes milliseconds, compiling it seconds: ``run``
    stops where it would start the first compilation (nothing compiled, the kernels
    loaded so far stay loaded).

    Parameters
    ----------
    run : callable
        What calls the kernels (the compiled variants must be in force).

    Returns
    -------
    bool
        True if ``run`` ran to its end; False if it stopped at a kernel not cached.
    """
    try:
        with on_first_compile(_refuse):
            run()
    except CacheMiss:
        return False
    return True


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
        The entry point for these argument types, or ``function`` itself while the
        plain variants are in force (or without numba).
    """
    function(*args)
    if not compiled_in_force():
        return function
    dispatcher = function.dispatcher
    signature = tuple(dispatcher.typeof_pyval(arg) for arg in args)
    return dispatcher.overloads[signature].entry_point
