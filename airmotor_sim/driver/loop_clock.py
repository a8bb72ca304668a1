"""The loop clock of the driver: when the physics loop ticks, what each tick integrates,
and which ticks publish.

Times of the node clock are integer nanoseconds (as ``rclpy.time.Time.nanoseconds``);
model time (``state.t``) is float seconds of integrated time since start.

How a tick keeps time: the state is advanced by the node-clock time elapsed since the
previous tick, in RK4 steps of at most ``max_step`` (:mod:`airmotor_sim.driver.plant`).
A late tick therefore integrates a longer interval and simulated time stays locked to
the clock; it is counted as late when its interval exceeds :data:`LATE_FACTOR` nominal
periods. Only an interval longer than :data:`MAX_CATCH_UP` (the process was suspended,
or the machine is overloaded) is cut to that bound; the rest is counted as dropped
time, by which simulated time then lags the clock.

A clock that jumps is not a late tick: when the node clock goes back, or goes forward by
more than :data:`MAX_CATCH_UP` beyond the wall (monotonic) time elapsed since the last
tick (an external ``/clock`` that starts at 5000 s, ``use_sim_time`` switched, the
system clock set), the runtime restarts its timing at the new time
(:meth:`LoopClock.restart_timing`): one warning, the jump is neither integrated nor
counted as late or dropped, and the times the stages keep (last valve command, warning
throttles, the diagnostics window) move with the clock.
:meth:`~airmotor_sim.driver.runtime.MotorRuntime.restart_timing` does the same for a
jump the node is told of (rclpy's jump callbacks, with the cause). A stall moves both
clocks alike and stays dropped time.

Batched ticks (:attr:`~airmotor_sim.driver.runtime.MotorRuntime.batches_ticks`;
``batch_ticks``, the default): when nothing needs the state of every physics period,
the node's loop ticks once per publication (and at least every :data:`MAX_BATCH`), each
tick integrating the periods since the last in one call, instead of once per period: at
1 kHz the wake-ups and the per-tick Python cost most of the node's CPU. Anything that
changes what is integrated (an input, a reset, a fault, a parameter change) first has
the periods due by its arrival run
(:meth:`~airmotor_sim.driver.runtime.MotorRuntime.catch_up`: the state is advanced to
the last point of the physics grid, whole periods from the last tick, before the
arrival, :meth:`LoopClock.catch_up_until`), so it acts from the period it arrived in, as
in a loop that ticks every period; the watchdog closes the valves from the period its
deadline falls in (:meth:`LoopClock.periods_before`). What is published is therefore
the same as with a tick per period, to the integrator's tolerance (its steps fall
differently). A tick per period is kept with ``batch_ticks`` false, and where the state
of every period is used or the period's own clock is published: the simulated clock,
lockstep, a sensor model that observes every period (pressure sensor bandwidth, sensor
delay), the command dead time, an injected ``supply_loss`` (its pressure falls tick by
tick) and a node clock that follows an external ``/clock``
(:attr:`~airmotor_sim.driver.runtime.MotorRuntime.external_clock`). Late ticks are
counted against each tick's own nominal interval: a tick is late when it comes more than
``LATE_FACTOR - 1`` physics periods after it was due.

On an external ``/clock`` a tick cannot come before the clock moves: the clock moves in
steps of its own (10 ms at 100 Hz), so the interval a tick sees says nothing about the
loop. The loop ticks when an update of the clock makes a tick due
(:class:`~airmotor_sim.driver.pacing.ClockFollower`), and the tick is judged by the wall
time from that update to the tick (``due_wall_ns`` of :meth:`LoopClock.account`): late
beyond ``LATE_FACTOR - 1`` physics periods, and that wall time is its lateness.

Escaping a busy moment (batched ticks only): where several nodes, or a node and the
subscribers it wakes, share few cores, whether a tick comes on time depends on its
phase: a node whose ticks fall where another process is busy (another node's tick, a
subscriber taking its publication, a controller's burst of commands) is late on most
of them, one a few milliseconds away on almost none. When more than
:data:`ESCAPE_LATE_FRACTION` of the :data:`ESCAPE_WINDOW` ticks since the last check were
late, the loop moves its publication times later by a random whole number of physics
periods within a publish period (the next interval between publications is that much
longer; the rate stays), at most once per :data:`ESCAPE_WINDOW` ticks. Diagnostics
count the moves (``publication times moved``); each is logged. With a tick per period
the publication times stay on the physics grid and nothing moves.

On the simulated clock (``publish_clock``,
:meth:`~airmotor_sim.driver.runtime.MotorRuntime.tick_simulated`) the runtime is its
own clock: each tick advances it, and the state, by exactly one physics period, so
simulated time never drops and nothing is late in simulated time; how fast it runs
against the wall clock is the achieved real-time factor of the diagnostics.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Callable

from airmotor_sim.driver.diagnostics import LoopStats
from airmotor_sim.driver.events import EventLog
from airmotor_sim.driver.node_config import NodeConfig

#: A tick whose interval exceeds this many nominal periods counts as late (with batched
#: ticks: its nominal interval plus ``LATE_FACTOR - 1`` physics periods).
LATE_FACTOR = 1.5
#: Longest nominal interval in s of a batched tick (a publish period above it is split).
MAX_BATCH = 0.1
_MAX_BATCH_NS = round(MAX_BATCH * 1_000_000_000)
#: Batched ticks: the loop moves its publication times when more than this fraction of
#: the last :data:`ESCAPE_WINDOW` ticks were late (module docstring).
ESCAPE_LATE_FRACTION = 0.2
#: Ticks over which late ticks are counted for a move (1 s at the default publish rate).
ESCAPE_WINDOW = 100
#: Longest interval in s one tick integrates; the excess is dropped (and counted).
MAX_CATCH_UP = 0.25

_NS = 1_000_000_000
_MAX_CATCH_UP_NS = MAX_CATCH_UP * _NS


@dataclass(frozen=True)
class ClockSettings:
    """What the loop clock reads of the node's settings.

    Attributes
    ----------
    physics_rate : float
        Physics periods per second, Hz.
    physics_period : float
        Nominal physics period, s.
    physics_period_ns : int
        The same in ns.
    publish_rate : float
        Publications per second, Hz.
    publish_period_ns : int
        Nominal interval between publications, ns.
    publish_clock : bool
        Whether the loop runs on its own simulated clock.
    batch_ticks : bool
        Whether the loop may tick once per publication.
    """

    physics_rate: float
    physics_period: float
    physics_period_ns: int
    publish_rate: float
    publish_period_ns: int
    publish_clock: bool
    batch_ticks: bool

    @classmethod
    def of(cls, config: NodeConfig) -> ClockSettings:
        """Return the clock settings of the node settings."""
        return cls(config.physics_rate, config.physics_period, config.physics_period_ns,
                   config.publish_rate, config.publish_period_ns, config.publish_clock,
                   config.batch_ticks)


class LoopClock:
    """Tick timing, late-tick accounting, the publish grid and its escape moves.

    Parameters
    ----------
    settings : ClockSettings
        The stage's settings.
    stats : LoopStats
        The counters it keeps (shared with the diagnostics).
    log : EventLog
        Where the stage's events go.
    wall_clock : callable
        Monotonic wall clock in integer ns.
    rng : random.Random
        Draws how far the publication times move to escape late ticks.
    """

    def __init__(self, settings: ClockSettings, stats: LoopStats, log: EventLog,
                 wall_clock: Callable[[], int], rng: random.Random) -> None:
        self.settings = settings
        self._stats = stats
        self._log = log
        self.wall_clock = wall_clock
        self._rng = rng
        #: The clock time of the state (None before the first tick; with batched ticks
        #: catch_up moves it beyond the last tick).
        self.last_tick_ns: int | None = None
        # The clock and wall times of the last tick of the loop.
        self._last_wake_ns = 0
        self._last_tick_wall_ns = 0
        # The interval after which the next tick is due, from the last tick.
        self._nominal_ns = settings.physics_period_ns
        self._next_publish_ns: int | None = None
        # Batched ticks: ticks and late ticks since the last escape check.
        self._window_ticks = self._window_late = 0
        #: Whether the last tick :meth:`account` took was late.
        self.late = False

    def configure(self, settings: ClockSettings) -> None:
        """Take new settings (a parameter change between ticks)."""
        self.settings = settings

    def start(self, now_ns: int, wall_ns: int) -> None:
        """Start the timing at the first tick."""
        self.last_tick_ns = self._last_wake_ns = now_ns
        self._last_tick_wall_ns = wall_ns

    def jumped(self, now_ns: int, wall_ns: int) -> bool:
        """Return True if the node clock jumped since the last tick (module docstring)."""
        return (now_ns < self.last_tick_ns or (now_ns - self._last_wake_ns)
                - (wall_ns - self._last_tick_wall_ns) > _MAX_CATCH_UP_NS)

    def restart_timing(self, now_ns: int, cause: str) -> int | None:
        """Restart the timing at ``now_ns`` after a jump of the node clock; warn once.

        Returns
        -------
        int or None
            The jump in ns, by which the other stages move the times they keep; None
            before the first tick (no timing yet: the first tick starts it).
        """
        if self.last_tick_ns is None:
            return None
        jump = now_ns - self.last_tick_ns
        direction = 'forward' if jump >= 0 else 'back'
        self._log.add('warn', f'node clock jumped {direction} by {abs(jump) / _NS:.6f} s'
                              + (f' ({cause})' if cause else '')
                              + '; restarting the loop timing')
        self.last_tick_ns = self._last_wake_ns = now_ns
        self._last_tick_wall_ns = self.wall_clock()
        self._nominal_ns = self.settings.physics_period_ns
        self._next_publish_ns = None
        return jump

    def forget(self) -> None:
        """Let the next tick start the timing afresh (the time until then is not
        integrated)."""
        self.last_tick_ns = None

    @property
    def due_ns(self) -> int | None:
        """The clock time at which the next tick is due (None before the first tick)."""
        return None if self.last_tick_ns is None else self._last_wake_ns + self._nominal_ns

    def account(self, now_ns: int, wall_ns: int, due_wall_ns: int | None = None
                ) -> float | None:
        """Count a tick at ``now_ns`` and return the time it integrates, s.

        Updates the loop statistics and :attr:`late`; the interval since the state's
        time is cut to :data:`MAX_CATCH_UP` and the rest counted as dropped.

        Parameters
        ----------
        now_ns, wall_ns : int
            The clock and the wall time of the tick.
        due_wall_ns : int, optional
            On an external clock: the wall time of the clock update that made the tick
            due; the tick is judged by the wall time since (module docstring). None: by
            its interval on the clock.

        Returns
        -------
        float or None
            The duration to integrate; None if no time passed since the last tick (the
            tick does nothing).
        """
        interval = (now_ns - self._last_wake_ns) / _NS
        if interval == 0.0:
            return None
        elapsed = (now_ns - self.last_tick_ns) / _NS
        self._last_wake_ns, self._last_tick_wall_ns = now_ns, wall_ns
        stats = self._stats
        stats.ticks += 1
        stats.longest_interval = max(stats.longest_interval, interval)
        stats.recent_intervals.append(interval)
        allowed = (LATE_FACTOR - 1.0) * self.settings.physics_period
        if due_wall_ns is None:
            nominal = self._nominal_ns / _NS
            late = self.late = interval > nominal + allowed
            lateness = interval - nominal
        else:
            lateness = (wall_ns - due_wall_ns) / _NS
            late = self.late = lateness > allowed
        if late:
            stats.late_ticks += 1
            stats.lateness += lateness
        duration = min(elapsed, MAX_CATCH_UP)
        stats.dropped += elapsed - duration
        return duration

    def periods_before(self, deadline_ns: int) -> float:
        """Return the whole physics periods from the state's time to ``deadline_ns``, s."""
        period_ns = self.settings.physics_period_ns
        return max(0, deadline_ns - self.last_tick_ns) // period_ns * period_ns / _NS

    def catch_up_until(self, now_ns: int) -> int | None:
        """Return the last point of the physics grid before ``now_ns`` to advance the
        state to, or None if there is none or the next tick must judge the interval
        (the clock went back, or more than :data:`MAX_CATCH_UP` elapsed)."""
        period_ns = self.settings.physics_period_ns
        elapsed_ns = now_ns - self.last_tick_ns
        if elapsed_ns <= period_ns or now_ns - self._last_wake_ns > _MAX_CATCH_UP_NS:
            return None
        # The periods that end before the arrival: one that ends at it is the period the
        # change arrived in, as a tick at that time would take it before integrating.
        return self.last_tick_ns + (elapsed_ns - 1) // period_ns * period_ns

    def publication_due(self, now_ns: int) -> bool:
        """Return True if a tick at ``now_ns`` publishes; keep the publish grid."""
        period_ns = self.settings.publish_period_ns
        due = self._next_publish_ns
        if due is not None and now_ns < due:
            return False
        # On schedule: keep the grid, so the mean rate is exact. More than a period
        # behind (late ticks, or the first tick): restart the grid from now.
        self._next_publish_ns = (due + period_ns if due is not None and now_ns - due < period_ns
                                 else now_ns + period_ns)
        return True

    def end_tick(self, now_ns: int, batched: bool, advanced: bool) -> None:
        """Decide when the next tick is due (``advanced``: the tick integrated, and
        :attr:`late` says whether it was late)."""
        if batched and advanced:
            self._escape_late_ticks(self.late)
        # Batched: until the next publication on its grid, even where that is less than
        # a physics period away (a tick that woke late, a publish period of one physics
        # period), so that the publish rate stays exact; publication_due keeps it ahead.
        self._nominal_ns = (min(self._next_publish_ns - now_ns, _MAX_BATCH_NS) if batched
                            else self.settings.physics_period_ns)

    def _escape_late_ticks(self, late: bool) -> None:
        """Count a batched tick; move the publication times after too many late ones."""
        self._window_ticks += 1
        self._window_late += late
        if self._window_ticks < ESCAPE_WINDOW:
            return
        late_ticks, self._window_ticks, self._window_late = self._window_late, 0, 0
        settings = self.settings
        periods = settings.publish_period_ns // settings.physics_period_ns
        if late_ticks <= ESCAPE_LATE_FRACTION * ESCAPE_WINDOW or periods < 2:
            return
        shift_ns = self._rng.randint(1, periods - 1) * settings.physics_period_ns
        self._next_publish_ns += shift_ns
        self._stats.grid_moves += 1
        self._log.add(
            'info', f'{late_ticks} of the last {ESCAPE_WINDOW} ticks were late: publication '
                    f'times moved {shift_ns / 1e6:g} ms later, away from what keeps the '
                    'cores busy then')

    def loop_rate(self, batched: bool) -> float:
        """Ticks per second the loop is due to run, Hz: with batched ticks the publish
        rate, at least 1 / :data:`MAX_BATCH`; else the physics rate."""
        settings = self.settings
        return max(settings.publish_rate, 1.0 / MAX_BATCH) if batched else settings.physics_rate

    def next_tick_delay(self, now_ns: int) -> float:
        """Return the time in s from ``now_ns`` until the next tick is due (0: now)."""
        if self.last_tick_ns is None:
            return 0.0
        return max(0.0, (self._last_wake_ns + self._nominal_ns - now_ns) / _NS)
