"""``motor_node``: the simulated air motor as a ROS 2 node (node name ``air_motor``).

A thin shell around :class:`airmotor_sim.driver.runtime.MotorRuntime`: it declares the
parameters of :class:`airmotor_sim.driver.motor_parameters.MotorNodeParameters` (the
model's and its own), feeds messages and node-clock readings to the runtime and
publishes what it returns. Interface (relative names):

- subscribes ``valve_a/command``, ``valve_b/command`` (std_msgs/Float64, signed spool
  displacement in m) and ``load_torque`` (std_msgs/Float64, N m);
- publishes ``joint_states`` (sensor_msgs/JointState), ``chamber_a/pressure``,
  ``chamber_b/pressure`` (sensor_msgs/FluidPressure, absolute Pa) and ``/diagnostics``
  (diagnostic_msgs/DiagnosticArray, 1 Hz of wall time); with ``publish_clock``, also
  ``/clock`` (rosgraph_msgs/Clock) at every physics tick; with ``thermal_model`` energy,
  ``chamber_a/temperature``, ``chamber_b/temperature`` (sensor_msgs/Temperature, deg C);
  with ``volume_model`` cells, ``cell_pressures`` (std_msgs/Float64MultiArray, the true
  absolute pressure of cell 0 ... N-1 in Pa, with each publication of the state);
- with a sensor model on (:mod:`airmotor_sim.driver.sensors`), also the true state on
  ``ground_truth/joint_states`` and ``ground_truth/chamber_{a,b}/pressure``;
- publishes the injected faults on ``faults`` (std_msgs/String, transient local);
- serves ``~/reset`` (std_srvs/Trigger; it clears every fault too) and
  ``~/fault/<name>`` (std_srvs/SetBool: true injects, false clears) for every fault of
  :mod:`airmotor_sim.driver.faults`.

The physics loop runs in a thread of its own (:mod:`airmotor_sim.ros.physics_thread`),
which on the node clock takes the inputs itself (:mod:`airmotor_sim.ros.rclpy_fast_path`).
The inputs on the simulated clock, the services, parameter changes and diagnostics stay
on the executor. Before anything goes live, the node runs its loop once on a throwaway
runtime (:mod:`airmotor_sim.driver.warmup`), so that numba loads every kernel from its
cache then. Run as a process of its own (:func:`main`) on a cold cache, it goes live at
once on the plain-Python variants of the physics kernels instead, while a child process
compiles them, then loads them and switches between two ticks
(:mod:`airmotor_sim.ros.kernel_switch`); built in a process with other work, it compiles
them before it goes live. See ``docs/sim_time.md`` for the simulated clock.

Run it with ``ros2 run airmotor_sim motor_node --ros-args --params-file motor.yaml``;
``motor_lifecycle_node`` runs the same node as a managed (lifecycle) node.
"""

from __future__ import annotations

