"""Wall-clock pacing of the physics loop of ``motor_node`` (no rclpy).

The loop runs one tick per physics period of simulated time. On the node clock
(``publish_clock`` false) a tick is due every period of wall time; on the simulated
clock every ``period / real_time_factor`` of wall time, and with a factor of 0 at once
(as fast as possible). Ticks are kept on a fixed grid, so that short delays are caught
up and the mean rate is exact; a tick later than one wall period or ``catch_up``,
whichever is longer, restarts the grid from now instead of running a burst of ticks.

On the node clock a late tick integrates the time it was late, so nothing is made up
(``catch_up`` 0). A node clock that follows an external ``/clock`` (``use_sim_time``)
is not paced by the wall clock at all: a tick is due when the clock reaches its time,
so the loop waits for the ``/clock`` update that gets it there (:class:`ClockFollower`)
and ticks at once; what counts as late is the wall time from that update to the tick. On the simulated clock each tick is one period whenever it runs, so
lost wall time can only be made up by running ticks back to back: the node allows
:data:`SIMULATED_CATCH_UP`, which absorbs the wake-up jitter of sub-millisecond sleeps
at high real-time factors.

:func:`request_time_slice` asks Linux for short time slices for the physics thread on
normal scheduling: since Linux 6.12 the EEVDF scheduler gives a thread that asks for a
shorter slice an earlier deadline, so that when it wakes it preempts a thread that has
run for a while instead of waiting for it (``sched_attr.sched_runtime`` of a
SCHED_OTHER thread; earlier kernels accept and ignore it). On two cores shared with
three other motor nodes and their subscribers this halved the late ticks here
(docs/performance.md). No privilege is needed, unlike ``physics_priority``.
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import platform
import threading
import time
from collections import deque
from typing import Callable

#: Wall time in s that the simulated clock makes up by running ticks back to back.
SIMULATED_CATCH_UP = 0.05
#: Clock updates a :class:`ClockFollower` keeps for a loop that has fallen behind.
CLOCK_UPDATES_KEPT = 1000
#: The time slice in ns the physics thread asks for (EEVDF's shortest is 0.1 ms).
PHYSICS_TIME_SLICE_NS = 100_000
#: Linux's sched_setattr and sched_getattr system call numbers, by machine.
_SCHED_ATTR_CALLS = {'x86_64': (314, 315), 'aarch64': (274, 275), 'riscv64': (274, 275),
                     'armv7l': (380, 381), 'i686': (351, 352)}


class _SchedAttr(ctypes.Structure):
    """Linux's ``struct sched_attr`` (include/uapi/linux/sched/types.h)."""

    _fields_ = [('size', ctypes.c_uint32), ('sched_policy', ctypes.c_uint32),
                ('sched_flags', ctypes.c_uint64), ('sched_nice', ctypes.c_int32),
                ('sched_priority', ctypes.c_uint32), ('sched_runtime', ctypes.c_uint64),
                ('sched_deadline', ctypes.c_uint64), ('sched_period', ctypes.c_uint64),
                ('sched_util_min', ctypes.c_uint32), ('sched_util_max', ctypes.c_uint32)]


@functools.cache
def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(None, use_errno=True)


def _sched_attr_calls() -> tuple[int, int] | None:
    if not hasattr(os, 'sched_getscheduler') or platform.system() != 'Linux':
        return None
    return _SCHED_ATTR_CALLS.get(platform.machine())


