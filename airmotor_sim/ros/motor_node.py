"""``motor_node``: the simulated air motor as a ROS 2 node (node name ``air_motor``).

A thin shell around :class:`airmotor_sim.driver.runtime.MotorRuntime`: it declares the
parameters of :data:`airmotor_sim.physics.params.PARAM_SPECS` and
:data:`airmotor_sim.driver.node_config.NODE_SPECS`, feeds messages and node-clock readings to
the runtime and publishes what it returns. Interface (relative names):

- subscribes ``valve_a/command``, ``valve_b/command`` (std_msgs/Float64, signed spool
  displacement in m) and ``load_torque`` (std_msgs/Float64, N m);
- publishes ``joint_states`` (sensor_msgs/JointState), ``chamber_a/pressure``,
  ``chamber_b/pressure`` (sensor_msgs/FluidPressure, absolute Pa) and ``/diagnostics``
  (diagnostic_msgs/DiagnosticArray, 1 Hz of wall time); with ``publish_clock``, also
  ``/clock`` (rosgraph_msgs/Clock) at every physics tick;
- with a sensor model on (:mod:`airmotor_sim.driver.sensors`), also the true state on
  ``ground_truth/joint_states`` and ``ground_truth/chamber_{a,b}/pressure``;
- publishes the injected faults on ``faults`` (std_msgs/String, transient local);
- serves ``~/reset`` (std_srvs/Trigger; it clears every fault too) and
  ``~/fault/<name>`` (std_srvs/SetBool: true injects, false clears) for every fault of
  :mod:`airmotor_sim.driver.faults`.

The physics loop runs in a thread of its own, paced by a sleep; each tick advances the
model by the elapsed node-clock time, or with ``publish_clock`` by one period of the
node's simulated clock (``real_time_factor`` sets the pace; ``lockstep`` makes each
publication wait for the controller's answer). By default the loop ticks once per
publication and each tick integrates the physics periods since the last in one call;
an input, a reset, a fault or a parameter change first has the periods due by its
arrival integrated (:meth:`~airmotor_sim.driver.runtime.MotorRuntime.catch_up`), so
it acts from the period it arrived in, as with a tick per period. On the node clock
the physics thread takes the input messages itself at each tick (no executor runs
those subscriptions: :attr:`MotorNode.subscriptions`), each with the time DDS received
it: on this kind of machine a wake-up of the executor per message cost more than the
physics. With ``batch_ticks`` false, and where every period's state is needed (the
simulated clock, lockstep, the sensor models that observe every period, the command
dead time, ``supply_loss``, ``use_sim_time``), the loop ticks every physics period on
the monotonic clock (:class:`airmotor_sim.driver.pacing.Pacer`). See "Batched ticks" in
:mod:`airmotor_sim.driver.loop_clock`. An rclpy timer at 1 kHz costs about a quarter of a
core in executor overhead alone. The input subscriptions on the simulated clock, the
services, parameter changes and diagnostics stay on the executor; one lock serialises
their access to the runtime.
``main()`` spins the node on rclpy's EventsExecutor (see :func:`main`). See
``docs/sim_time.md`` for the simulated clock.

Before it goes live (subscriptions, publishers, the loop) the node runs its loop once on
a throwaway runtime (:mod:`airmotor_sim.driver.warmup`), so that numba compiles or loads
every kernel then. rclpy's jump callbacks report jumps of the node clock and changes of
its time source; the runtime restarts its timing at each
(:meth:`~airmotor_sim.driver.runtime.MotorRuntime.restart_timing`).

Run it with ``ros2 run airmotor_sim motor_node --ros-args --params-file motor.yaml``;
``motor_lifecycle_node`` runs the same node as a managed (lifecycle) node.
"""

from __future__ import annotations

import os
import struct
import sys
import threading
import time
from functools import partial
from typing import Any, Iterator, Sequence

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockChange, ClockType, JumpHandle, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState, Temperature
from std_msgs.msg import Float64, Header, String
from std_srvs.srv import SetBool, Trigger

