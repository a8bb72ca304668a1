"""``motor_lifecycle_node``: motor_node as a managed (lifecycle) node, node name ``air_motor``.

The same node as :mod:`airmotor_sim.ros.motor_node` (it is a subclass and calls its
set-up, start and stop), driven through the ROS 2 lifecycle: ``ros2 lifecycle set
/air_motor configure`` and so on, or lifecycle_msgs ``~/change_state``/``~/get_state``.

- Constructed (unconfigured): the parameters are declared; a value that breaks its own
  rule ends the process with exit code 2, as for motor_node. ``ros2 param set`` is
  checked against each value's own rule only; the rules between values wait for
  configure.
- configure: all parameters validated together (a broken rule is logged and the
  transition fails: the node stays unconfigured), the runtime built (model, integrator,
  initial state) and its kernels loaded (run once); on a cold cache, in a process of its
  own, compiled beside it as motor_node's (the plain-Python ones until then); topics, ``~/reset``
  and the diagnostics timer created, publishers disabled.
- activate: commands received while inactive are dropped (valves closed), publishing
  and the physics loop start.
- deactivate: the physics loop stops, the valves close and the state is held: time
  does not run (on the node clock the next activation starts a fresh interval; on the
  simulated clock it simply did not advance); publishing stops.
- cleanup: everything configure created is destroyed; shutdown, from any state, too.
- errors: an exception in a transition (rclpy turns it into ERROR without a word; the
  node names it in the ErrorProcessing log line), a non-finite state
  of the model (motor_node's recovery: valves closed, state reset) or a failure of the
  physics loop while active take the node through ErrorProcessing, which stops and
  destroys what configure created, to unconfigured; the process goes on.

Run it with ``ros2 run airmotor_sim motor_lifecycle_node --ros-args --params-file
motor.yaml``. The plain ``motor_node`` stays the default: most users want the motor
running at start, as ``ros2 run`` gives it.
"""

from __future__ import annotations

import functools
import sys
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.experimental import EventsExecutor
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.driver.runtime import Sample
from airmotor_sim.driver.warmup import start_plain
from airmotor_sim.ros.motor_node import NODE_NAME, MotorNode
from airmotor_sim.ros.support import run_node

#: Period in s of the check that turns a fault of the active physics loop into
#: ErrorProcessing (on the steady clock, in the executor's thread).
SUPERVISION_PERIOD = 0.1

_Transition = Callable[['MotorLifecycleNode', LifecycleState], TransitionCallbackReturn]


