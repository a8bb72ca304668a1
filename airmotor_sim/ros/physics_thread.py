"""motor_node's physics loop: a thread of its own, paced by a sleep, on the node's runtime.

An rclpy timer at 1 kHz costs about a quarter of a core in executor overhead alone, so
the loop is a plain thread. Each tick advances the runtime
(:class:`~airmotor_sim.driver.runtime.MotorRuntime`) by the elapsed node-clock time, or
with ``publish_clock`` by one period of the node's simulated clock, which it publishes on
``/clock`` (``real_time_factor`` sets the pace; ``lockstep`` makes each publication wait
for the controller's answer). By default the loop ticks once per publication and each
tick integrates the physics periods since the last in one call; an input, a reset, a
fault or a parameter change first has the periods due by its arrival integrated
(:meth:`~airmotor_sim.driver.runtime.MotorRuntime.catch_up`), so it acts from the period
it arrived in, as with a tick per period. Where every period's state is needed (see
"Batched ticks" in :mod:`airmotor_sim.driver.loop_clock`), the loop ticks every physics
period on the monotonic clock (:class:`airmotor_sim.driver.pacing.Pacer`).

On the node clock the thread takes the input messages itself at each tick, each with the
time DDS received it (:mod:`airmotor_sim.ros.rclpy_fast_path`); on the simulated clock
the executor runs those subscriptions (lockstep waits for their answer). One lock
(:attr:`PhysicsThread.lock`) serialises every access to the runtime, the executor's
callbacks' too. rclpy's jump callbacks report jumps of the node clock and changes of its
time source; the runtime restarts its timing at each
(:meth:`~airmotor_sim.driver.runtime.MotorRuntime.restart_timing`).

When the node clock follows an external ``/clock`` (``use_sim_time``), the loop is not
paced by the wall clock: a second jump callback, for every forward move of the clock
(the threshold of 1 ns that rclpy's own ``Clock.sleep_until`` uses), tells a
:class:`~airmotor_sim.driver.pacing.ClockFollower` of each ``/clock`` update, after the
time source has set the clock; the loop waits for the update that makes its next tick due
and ticks at once, judged late by the wall time since that update. The same record gives
the diagnostics the time since ``/clock`` last moved.

The kernels change from their plain to their compiled variants under the same lock,
between two ticks (:meth:`PhysicsThread.switch_kernels`).
"""

from __future__ import annotations

import os
import threading
import time
from operator import itemgetter
from typing import Callable, Mapping

from rclpy.clock import ClockChange, JumpHandle, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock

from airmotor_sim.driver.loop_clock import MAX_CATCH_UP
from airmotor_sim.driver.pacing import (
    PHYSICS_TIME_SLICE_NS,
    SIMULATED_CATCH_UP,
    ClockFollower,
    Pacer,
    request_time_slice,
)
from airmotor_sim.driver.runtime import Input, MotorRuntime, Sample
from airmotor_sim.driver.warmup import switch_to_compiled
from airmotor_sim.ros.rclpy_fast_path import arrival_ns, take_float64
from airmotor_sim.ros.support import time_message

#: Lockstep: until the controller has answered once, the state waiting for an answer
#: is published again this often (s of wall time), because a controller whose
#: subscription was still being matched may have missed it (a controller answers a
#: stamp once, so a repeat it has seen gets no second answer).
LOCKSTEP_RESEND_PERIOD = 0.1
#: Lockstep: longest start-up wait (s) for a controller in the graph (discovery of a
#: process started at the same time takes about a second here), and its poll period.
LOCKSTEP_DISCOVERY_TIMEOUT = 10.0
LOCKSTEP_POLL_PERIOD = 0.01
#: Longest wait in s of the physics loop that is a plain sleep (see PhysicsThread._sleep).
PLAIN_SLEEP = 0.01
#: On an external clock: longest wait in s of wall time for a /clock update before the loop
#: looks again (stopping and a change of time source wake it at once).
CLOCK_WAIT = 1.0
#: Every forward move of the node clock (an external /clock's updates), as rclpy's
#: Clock.sleep_until watches for them.
CLOCK_MOVED = JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None,
                            on_clock_change=False)
#: Jumps of the node clock rclpy reports: forward by more than the catch-up bound, back by
#: any amount, and every change of time source (use_sim_time switched at run time).
CLOCK_JUMP = JumpThreshold(min_forward=Duration(nanoseconds=round(MAX_CATCH_UP * 1e9)),
                           min_backward=Duration(nanoseconds=-1), on_clock_change=True)