import sys
from functools import partial
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, String
from std_srvs.srv import SetBool, Trigger

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.faults import FAULT_NAMES
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.driver.node_config import DIAGNOSTICS_PERIOD
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.driver.sensors import Sample
from airmotor_sim.driver.warmup import start_plain
from airmotor_sim.interfaces import (
    CELL_PRESSURES,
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
from airmotor_sim.ros.kernel_switch import KernelSwitch
from airmotor_sim.ros.physics_thread import PhysicsThread
from airmotor_sim.ros.qos import CLOCK_QOS, LATCHED_QOS, TOPIC_QOS
from airmotor_sim.ros.rclpy_fast_path import HiddenSubscriptions, float64_data
from airmotor_sim.ros.sample_topics import SampleTopics
from airmotor_sim.ros.support import (
    accept_exponent_doubles,
    declare_from_spec,
    run_node,
    time_message,
)

NODE_NAME = MOTOR_NODE


class MotorNode(HiddenSubscriptions):
    """The simulated air motor: physics loop, topics, diagnostics, reset, parameters.

    Parameters
    ----------
    own_process : bool
        True for a node that has its process to itself (:func:`main`): on a cold kernel
        cache it goes live at once on the plain kernels and compiles beside them. A node
        built among other work (in-process tests) compiles them before it goes live
        (keyword only). Either loads cached kernels before it goes live.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``cli_args``, ``namespace``,
        ``parameter_overrides``, ...).

    Raises
    ------
    ParameterError
        If a parameter value at start-up breaks a rule (the node is destroyed first).
    """

    def __init__(self, *, own_process: bool = False, **kwargs: Any) -> None:
        # Validating the parameters calls the first kernels: on the plain ones in a fresh
        # process of its own (numba's own start-up done first, start_plain), else watch
        # for compilations.
        plain = own_process and start_plain()
        super().__init__(NODE_NAME, **kwargs)
        self._init_physics()
        with on_first_compile(self._kernels.log_compiling):
            try:
                self._read_parameters(self._declare_parameters())
            except ParameterError:
                self.destroy_node()
                raise
        # Before anything goes live: the loop must never stop to compile or load a kernel.
        plain = self._kernels.warm_up(self._motor_parameters, plain)
        accept_exponent_doubles(self, MotorNodeParameters.SPECS)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._accept_parameters)
        self._set_up()
        self.get_logger().info(self._motor_parameters.summary())
        self._log_events()                   # what the runtime says at start (watchdog off)
        self._start_physics()
        if plain:
            self._kernels.compile_beside(self._motor_parameters)

    # Set-up, start and stop: called once here, and by the transitions of the managed
    # node (:mod:`airmotor_sim.ros.motor_lifecycle_node`). -----------------------------

    def _init_physics(self) -> None:
        self._runtime: MotorRuntime | None = None       # made by _set_up
        self._physics = PhysicsThread(self, self._publish_tick, self._log_events,
                                      self._on_physics_failure)
        self._kernels = KernelSwitch(self.get_logger(), self._physics)

    def _declare_parameters(self) -> dict[str, Any]:
        """Declare every parameter; return the values (ParameterError for a bad one)."""
        return {name: declare_from_spec(self, spec, MotorNodeParameters.DEFAULTS[name])
                for name, spec in MotorNodeParameters.SPECS.items()}

    def _read_parameters(self, values: dict[str, Any]) -> None:
        """Check all values, rules between them too (ParameterError), and keep them."""
        self._motor_parameters = MotorNodeParameters.from_mapping(values)

    def _create_output(self, message_type: type, topic: str, qos: QoSProfile) -> Publisher:
        """Create a publisher of the node's outputs (the managed node's are lifecycle ones)."""
        return self.create_publisher(message_type, topic, qos)

    def _set_up(self) -> None:
        """Create the runtime (model, integrator, state), the topics, services and timer."""
        params, config = self._motor_parameters.params, self._motor_parameters.config
        self._subscriptions_by_input = {
            which: self.create_subscription(Float64, which.value,
                                            partial(self._on_input, which), TOPIC_QOS, raw=True)
            for which in Input}
        self._runtime = MotorRuntime(
            params, config,
            {which: sub.topic_name for which, sub in self._subscriptions_by_input.items()})
        self._measured = SampleTopics(
            self._create_output, TOPIC_QOS, config.joint_name, JOINT_STATES,
            CHAMBER_A_PRESSURE, CHAMBER_B_PRESSURE,
            # thermal_model is read-only: the temperature topics exist for the node's life.
            (CHAMBER_A_TEMPERATURE, CHAMBER_B_TEMPERATURE)
            if params.thermal_model == 'energy' else None)
        # The sensor models are read-only: the ground-truth topics exist for the node's life.
        self._ground_truth = (
            SampleTopics(self._create_output, TOPIC_QOS, config.joint_name,
                         GROUND_TRUTH_JOINT_STATES, GROUND_TRUTH_PRESSURE_A,
                         GROUND_TRUTH_PRESSURE_B)
            if config.sensors_on else None)
        # volume_model is read-only: the cell pressures' topic exists for the node's life.
        self._cell_pressures = (self._create_output(Float64MultiArray, CELL_PRESSURES, TOPIC_QOS)
                                if params.volume_model == 'cells' else None)
        self._cell_layout = [MultiArrayDimension(label='cell', size=params.vanes,
                                                 stride=params.vanes)]
        self._faults = self._create_output(String, FAULTS, LATCHED_QOS)
        self._faults_published: tuple[str, ...] = ()
        self._diagnostics = self._create_output(DiagnosticArray, DIAGNOSTICS, TOPIC_QOS)
        self._clock_publisher = (self._create_output(Clock, CLOCK, CLOCK_QOS)
                                 if config.publish_clock else None)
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
        self._physics.attach(self._runtime, self._subscriptions_by_input,
                             self._measured.joint_states, self._clock_publisher)
        self.hidden_subscriptions = self._physics.taken_subscriptions

    def _start_physics(self) -> None:
        self._publish_faults(changed_only=False)
        self._physics.start()

    def destroy_node(self) -> None:
        """Stop the physics thread (and a compilation of its kernels), then destroy the node."""
        self._kernels.stop()
        self._physics.stop()
        self._physics.detach()
        super().destroy_node()

    @property
    def runtime(self) -> MotorRuntime:
        """The driver core (for inspection; it is driven by this node's callbacks)."""
        return self._runtime

    # Parameters ----------------------------------------------------------------------

    def _candidate(self, parameters: Sequence[Parameter]) -> MotorNodeParameters:
        return self._motor_parameters.replace(**{p.name: p.value for p in parameters
                                           if p.name in MotorNodeParameters.SPECS})

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        try:
            self._candidate(parameters)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _accept_parameters(self, parameters: list[Parameter]) -> None:
        self._motor_parameters = self._candidate(parameters)
        with self._physics.lock:
            self._runtime.catch_up(self._physics.now_ns())
            self._runtime.request(self._motor_parameters.params, self._motor_parameters.config)

    # Callbacks -----------------------------------------------------------------------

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

    def _on_physics_failure(self, error: Exception) -> None:
        raise error

    def _on_input(self, which: Input, message: bytes) -> None:
        """Take an input from the executor (on the simulated clock)."""
        with self._physics.lock:
            # The executor can still deliver a message taken before a managed node's
            # cleanup or error processing destroyed the subscription (and the runtime).
            if self._runtime is None:
                return
            self._runtime.receive(which, float64_data(message), self._physics.now_ns())
            self._log_events()
            if self._motor_parameters.config.lockstep:
                self._physics.notify_answer()

    def _publish_tick(self, sample: Sample | None, truth: Sample | None) -> None:
        """Publish what a tick returned: the measured sample and the ground truth."""
        if sample is not None:
            self._measured.publish(sample, self._runtime.measurement.sensors.pressure_variance)
            if self._cell_pressures is not None:
                message = Float64MultiArray(data=self._runtime.plant.cell_pressures())
                message.layout.dim = self._cell_layout
                self._cell_pressures.publish(message)
        if truth is not None and self._ground_truth is not None:
            self._ground_truth.publish(truth, 0.0)

    def _publish_diagnostics(self) -> None:
        with self._physics.lock:
            if self._runtime is None:            # a call queued before cleanup, as above
                return
            now = self._physics.now_ns()
            report = self._runtime.diagnostics(now, self._physics.clock_silence())
        status = DiagnosticStatus(
            level=bytes([int(report.level)]),
            name=motor_status_name(self.get_fully_qualified_name()),
            message=report.message,
            hardware_id=f'airmotor_sim{self.get_fully_qualified_name()}',
            values=[KeyValue(key=key, value=value) for key, value in report.values]
            + [KeyValue(key='kernels', value=self._kernels.status())])
        self._diagnostics.publish(DiagnosticArray(header=Header(stamp=time_message(now)),
                                                  status=[status]))

    def _publish_faults(self, changed_only: bool = True) -> None:
        active = self._runtime.faults.active
        if changed_only and active == self._faults_published:
            return
        self._faults_published = active
        self._faults.publish(String(data=','.join(active)))

    def _on_fault(self, name: str, request: SetBool.Request,
                  response: SetBool.Response) -> SetBool.Response:
        with self._physics.lock:
            if self._runtime is None:            # a call queued before cleanup, as above
                response.success = False
                response.message = 'not configured: no fault to change'
                return response
            self._runtime.catch_up(self._physics.now_ns())
            response.message = self._runtime.set_fault(name, request.data)
            self._log_events()
            self._publish_faults()
        response.success = True
        return response

    def _on_reset(self, _request: Trigger.Request,
                  response: Trigger.Response) -> Trigger.Response:
        with self._physics.lock:
            if self._runtime is None:            # a call queued before cleanup, as above
                response.success = False
                response.message = 'not configured: nothing to reset'
                return response
            self._runtime.catch_up(self._physics.now_ns())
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
    return run_node(partial(MotorNode, own_process=True), NODE_NAME,
                    MotorNodeParameters.SPECS, args, EventsExecutor)


if __name__ == '__main__':
    sys.exit(main())