def _reported(transition: _Transition) -> _Transition:
    """Have an exception in ``transition`` end it with ERROR and be named by ErrorProcessing.

    rclpy turns an exception in a transition callback into ERROR and drops it; then the
    log would only say that a transition failed, not why.
    """
    @functools.wraps(transition)
    def run(node: MotorLifecycleNode, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            return transition(node, state)
        except Exception as exc:
            node._error = f'{transition.__name__.removeprefix("on_")} raised {exc!r}'
            return TransitionCallbackReturn.ERROR
    return run


class MotorLifecycleNode(LifecycleNodeMixin, MotorNode):
    """The simulated air motor as a managed node (see the module docstring).

    Parameters
    ----------
    own_process : bool
        As :class:`~airmotor_sim.ros.motor_node.MotorNode`'s: on a cold kernel cache
        configure compiles beside the plain kernels (keyword only).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``cli_args``, ...).

    Raises
    ------
    ParameterError
        If a parameter value breaks its own rule (the node is destroyed first).
    """

    def __init__(self, *, own_process: bool = False, **kwargs: Any) -> None:
        Node.__init__(self, NODE_NAME, **kwargs)
        self._own_process = own_process
        self._init_physics()
        self._configured = False
        self._active = False
        self._error: str | None = None
        try:
            self._declare_parameters()
        except ParameterError:
            self.destroy_node()
            raise
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._accept_parameters)
        LifecycleNodeMixin.__init__(self)
        self.create_timer(SUPERVISION_PERIOD, self._supervise,
                          clock=RclpyClock(clock_type=ClockType.STEADY_TIME))

    # Parameters: each value's own rule until configure -------------------------------

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        if self._configured:
            return super()._validate_parameters(parameters)
        for parameter in parameters:
            if parameter.name in MotorNodeParameters.SPECS:
                try:
                    MotorNodeParameters.SPECS[parameter.name].check(parameter.value)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _accept_parameters(self, parameters: list[Parameter]) -> None:
        if self._configured:
            super()._accept_parameters(parameters)

    def _create_output(self, message_type: type, topic: str, qos: QoSProfile) -> Publisher:
        return self.create_lifecycle_publisher(message_type, topic, qos)

    # Transitions -----------------------------------------------------------------------

    @_reported
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters, build the runtime, create topics; compile its kernels."""
        plain = self._own_process and start_plain()
        try:
            # get_parameter_or: an optional parameter declared unset reads as None.
            self._read_parameters({name: self.get_parameter_or(name, Parameter(name)).value
                                   for name in MotorNodeParameters.SPECS})
        except ParameterError as exc:
            self.get_logger().error(f'configure refused: {exc}')
            return TransitionCallbackReturn.FAILURE
        plain = self._kernels.warm_up(self._motor_parameters, plain)
        self._set_up()
        self._configured = True
        self.get_logger().info(self._motor_parameters.summary() + '; configured (inactive)')
        if plain:
            self._kernels.compile_beside(self._motor_parameters)
        return super().on_configure(state)

    @_reported
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop what came while inactive (valves closed), enable publishing, start the loop."""
        with self._physics.lock:
            self._physics.drop_inputs()
            self._runtime.hold()
        result = super().on_activate(state)
        self._error = None
        self._start_physics()
        self._active = True
        self.get_logger().info('active: physics loop running')
        return result

    @_reported
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the loop, close the valves, hold the state; ERROR after a fault."""
        self._halt()
        result = super().on_deactivate(state)
        if self._error is not None:
            return TransitionCallbackReturn.ERROR
        self.get_logger().info('inactive: valves closed, state held')
        return result

    @_reported
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure created."""
        self._tear_down()
        self.get_logger().info('unconfigured: topics destroyed; configure to run again')
        return super().on_cleanup(state)

    @_reported
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop and destroy everything, from whichever state."""
        self._halt()
        self._tear_down()
        self.get_logger().info('finalized: physics stopped, topics destroyed')
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """ErrorProcessing: stop and destroy what configure created; back to unconfigured."""
        self.get_logger().error(
            f'error processing ({self._error or "a transition failed"}): physics stopped, '
            'topics destroyed; configure and activate to run again')
        self._halt()
        self._tear_down()
        self._error = None
        return super().on_error(state)

    # Helpers ---------------------------------------------------------------------------

    def _halt(self) -> None:
        self._active = False
        self._physics.stop()
        if self._configured:
            with self._physics.lock:
                self._runtime.hold()

    def _tear_down(self) -> None:
        if not self._configured:
            return
        self._configured = False
        self._physics.detach()
        self.hidden_subscriptions = self._physics.taken_subscriptions
        for subscription in self._subscriptions_by_input.values():
            self.destroy_subscription(subscription)
        for publisher in (*self._measured.publishers,
                          *(self._ground_truth.publishers if self._ground_truth else ()),
                          self._faults, self._diagnostics, self._clock_publisher):
            if publisher is not None:
                self.destroy_lifecycle_publisher(publisher)
        for service in (self._reset_service, *self._fault_services):
            self.destroy_service(service)
        self.destroy_timer(self._diagnostics_timer)
        self._runtime = None

    def _on_physics_failure(self, error: Exception) -> None:
        self._error = f'physics loop failed: {error!r}'   # reported through ErrorProcessing

    def _publish_tick(self, sample: Sample | None, truth: Sample | None) -> None:
        super()._publish_tick(sample, truth)
        latched_error = self._runtime.plant.latched_error
        if latched_error is not None and self._error is None:
            self._error = latched_error
            self._physics.request_stop()

    def _supervise(self) -> None:
        if self._active and self._error is not None:
            self.get_logger().error(f'{self._error}: leaving the active state')
            self.trigger_deactivate()


def main(args: Sequence[str] | None = None) -> int:
    """Run the managed node until SIGINT or SIGTERM: as :func:`motor_node.main
    <airmotor_sim.ros.motor_node.main>` (the same arguments and exit codes; 2 only for a
    value that breaks its own rule or a bad params file)."""
    return run_node(functools.partial(MotorLifecycleNode, own_process=True), NODE_NAME,
                    MotorNodeParameters.SPECS, args, EventsExecutor)


if __name__ == '__main__':
    sys.exit(main())