_CLOCK_JUMP_CAUSES = {
    ClockChange.ROS_TIME_ACTIVATED: 'use_sim_time on: the node clock follows /clock',
    ClockChange.ROS_TIME_DEACTIVATED: 'use_sim_time off: the node clock is the system clock',
    ClockChange.ROS_TIME_NO_CHANGE: '/clock jumped',
}
#: Whether the node clock follows /clock after a change of time source.
_ROS_TIME_AFTER = {ClockChange.ROS_TIME_ACTIVATED: True, ClockChange.ROS_TIME_DEACTIVATED: False}
_RECEIVED = itemgetter(0)


class PhysicsThread:
    """The physics loop of a motor node, started and stopped as often as the node wants.

    Parameters
    ----------
    node : Node
        The node that owns it: its clock, logger, graph and context.
    publish : callable
        ``publish(sample, truth)`` publishes what a tick returned (either may be None),
        outside the lock; the lockstep resend publishes ``(last publication, None)``.
    log_events : callable
        Logs what the runtime reported (called with the lock held).
    on_failure : callable
        Called in the thread with an exception that ended the loop while the node was
        not stopping (it may raise it again).
    """

    def __init__(self, node: Node, publish: Callable[[Sample | None, Sample | None], None],
                 log_events: Callable[[], None],
                 on_failure: Callable[[Exception], None]) -> None:
        self._node = node
        self._publish = publish
        self._log_events = log_events
        self._on_failure = on_failure
        #: Held by every access to the runtime (this thread's and the executor's).
        self.lock = threading.Lock()
        # Notified when a valve command arrives (the lockstep answer) and at stop.
        self._answered = threading.Condition(self.lock)
        self._answered_once = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._runtime: MotorRuntime | None = None
        self._inputs: Mapping[Input, Subscription] = {}
        self._taken: tuple[tuple[Input, Subscription], ...] = ()
        self._joint_states: Publisher | None = None
        self._clock_publisher: Publisher | None = None
        self._clock_jumps: JumpHandle | None = None
        self._clock_moves: JumpHandle | None = None
        self._follower = ClockFollower()
        self._ros_time_active = False

    # Set-up and start ----------------------------------------------------------------

    def attach(self, runtime: MotorRuntime, inputs: Mapping[Input, Subscription],
               joint_states: Publisher, clock_publisher: Publisher | None) -> None:
        """Run on ``runtime`` from the next :meth:`start`.

        Parameters
        ----------
        runtime : MotorRuntime
            What the loop ticks.
        inputs : mapping of Input to Subscription
            The raw Float64 input subscriptions: taken by this thread on the node clock.
        joint_states : Publisher
            Lockstep waits for its readers before the first state.
        clock_publisher : Publisher or None
            ``/clock``: the loop runs on the simulated clock and publishes it at every
            tick; None: the loop runs on the node clock.
        """
        self._runtime = runtime
        self._inputs = inputs
        self._taken = () if clock_publisher is not None else tuple(inputs.items())
        self._joint_states = joint_states
        self._clock_publisher = clock_publisher
        clock = self._node.get_clock()
        self._ros_time_active = clock.ros_time_is_active
        runtime.external_clock = self._ros_time_active
        # The lock is held from just before a jump of the node clock until the runtime
        # has restarted its timing after it, so that no tick integrates across the jump.
        if clock_publisher is None:
            self._clock_jumps = clock.create_jump_callback(
                CLOCK_JUMP, pre_callback=self._before_clock_jump,
                post_callback=self._after_clock_jump)
            self._follower = ClockFollower()
            self._clock_moves = clock.create_jump_callback(
                CLOCK_MOVED, post_callback=self._on_clock_moved)

    def detach(self) -> None:
        """Forget the runtime and the inputs (after :meth:`stop`)."""
        for handle in (self._clock_jumps, self._clock_moves):
            if handle is not None:
                handle.unregister()
        self._clock_jumps = self._clock_moves = None
        self._runtime = None
        self._inputs, self._taken = {}, ()
        self._joint_states = self._clock_publisher = None

    @property
    def taken_subscriptions(self) -> frozenset[Subscription]:
        """The input subscriptions this thread takes (no executor must run them)."""
        return frozenset(subscription for _, subscription in self._taken)

    @property
    def native_id(self) -> int | None:
        """The operating system's id of the running thread (None before the first start)."""
        return None if self._thread is None else self._thread.native_id

    def start(self) -> None:
        """Start the loop in a new thread."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='air_motor_physics',
                                        daemon=True)
        self._thread.start()

    def request_stop(self) -> None:
        """Have the loop stop after its current tick (it does not wait; safe in the loop)."""
        self._stop.set()

    def stop(self) -> None:
        """Stop the loop and wait for it (unless called from the loop itself)."""
        self._stop.set()
        with self._answered:
            self._answered.notify_all()
        self._follower.wake()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)

    # Clock -----------------------------------------------------------------------------

    def now_ns(self) -> int:
        """Return the time the runtime runs on: the simulated clock's or the node clock's."""
        if self._clock_publisher is not None:
            return self._runtime.clock_ns
        return self.node_clock_ns()

    def node_clock_ns(self) -> int:
        """Return the node clock's time in ns.

        Unless ``use_sim_time`` makes it follow ``/clock``, the node clock (ROS time) is
        the system clock, which rcl reads with CLOCK_REALTIME as ``time.time_ns`` does;
        ``Clock.now`` goes through the bindings and builds a Time object, a quarter of
        the CPU of a tick here. Whether ROS time is active is read at :meth:`attach` and
        kept by the clock-jump callback, which rclpy calls when it changes.
        """
        if self._ros_time_active:
            return self._node.get_clock().now().nanoseconds
        return time.time_ns()

    def follows_external_clock(self) -> bool:
        """Return True while the loop follows an external ``/clock`` (``use_sim_time``)."""
        return self._clock_publisher is None and self._ros_time_active

    def clock_silence(self) -> float:
        """Return the wall time in s since an external ``/clock`` last moved the node
        clock (inf: never since :meth:`attach`; 0 when the node does not follow one)."""
        return self._follower.silence() if self.follows_external_clock() else 0.0

    def _on_clock_moved(self, _jump: TimeJump) -> None:
        self._follower.moved(self._node.get_clock().now().nanoseconds)

    def _before_clock_jump(self) -> None:
        self.lock.acquire()

    def _after_clock_jump(self, jump: TimeJump) -> None:
        try:
            if self._runtime is None:            # detached (a managed node's cleanup)
                return
            if jump.clock_change in _ROS_TIME_AFTER:
                self._ros_time_active = _ROS_TIME_AFTER[jump.clock_change]
                self._runtime.external_clock = self._ros_time_active
                self._follower.wake()            # a loop waiting for /clock looks again
            self._runtime.restart_timing(self._node.get_clock().now().nanoseconds,
                                         _CLOCK_JUMP_CAUSES.get(jump.clock_change, ''))
            self._log_events()
        finally:
            self.lock.release()

    # Kernels ---------------------------------------------------------------------------

    def switch_kernels(self) -> int | None:
        """Put the process on the compiled kernels between two ticks (they are loaded):
        :func:`airmotor_sim.driver.warmup.switch_to_compiled` under the lock.

        Returns
        -------
        int or None
            The time in ns of the tick before the switch, on the clock of the stamps
            (None without a runtime, or before the first tick).
        """
        with self.lock:
            switch_to_compiled(self._runtime)
            return None if self._runtime is None else self._runtime.loop_clock.last_tick_ns

    # Inputs ----------------------------------------------------------------------------

    def notify_answer(self) -> None:
        """Lockstep: wake the loop if the controller has answered (call with the lock held)."""
        if not self._runtime.awaiting_answer:
            self._answered.notify_all()

    def drop_inputs(self) -> None:
        """Drop the input messages waiting (what came while a managed node was inactive)."""
        take_float64(self._taken)

    def _take_inputs(self, runtime: MotorRuntime, now_ns: int) -> None:
        """Hand the waiting input messages to the runtime, in the order they arrived.

        Each acts from the time DDS received it (:func:`arrival_ns`; with batched ticks,
        from the physics period it arrived in); when the node clock follows an external
        ``/clock`` the receive time (system clock) is not on the node clock, and every
        input acts from ``now_ns``.
        """
        arrivals = take_float64(self._taken)
        if not arrivals:
            return
        arrivals.sort(key=_RECEIVED)
        for received_ns, which, value in arrivals:
            arrival = now_ns if self._ros_time_active else arrival_ns(received_ns, now_ns)
            runtime.catch_up(arrival)
            runtime.receive(which, value, arrival)

    # The loop --------------------------------------------------------------------------

    def _set_priority(self) -> None:
        """Put the thread on SCHED_FIFO at ``physics_priority``; at 0, keep it on normal
        scheduling with short time slices (:func:`request_time_slice`)."""
        priority = self._runtime.config.physics_priority
        logger = self._node.get_logger()
        if priority == 0:
            taken = request_time_slice()
            logger.debug(f'physics thread: time slices of {PHYSICS_TIME_SLICE_NS / 1e6:g} ms '
                         + ('requested' if taken else 'not available here'))
            return
        try:
            # pid 0: the calling thread (Linux schedules threads one by one).
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (PermissionError, AttributeError) as exc:
            logger.warning(
                f'physics_priority = {priority}: SCHED_FIFO refused ({exc}); the physics '
                'thread runs on normal scheduling (allow it with CAP_SYS_NICE or an rtprio '
                'limit in /etc/security/limits.conf)')
        else:
            logger.info(f'physics thread on SCHED_FIFO, priority {priority}')

    def _run(self) -> None:
        runtime = self._runtime
        pacer = Pacer()
        catch_up = 0.0 if self._clock_publisher is None else SIMULATED_CATCH_UP
        try:
            self._set_priority()
            if runtime.config.lockstep:
                self._wait_for_controller()
            while not self._stop.is_set():
                config = runtime.config
                due_wall_ns = None
                if self.follows_external_clock():
                    due_wall_ns = self._wait_for_clock(runtime)
                    if due_wall_ns is None:
                        continue                 # stopping, or the clock changed
                else:
                    if runtime.batches_ticks:
                        delay = runtime.next_tick_delay(self.node_clock_ns())
                    else:
                        delay = pacer.delay(config.physics_period, config.real_time_factor,
                                            catch_up)
                    if delay > 0.0 and self._sleep(delay):
                        return
                self._tick(runtime, due_wall_ns)
                if config.lockstep:
                    self._await_answer(runtime)
        except Exception as exc:
            if self._stop.is_set() or not self._node.context.ok():
                return                       # stopping: the publishers may be gone
            self._on_failure(exc)

    def _sleep(self, delay: float) -> bool:
        """Wait ``delay`` s of wall time; return True if the loop is stopping.

        A wait of up to :data:`PLAIN_SLEEP` is one ``time.sleep``, half the CPU of an
        ``Event.wait`` (which builds a lock and a waiter each time): at 1 kHz the
        difference is 1-2 % of a core. Stopping then waits for at most that long.
        """
        if delay <= PLAIN_SLEEP:
            time.sleep(delay)
            return self._stop.is_set()
        return self._stop.wait(delay)

    def _wait_for_clock(self, runtime: MotorRuntime) -> int | None:
        """On an external clock: wait for the ``/clock`` update that makes the next tick
        due; return its wall time in ns (now for the first tick, due at once), or None
        if the wait ended without one (stopping, a change of time source,
        :data:`CLOCK_WAIT`)."""
        with self.lock:
            due_ns = runtime.next_tick_due_ns
        if due_ns is None:
            return time.monotonic_ns()
        return self._follower.wait_until(due_ns, CLOCK_WAIT)

    def _tick(self, runtime: MotorRuntime, due_wall_ns: int | None = None) -> None:
        """Run a tick and publish what it returns (``due_wall_ns``: see
        :meth:`MotorRuntime.tick <airmotor_sim.driver.runtime.MotorRuntime.tick>`)."""
        with self.lock:
            if self._clock_publisher is None:
                now = self.node_clock_ns()
                self._take_inputs(runtime, now)
                sample = runtime.tick(now, due_wall_ns)
            else:
                sample = runtime.tick_simulated()
            self._log_events()
            truth = runtime.measurement.take_ground_truth()
        self._publish(sample, truth)
        if self._clock_publisher is not None:
            self._clock_publisher.publish(Clock(clock=time_message(runtime.clock_ns)))

    def _wait_for_controller(self) -> None:
        """Lockstep start: wait for a controller, matched, before the first state.

        That is: both valve topics have a matched writer, and joint_states has readers,
        every one the graph shows matched (a recorder that is already there misses no
        state). At most :data:`LOCKSTEP_DISCOVERY_TIMEOUT`; the first state is then
        published whether or not the controller is there (its answer is awaited as
        any other).
        """
        valves = [self._inputs[i] for i in (Input.VALVE_A, Input.VALVE_B)]
        joint_states = self._joint_states
        topic = joint_states.topic_name
        logger = self._node.get_logger()

        def matched() -> bool:
            readers = joint_states.get_subscription_count()
            return (readers > 0 and readers >= self._node.count_subscribers(topic)
                    and all(sub.get_publisher_count() > 0 for sub in valves))
        if matched():
            return
        logger.info(f'lockstep: waiting up to {LOCKSTEP_DISCOVERY_TIMEOUT:g} s for a '
                    'controller (a reader of joint_states, writers of both valve commands)')
        deadline = time.monotonic() + LOCKSTEP_DISCOVERY_TIMEOUT
        while not matched():
            if time.monotonic() > deadline:
                logger.warning('lockstep: no controller in the graph; starting without one')
                return
            if self._stop.wait(LOCKSTEP_POLL_PERIOD):
                return

    def _await_answer(self, runtime: MotorRuntime) -> None:
        """Lockstep: hold the loop until both valve topics answered the last state."""
        timeout = runtime.config.lockstep_timeout
        deadline = time.monotonic() + timeout
        with self._answered:
            while runtime.awaiting_answer and not self._stop.is_set():
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    runtime.lockstep_timed_out(timeout)
                    self._log_events()
                    return
                if self._answered_once:
                    self._answered.wait(remaining)
                elif (not self._answered.wait(min(remaining, LOCKSTEP_RESEND_PERIOD))
                      and runtime.awaiting_answer):
                    # No tick since: the runtime's last publication is still the newest.
                    self._publish(runtime.last_publication, None)
            if not self._stop.is_set():
                self._answered_once = True