def time_slice(thread_id: int = 0) -> int | None:
    """Return the time slice in ns a thread asked for (0: the kernel's default).

    Parameters
    ----------
    thread_id : int
        Native thread id (``threading.Thread.native_id``); 0: the calling thread.

    Returns
    -------
    int or None
        ``sched_attr.sched_runtime`` of a thread on normal scheduling; None where it
        cannot be read (not Linux, an unknown machine, another scheduling policy).
    """
    calls = _sched_attr_calls()
    if calls is None:
        return None
    attr = _SchedAttr()
    if _libc().syscall(calls[1], thread_id, ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0:
        return None
    return attr.sched_runtime if attr.sched_policy == os.SCHED_OTHER else None


def request_time_slice(slice_ns: int = PHYSICS_TIME_SLICE_NS) -> bool:
    """Ask for time slices of ``slice_ns`` for the calling thread (module docstring).

    The thread stays on normal scheduling at its nice value.

    Parameters
    ----------
    slice_ns : int
        Requested slice in ns (Linux takes 0.1 to 100 ms).

    Returns
    -------
    bool
        True if the kernel took the request; False where it cannot be made (not Linux,
        an unknown machine) or was refused.
    """
    calls = _sched_attr_calls()
    if calls is None:
        return False
    attr = _SchedAttr(size=ctypes.sizeof(_SchedAttr), sched_policy=os.SCHED_OTHER,
                      sched_nice=os.getpriority(os.PRIO_PROCESS, 0),
                      sched_runtime=slice_ns)
    return _libc().syscall(calls[0], 0, ctypes.byref(attr), 0) == 0


class Pacer:
    """The wall-clock schedule of the physics ticks.

    Parameters
    ----------
    clock : callable, optional
        Monotonic wall clock in s (default :func:`time.monotonic`).
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._due: float | None = None

    def delay(self, period: float, real_time_factor: float, catch_up: float = 0.0) -> float:
        """Schedule the next tick and return how long to wait for it.

        Parameters
        ----------
        period : float
            Physics period in simulated s (> 0).
        real_time_factor : float
            Simulated s per wall s (>= 0; 0: no waiting).
        catch_up : float
            Longest lag in s of wall time made up by ticks without waiting.

        Returns
        -------
        float
            Wall time in s until the tick is due (0 when it is due now).
        """
        now = self._clock()
        if real_time_factor == 0.0:
            self._due = now
            return 0.0
        wall_period = period / real_time_factor
        due = (now if self._due is None else self._due) + wall_period
        if due < now - max(wall_period, catch_up):
            due = now
        self._due = due
        return max(0.0, due - now)


class ClockFollower:
    """The updates of an external clock, for a loop that ticks when the clock reaches
    its time (module docstring).

    Whoever sees the clock move (rclpy's jump callbacks, in the executor's thread) calls
    :meth:`moved`; the loop calls :meth:`wait_until` for the time its next tick is due
    and learns the wall time of the update that made it due. Thread-safe.

    Parameters
    ----------
    wall_clock : callable, optional
        Monotonic wall clock in integer ns (default :func:`time.monotonic_ns`).
    """

    def __init__(self, wall_clock: Callable[[], int] = time.monotonic_ns) -> None:
        self._wall_clock = wall_clock
        self._moved = threading.Condition()
        # (clock ns, wall ns) of the updates not yet passed by a tick, clock times rising.
        self._updates: deque[tuple[int, int]] = deque(maxlen=CLOCK_UPDATES_KEPT)
        self._last_wall_ns: int | None = None
        self._woken = False

    def moved(self, clock_ns: int) -> None:
        """Record that the clock moved to ``clock_ns`` now; wake a waiting loop."""
        wall_ns = self._wall_clock()
        with self._moved:
            if self._updates and clock_ns < self._updates[-1][0]:
                self._updates.clear()                # it went back: a new timeline
            self._updates.append((clock_ns, wall_ns))
            self._last_wall_ns = wall_ns
            self._moved.notify_all()

    def wake(self) -> None:
        """Wake a waiting loop without an update (it is stopping, or the clock changed)."""
        with self._moved:
            self._woken = True
            self._moved.notify_all()

    def wait_until(self, due_ns: int, timeout: float) -> int | None:
        """Wait until the clock has reached ``due_ns``, at most ``timeout`` s.

        Returns
        -------
        int or None
            The wall time in ns of the first update that reached ``due_ns`` (it may have
            come before the call); None after ``timeout``, or when woken by :meth:`wake`
            (also by one that came before the call, which this wait takes).
        """
        with self._moved:
            updates = self._updates
            while not self._woken:
                while updates and updates[0][0] < due_ns:
                    updates.popleft()                # not yet due then: of no tick now
                if updates:
                    return updates[0][1]
                if not self._moved.wait(timeout):
                    return None
            self._woken = False
            return None

    def silence(self) -> float:
        """Return the wall time in s since the clock last moved (inf if it never did)."""
        with self._moved:
            last = self._last_wall_ns
        return math.inf if last is None else (self._wall_clock() - last) / 1e9