from airmotor_sim.config_schema import ParameterError, ParamSpec
from airmotor_sim.driver.faults import FAULT_NAMES
from airmotor_sim.driver.loop_clock import MAX_CATCH_UP
from airmotor_sim.driver.node_config import DIAGNOSTICS_PERIOD, NODE_SPECS, NodeConfig
from airmotor_sim.driver.pacing import (
    PHYSICS_TIME_SLICE_NS,
    SIMULATED_CATCH_UP,
    Pacer,
    request_time_slice,
)
from airmotor_sim.driver.plant import check_integrable
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.driver.sensors import Sample
from airmotor_sim.driver.warmup import warm_up
from airmotor_sim.interfaces import (
    CHAMBER_A_PRESSURE,
    CHAMBER_A_TEMPERATURE,
    CHAMBER_B_PRESSURE,
    CHAMBER_B_TEMPERATURE,
    CLOCK,
    DIAGNOSTICS,
    FAULT_SERVICE_PREFIX,
    FAULTS,
    GROUND_TRUTH_JOINT_STATES,
    GROUND_TRUTH_PRESSURE_A,
    GROUND_TRUTH_PRESSURE_B,
    JOINT_STATES,
    MOTOR_NODE,
    RESET_SERVICE,
    motor_status_name,
)
from airmotor_sim.physics.jit import on_first_compile
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams
from airmotor_sim.ros.serialized import SerializedTemplate
from airmotor_sim.ros.support import (
    accept_exponent_doubles,
    declare_from_spec,
    run_node,
    take_waiting,
)

NODE_NAME = MOTOR_NODE

#: Every parameter the node declares: the model's, then its own.
ALL_SPECS: dict[str, ParamSpec] = {**PARAM_SPECS, **NODE_SPECS}
#: Default value of every declared parameter (every parameter has one).
ALL_SPECS_DEFAULTS: dict[str, Any] = {**MotorParams().as_dict(), **NodeConfig().as_dict()}

