"""Wall-clock pacing of the physics loop of ``motor_node`` (no rclpy).

The loop runs one tick per physics period of simulated time. On the node clock
(``publish_clock`` false) a tick is due every period of wall time; on the simulated
clock every ``period / real_time_factor`` of wall time, and with a factor of 0 at once
(as fast as possible). Ticks are kept on a fixed grid, so that short delays are caught
up and the mean rate is exact; a tick later than one wall period or ``catch_up``,
whichever is longer, restarts the grid from now instead of running a burst of ticks.

On the node clock a late tick integrates the time it was late, so nothing is made up
(``catch_up`` 0). On the simulated clock each tick is one period whenever it runs, so
lost wall time can only be made up by running ticks back to back: the node allows
:data:`SIMULATED_CATCH_UP`, which absorbs the wake-up jitter of sub-millisecond sleeps
at high real-time factors.
"""

from __future__ import annotations

import time
from typing import Callable

#: Wall time in s that the simulated clock makes up by running ticks back to back.
SIMULATED_CATCH_UP = 0.05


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