#: Reliable, keep last 10, volatile: every message reaches a recorder (issue 6) and a
#: late joiner gets no stale command. Publishers of the command topics must be
#: reliable too (the ROS 2 default).
QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: /clock as rclcpp's ClockQoS and rclpy's TimeSource: best effort, keep last 1 (a
#: clock reader wants the newest time, not every one).
CLOCK_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
#: The faults topic: reliable, transient local, keep last 1 (a late joiner, a recorder
#: too, gets the faults in force).
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Lockstep: until the controller has answered once, the state waiting for an answer
#: is published again this often (s of wall time), because a controller whose
#: subscription was still being matched may have missed it (a controller answers a
#: stamp once, so a repeat it has seen gets no second answer).
LOCKSTEP_RESEND_PERIOD = 0.1
#: Lockstep: longest start-up wait (s) for a controller in the graph (discovery of a
#: process started at the same time takes about a second here), and its poll period.
LOCKSTEP_DISCOVERY_TIMEOUT = 10.0
LOCKSTEP_POLL_PERIOD = 0.01
#: The encapsulation identifier of a little-endian plain-CDR sample (OMG DDS-XTypes 7.6.3).
CDR_LE = b'\x00\x01'
#: Longest wait in s of the physics loop that is a plain sleep (see MotorNode._sleep).
PLAIN_SLEEP = 0.01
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


def float64_data(serialized: bytes) -> float:
    """Return the value of a serialized std_msgs/Float64.

    The inputs are taken serialized: building the Python message object was the larger
    part of taking one. A little-endian plain-CDR sample (what Fast DDS writes on this
    kind of machine) is the encapsulation header and the double; any other encoding is
    deserialized by rclpy.
    """
    if serialized[:2] == CDR_LE and len(serialized) >= 12:
        return struct.unpack_from('<d', serialized, 4)[0]
    return deserialize_message(serialized, Float64).data


def arrival_ns(received_ns: int, now_ns: int) -> int:
    """Return the node-clock time an input taken at ``now_ns`` acts from.

    The time DDS received it if that is known and recent (within
    :data:`~airmotor_sim.driver.loop_clock.MAX_CATCH_UP` before ``now_ns``); else
    ``now_ns``: an RMW that does not fill the receive time gives 0, and a time outside
    that window cannot be a reception since the last tick.
    """
    if 0 <= now_ns - received_ns <= MAX_CATCH_UP * 1e9:
        return received_ns
    return now_ns


def _stamp(nanoseconds: int) -> TimeMsg:
    return TimeMsg(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


class MotorNode(Node):
    """The simulated air motor: physics loop, topics, diagnostics, reset, parameters.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``cli_args``, ``namespace``,
        ``parameter_overrides``, ...).

    Raises
    ------
    ParameterError
        If a parameter value at start-up breaks a rule (the node is destroyed first).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._init_threading()
        # Validating the parameters calls the first kernels: watch for compilations from here.
        with on_first_compile(self._log_compiling):
            try:
                self._read_parameters(self._declare_parameters())
            except ParameterError:
                self.destroy_node()
                raise
            # Before anything goes live: the loop must never stop to compile a kernel.
            warm_up(self._params, self._config)
        accept_exponent_doubles(self, ALL_SPECS)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._accept_parameters)
        self._set_up()
        self.get_logger().info(self._startup_summary())
        self._log_events()                   # what the runtime says at start (watchdog off)
        self._start_physics()

    # Set-up, start and stop: called once here, and by the transitions of the managed
    # node (:mod:`airmotor_sim.ros.motor_lifecycle_node`). -----------------------------

    def _init_threading(self) -> None:
        self._lock = threading.Lock()
        # Notified when a valve command arrives (the lockstep answer) and at shutdown.
        self._answered = threading.Condition(self._lock)
        self._answered_once = False
        self._stop = threading.Event()
        self._physics: threading.Thread | None = None
        self._clock_jumps: JumpHandle | None = None
        self._subscriptions_by_input: dict[Input, Subscription] = {}   # made by _set_up

    def _declare_parameters(self) -> dict[str, Any]:
        """Declare every parameter; return the values (ParameterError for a bad one)."""
        return {spec.name: declare_from_spec(self, spec, ALL_SPECS_DEFAULTS[spec.name])
                for spec in ALL_SPECS.values()}

    def _read_parameters(self, values: dict[str, Any]) -> None:
        """Validate all values, rules between them too (ParameterError), and keep them."""
        self._params = MotorParams.from_mapping(values, allowed_extra=NODE_SPECS)
        self._config = NodeConfig.from_mapping(values, allowed_extra=PARAM_SPECS)
        check_integrable(self._params, self._config)

    def _create_output(self, message_type: type, topic: str, qos: QoSProfile) -> Publisher:
        """Create a publisher of the node's outputs (the managed node's are lifecycle ones)."""
        return self.create_publisher(message_type, topic, qos)

    def _set_up(self) -> None:
        """Create the runtime (model, integrator, state) and the topics, service and timer."""
        self._subscriptions_by_input = {
            which: self.create_subscription(Float64, which.value,
                                            partial(self._on_input, which), QOS, raw=True)
            for which in Input}
        self._runtime = MotorRuntime(
            self._params, self._config,
            {which: sub.topic_name for which, sub in self._subscriptions_by_input.items()})
        self._joint_states = self._create_output(JointState, JOINT_STATES, QOS)
        self._measured = (self._joint_states,
                          self._create_output(FluidPressure, CHAMBER_A_PRESSURE, QOS),
                          self._create_output(FluidPressure, CHAMBER_B_PRESSURE, QOS))
        # The sensor models are read-only: the ground-truth topics exist for the node's life.
        self._ground_truth = (
            (self._create_output(JointState, GROUND_TRUTH_JOINT_STATES, QOS),
             self._create_output(FluidPressure, GROUND_TRUTH_PRESSURE_A, QOS),
             self._create_output(FluidPressure, GROUND_TRUTH_PRESSURE_B, QOS))
            if self._config.sensors_on else None)
        self._faults = self._create_output(String, FAULTS, LATCHED_QOS)
        self._faults_published: tuple[str, ...] = ()
        # thermal_model is read-only: the temperature topics exist for the node's life.
        self._temperatures = (
            (self._create_output(Temperature, CHAMBER_A_TEMPERATURE, QOS),
             self._create_output(Temperature, CHAMBER_B_TEMPERATURE, QOS))
            if self._params.thermal_model == 'energy' else None)
        # The published messages as serialized templates (airmotor_sim.ros.serialized):
        # converting Python messages was about 40 % of the publish path. The ground
        # truth is published with the same templates, one message after the other.
        stamp = ('header.stamp.sec', 'header.stamp.nanosec')
        self._joint_template = SerializedTemplate(
            JointState(name=[self._config.joint_name], position=[0.0], velocity=[0.0],
                       effort=[0.0]), (*stamp, 'position[0]', 'velocity[0]', 'effort[0]'))
        self._pressure_template = SerializedTemplate(FluidPressure(),
                                                     (*stamp, 'fluid_pressure', 'variance'))
        self._temperature_template = SerializedTemplate(Temperature(), (*stamp, 'temperature'))
        self._diagnostics = self._create_output(DiagnosticArray, DIAGNOSTICS, QOS)
        self._clock_publisher = (self._create_output(Clock, CLOCK, CLOCK_QOS)
                                 if self._config.publish_clock else None)
        self._reset_service = self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        self._fault_services = [
            self.create_service(SetBool, FAULT_SERVICE_PREFIX + name,
                                partial(self._on_fault, name))
            for name in FAULT_NAMES]
        # On the steady clock: 1 Hz of wall time whatever clock the node runs on (and
        # the EventsExecutor's timers do not follow /clock).
        self._diagnostics_timer = self.create_timer(
            DIAGNOSTICS_PERIOD, self._publish_diagnostics,
            clock=RclpyClock(clock_type=ClockType.STEADY_TIME))
        self._ros_time_active = self.get_clock().ros_time_is_active
        self._runtime.external_clock = self._ros_time_active
        # The lock is held from just before a jump of the node clock until the runtime
        # has restarted its timing after it, so that no tick integrates across the jump.
        self._clock_jumps = (None if self._config.publish_clock else
                             self.get_clock().create_jump_callback(
                                 CLOCK_JUMP, pre_callback=self._before_clock_jump,
                                 post_callback=self._after_clock_jump))

    def _unregister_clock_jumps(self) -> None:
        if self._clock_jumps is not None:
            self._clock_jumps.unregister()
            self._clock_jumps = None

    def _start_physics(self) -> None:
        self._publish_faults(changed_only=False)
        self._stop.clear()
        self._physics = threading.Thread(target=self._run_physics, name='air_motor_physics',
                                         daemon=True)
        self._physics.start()

    def _stop_physics(self) -> None:
        self._stop.set()
        with self._answered:
            self._answered.notify_all()
        if self._physics is not None and self._physics is not threading.current_thread():
            self._physics.join(timeout=5.0)

    def destroy_node(self) -> None:
        """Stop the physics thread, then destroy the node."""
        self._unregister_clock_jumps()
        self._stop_physics()
        super().destroy_node()

    @property
    def subscriptions(self) -> Iterator[Subscription]:
        """The subscriptions an executor runs: all but the inputs the physics thread takes.

        rclpy's executors run what this property yields; the inputs on the node clock are
        subscriptions of this node as any other (in the graph, remapped, destroyed with
        it), whose messages the physics thread takes at each tick (:meth:`_take_inputs`).
        """
        taken = set(self._taken_inputs().values())
        return (sub for sub in super().subscriptions if sub not in taken)

    def _taken_inputs(self) -> dict[Input, Subscription]:
        """The input subscriptions the physics thread takes: all of them on the node clock,
        none on the simulated clock (the executor runs them: lockstep waits for the
        answer) or before they exist (within Node.__init__ too)."""
        inputs = getattr(self, '_subscriptions_by_input', {})
        return {} if not inputs or self._config.publish_clock else inputs

    @property
    def runtime(self) -> MotorRuntime:
        """The driver core (for inspection; it is driven by this node's callbacks)."""
        return self._runtime

    # Parameters ----------------------------------------------------------------------

    def _candidate(self, parameters: Sequence[Parameter]) -> tuple[MotorParams, NodeConfig]:
        values = {**self._params.as_dict(), **self._config.as_dict()}
        values.update({p.name: p.value for p in parameters if p.name in ALL_SPECS})
        params = MotorParams.from_mapping(values, allowed_extra=NODE_SPECS)
        config = NodeConfig.from_mapping(values, allowed_extra=PARAM_SPECS)
        check_integrable(params, config)
        return params, config

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        try:
            self._candidate(parameters)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _accept_parameters(self, parameters: list[Parameter]) -> None:
        self._params, self._config = self._candidate(parameters)
        with self._lock:
            self._runtime.catch_up(self._now_ns())
            self._runtime.request(self._params, self._config)

    def _startup_summary(self) -> str:
        p, c = self._params, self._config
        options = ', '.join(f'{name} = {getattr(p, name)!r}' for name, spec in PARAM_SPECS.items()
                            if spec.kind is not float)
        if not c.publish_clock:
            clock = 'node clock'
        else:
            clock = (f'simulated clock on /clock, real_time_factor {c.real_time_factor_text}'
                     + (f', lockstep (timeout {c.lockstep_timeout:g} s)' if c.lockstep else ''))
        return (f'air motor ready: {options}, supply {p.supply_pressure:g} Pa, exhaust '
                f'{p.exhaust_pressure:g} Pa; physics {c.physics_rate:g} Hz, publish '
                f'{c.publish_rate:g} Hz, max_step {c.max_step:g} s, command_timeout '
                f'{c.command_timeout:g} s, joint {c.joint_name!r}; {clock}')

    # Callbacks -----------------------------------------------------------------------

    def _now_ns(self) -> int:
        if self._clock_publisher is not None:
            return self._runtime.clock_ns
        return self._node_clock_ns()

    def _node_clock_ns(self) -> int:
        """Return the node clock's time in ns.

        Unless ``use_sim_time`` makes it follow ``/clock``, the node clock (ROS time) is
        the system clock, which rcl reads with CLOCK_REALTIME as ``time.time_ns`` does;
        ``Clock.now`` goes through the bindings and builds a Time object, a quarter of
        the CPU of a tick here. Whether ROS time is active is read when the node is set
        up and kept by the clock-jump callback, which rclpy calls when it changes.
        """
        if self._ros_time_active:
            return self.get_clock().now().nanoseconds
        return time.time_ns()

    def _log_compiling(self, cache_directory: str | None) -> None:
        when = (f'first start only (cached in {cache_directory})' if cache_directory else
                'at every start (no writable cache directory: set NUMBA_CACHE_DIR)')
        self.get_logger().info(f'compiling the physics kernels, {when}; this takes several '
                               'seconds')

    def _before_clock_jump(self) -> None:
        self._lock.acquire()

    def _after_clock_jump(self, jump: TimeJump) -> None:
        try:
            if self._runtime is None:            # a managed node between cleanup and configure
                return
            if jump.clock_change in _ROS_TIME_AFTER:
                self._ros_time_active = _ROS_TIME_AFTER[jump.clock_change]
                self._runtime.external_clock = self._ros_time_active
            self._runtime.restart_timing(self.get_clock().now().nanoseconds,
                                         _CLOCK_JUMP_CAUSES.get(jump.clock_change, ''))
            self._log_events()
        finally:
            self._lock.release()

    def _log_events(self) -> None:
        # One call site per severity: rclpy's logger refuses to change the severity of
        # a call site.
        logger = self.get_logger()
        for event in self._runtime.drain_events():
            if event.level == 'error':
                logger.error(event.text)
            elif event.level == 'warn':
                logger.warning(event.text)
            else:
                logger.info(event.text)

    def _on_input(self, which: Input, message: bytes) -> None:
        """Take an input from the executor (on the simulated clock)."""
        with self._answered:
            # The executor can still deliver a message taken before a managed node's
            # cleanup or error processing destroyed the subscription (and the runtime).
            if self._runtime is None:
                return
            self._runtime.receive(which, float64_data(message), self._now_ns())
            self._log_events()
            if self._config.lockstep and not self._runtime.awaiting_answer:
                self._answered.notify_all()

    def _take_input_messages(self) -> list[tuple[int, Input, float]]:
        """Take every input message waiting: (time DDS received it in ns, input, value)."""
        return [(info['received_timestamp'], which, float64_data(message))
                for which, sub in self._taken_inputs().items()
                for message, info in take_waiting(sub)]

    def _take_inputs(self, now_ns: int) -> None:
        """Hand the waiting input messages to the runtime, in the order they arrived.

        Each acts from the time DDS received it (:func:`arrival_ns`; with batched ticks,
        from the physics period it arrived in); when the node clock follows an external
        ``/clock`` the receive time (system clock) is not on the node clock, and every
        input acts from ``now_ns``.
        """
        arrivals = self._take_input_messages()
        if not arrivals:
            return
        arrivals.sort(key=lambda arrival: arrival[0])
        for received_ns, which, value in arrivals:
            arrival = now_ns if self._ros_time_active else arrival_ns(received_ns, now_ns)
            self._runtime.catch_up(arrival)
            self._runtime.receive(which, value, arrival)

    def _drop_inputs(self) -> None:
        """Drop the input messages waiting (what came while a managed node was inactive)."""
        self._take_input_messages()

    def _set_priority(self) -> None:
        """Put the physics thread on SCHED_FIFO at ``physics_priority``; at 0, keep it on
        normal scheduling with short time slices (:func:`request_time_slice`)."""
        priority = self._config.physics_priority
        if priority == 0:
            taken = request_time_slice()
            self.get_logger().debug(
                f'physics thread: time slices of {PHYSICS_TIME_SLICE_NS / 1e6:g} ms '
                + ('requested' if taken else 'not available here'))
            return
        try:
            # pid 0: the calling thread (Linux schedules threads one by one).
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (PermissionError, AttributeError) as exc:
            self.get_logger().warning(
                f'physics_priority = {priority}: SCHED_FIFO refused ({exc}); the physics '
                'thread runs on normal scheduling (allow it with CAP_SYS_NICE or an rtprio '
                'limit in /etc/security/limits.conf)')
        else:
            self.get_logger().info(f'physics thread on SCHED_FIFO, priority {priority}')

    def _run_physics(self) -> None:
        self._set_priority()
        pacer = Pacer()
        catch_up = 0.0 if self._clock_publisher is None else SIMULATED_CATCH_UP
        try:
            if self._config.lockstep:
                self._wait_for_controller()
            while not self._stop.is_set():
                config = self._runtime.config
                if self._runtime.batches_ticks:
                    delay = self._runtime.next_tick_delay(self._node_clock_ns())
                else:
                    delay = pacer.delay(config.physics_period, config.real_time_factor,
                                        catch_up)
                if delay > 0.0 and self._sleep(delay):
                    return
                self._on_tick()
                if config.lockstep:
                    self._await_answer()
        except Exception:
            if self._stop.is_set() or not self.context.ok():
                return                       # shutting down: the publishers are gone
            raise

    def _sleep(self, delay: float) -> bool:
        """Wait ``delay`` s of wall time; return True if the node is stopping.

        A wait of up to :data:`PLAIN_SLEEP` is one ``time.sleep``, half the CPU of an
        ``Event.wait`` (which builds a lock and a waiter each time): at 1 kHz the
        difference is 1-2 % of a core. Stopping then waits for at most that long.
        """
        if delay <= PLAIN_SLEEP:
            time.sleep(delay)
            return self._stop.is_set()
        return self._stop.wait(delay)

    def _on_tick(self) -> None:
        with self._lock:
            if self._clock_publisher is None:
                now = self._node_clock_ns()
                self._take_inputs(now)
                sample = self._runtime.tick(now)
            else:
                sample = self._runtime.tick_simulated()
            self._log_events()
            truth = self._runtime.take_ground_truth()
        if sample is not None:
            self._publish(sample)
        if truth is not None and self._ground_truth is not None:
            self._publish(truth, ground_truth=True)
        if self._clock_publisher is not None:
            self._clock_publisher.publish(Clock(clock=_stamp(self._runtime.clock_ns)))

    def _wait_for_controller(self) -> None:
        """Lockstep start: wait for a controller, matched, before the first state.

        That is: both valve topics have a matched writer, and joint_states has readers,
        every one the graph shows matched (a recorder that is already there misses no
        state). At most :data:`LOCKSTEP_DISCOVERY_TIMEOUT`; the first state is then
        published whether or not the controller is there (its answer is awaited as
        any other).
        """
        valves = [self._subscriptions_by_input[i] for i in (Input.VALVE_A, Input.VALVE_B)]
        topic = self._joint_states.topic_name

        def matched() -> bool:
            readers = self._joint_states.get_subscription_count()
            return (readers > 0 and readers >= self.count_subscribers(topic)
                    and all(sub.get_publisher_count() > 0 for sub in valves))
        if matched():
            return
        self.get_logger().info(f'lockstep: waiting up to {LOCKSTEP_DISCOVERY_TIMEOUT:g} s for a '
                               'controller (a reader of joint_states, writers of both valve '
                               'commands)')
        deadline = time.monotonic() + LOCKSTEP_DISCOVERY_TIMEOUT
        while not matched():
            if time.monotonic() > deadline:
                self.get_logger().warning('lockstep: no controller in the graph; starting '
                                          'without one')
                return
            if self._stop.wait(LOCKSTEP_POLL_PERIOD):
                return

    def _await_answer(self) -> None:
        """Lockstep: hold the physics thread until both valve topics answered the last state."""
        timeout = self._runtime.config.lockstep_timeout
        deadline = time.monotonic() + timeout
        with self._answered:
            while self._runtime.awaiting_answer and not self._stop.is_set():
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    self._runtime.lockstep_timed_out(timeout)
                    self._log_events()
                    return
                if self._answered_once:
                    self._answered.wait(remaining)
                elif (not self._answered.wait(min(remaining, LOCKSTEP_RESEND_PERIOD))
                      and self._runtime.awaiting_answer):
                    # No tick since: the runtime's last publication is still the newest.
                    self._publish(self._runtime.last_publication)
            if not self._stop.is_set():
                self._answered_once = True

    def _publish(self, sample: Sample, ground_truth: bool = False) -> None:
        """Publish a sample on the measurement topics, or on the ground-truth ones."""
        if ground_truth:
            joint_states, pressure_a, pressure_b = self._ground_truth
            variance = 0.0
        else:
            joint_states, pressure_a, pressure_b = self._measured
            variance = self._runtime.sensors.pressure_variance
        sec, nanosec = divmod(sample.stamp_ns, 1_000_000_000)
        joint_states.publish(self._joint_template.pack(sec, nanosec, sample.position,
                                                       sample.velocity, sample.effort))
        pressure = self._pressure_template
        pressure_a.publish(pressure.pack(sec, nanosec, sample.pressure_a, variance))
        pressure_b.publish(pressure.pack(sec, nanosec, sample.pressure_b, variance))
        if self._temperatures is not None and not ground_truth:
            temperature = self._temperature_template
            self._temperatures[0].publish(
                temperature.pack(sec, nanosec, sample.temperature_a - 273.15))
            self._temperatures[1].publish(
                temperature.pack(sec, nanosec, sample.temperature_b - 273.15))

    def _publish_diagnostics(self) -> None:
        with self._lock:
            if self._runtime is None:            # a call queued before cleanup, as above
                return
            now = self._now_ns()
            report = self._runtime.diagnostics(now)
        status = DiagnosticStatus(
            level=bytes([int(report.level)]),
            name=motor_status_name(self.get_fully_qualified_name()),
            message=report.message,
            hardware_id=f'airmotor_sim{self.get_fully_qualified_name()}',
            values=[KeyValue(key=key, value=value) for key, value in report.values])
        self._diagnostics.publish(DiagnosticArray(header=Header(stamp=_stamp(now)),
                                                  status=[status]))

    def _publish_faults(self, changed_only: bool = True) -> None:
        active = self._runtime.faults.active
        if changed_only and active == self._faults_published:
            return
        self._faults_published = active
        self._faults.publish(String(data=','.join(active)))

    def _on_fault(self, name: str, request: SetBool.Request,
                  response: SetBool.Response) -> SetBool.Response:
        with self._lock:
            if self._runtime is None:            # a call queued before cleanup, as above
                response.success = False
                response.message = 'not configured: no fault to change'
                return response
            self._runtime.catch_up(self._now_ns())
            response.message = self._runtime.set_fault(name, request.data)
            self._log_events()
            self._publish_faults()
        response.success = True
        return response

    def _on_reset(self, _request: Trigger.Request,
                  response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            if self._runtime is None:            # a call queued before cleanup, as above
                response.success = False
                response.message = 'not configured: nothing to reset'
                return response
            self._runtime.catch_up(self._now_ns())
            state = self._runtime.reset()
            self._log_events()
            self._publish_faults()
        response.success = True
        response.message = (f'reset to the initial state, valves closed: phi = {state.phi:g} rad, '
                            f'omega = {state.omega:g} rad/s, p_a = {state.p_a:g} Pa, '
                            f'p_b = {state.p_b:g} Pa')
        return response


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM.

    Parameters
    ----------
    args : sequence of str, optional
        Command line (default ``sys.argv``), with ROS arguments after ``--ros-args``.

    Returns
    -------
    int
        0 after a clean stop, 2 for an invalid parameter or params file (one error line).

    Notes
    -----
    The EventsExecutor (``rclpy.experimental``, Jazzy's rclpy 7.1) waits and dispatches
    in C++ and holds the GIL only while a callback runs, so the physics thread gets it
    back sooner; the SingleThreadedExecutor rebuilds its wait set in Python for every
    callback, several hundred microseconds of GIL per message here. Its timers do not
    follow ``/clock`` (ros2/rclcpp#2457), which is why the node's only timer is on the
    steady clock.
    """
    return run_node(MotorNode, NODE_NAME, ALL_SPECS, args, EventsExecutor)


if __name__ == '__main__':
    sys.exit(main())
