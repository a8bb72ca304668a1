"""motor_lifecycle_node as installed: transitions through the lifecycle_msgs services of
the real process (what ``ros2 lifecycle set /air_motor ...`` calls)."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import pytest
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from airmotor_sim.harness.processes import NodeProcess, shipped_config
from node_harness import Probe, spin_until, stamp_seconds

OPEN = 0.003


class Lifecycle:
    """Clients of /air_motor's lifecycle and parameter services."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        node = probe.node
        self._change = node.create_client(ChangeState, '/air_motor/change_state')
        self._get = node.create_client(GetState, '/air_motor/get_state')
        self._set = node.create_client(SetParameters, '/air_motor/set_parameters')
        for client in (self._change, self._get, self._set):
            spin_until(probe.executor, client.service_is_ready, 30.0, client.srv_name)

    def _call(self, client, request):
        future = client.call_async(request)
        spin_until(self.probe.executor, future.done, 30.0, client.srv_name)
        return future.result()

    def state(self) -> str:
        return self._call(self._get, GetState.Request()).current_state.label

    def change(self, transition: int) -> bool:
        return self._call(self._change, ChangeState.Request(
            transition=Transition(id=transition))).success

    def set(self, **values) -> list:
        return self._call(self._set, SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg()
            for name, value in values.items()])).results


def _start(*ros_args: str, env: dict[str, str] | None = None) -> NodeProcess:
    return NodeProcess('motor_lifecycle_node',
                       ['--params-file', str(shipped_config('motor.yaml')), *ros_args],
                       env=env)


def _no_state_for(probe: Probe, seconds: float) -> bool:
    """Return True if no joint_states came for ``seconds``, counted from when the probe's
    subscription is matched with the motor's publisher (before that, none could come)."""
    subscription, = (s for s in probe.node.subscriptions if s.topic_name == '/joint_states')
    spin_until(probe.executor, lambda: subscription.get_publisher_count() > 0, 30.0,
               "the probe matched with the motor's joint_states")
    probe.joint_states.clear()
    probe.spin_for(seconds)
    return not probe.joint_states


#: The load torque at which the injected tick raises, N m.
MARKER = 12345.0
#: Injected into the node's process (Python runs a sitecustomize module on its path at
#: start): no parameter or input the node accepts makes its physics loop or a transition
#: raise (every failure of the model is a non-finite state, which the node recovers
#: from), so the tests make one of their own.
_FAILURES = textwrap.dedent('''
    import os
    from airmotor_sim.driver.runtime import MotorRuntime
    from airmotor_sim.ros import motor_lifecycle_node

    FAIL = os.environ['AIRMOTOR_TEST_FAIL']
    MARKER = float(os.environ['AIRMOTOR_TEST_MARKER'])

    if FAIL == 'tick':                  # the loop raises once the load is MARKER
        tick = MotorRuntime.tick

        def failing_tick(self, *args, **kwargs):
            if self.command.load_torque == MARKER:
                raise RuntimeError('injected failure of a tick')
            return tick(self, *args, **kwargs)
        MotorRuntime.tick = failing_tick
    elif FAIL == 'configure':           # the first configure raises
        node_class = motor_lifecycle_node.MotorLifecycleNode
        set_up, calls = node_class._set_up, []

        def failing_set_up(self, *args):
            calls.append(args)
            if len(calls) == 1:
                raise RuntimeError('injected failure of configure')
            return set_up(self, *args)
        node_class._set_up = failing_set_up
''')


def _failing(tmp_path: Path, where: str) -> dict[str, str]:
    """The environment of a node process whose ``where`` ('tick', 'configure') raises."""
    (tmp_path / 'sitecustomize.py').write_text(_FAILURES)
    return {'PYTHONPATH': os.pathsep.join([str(tmp_path), os.environ.get('PYTHONPATH', '')]),
            'AIRMOTOR_TEST_FAIL': where, 'AIRMOTOR_TEST_MARKER': repr(MARKER)}


def test_transitions_configure_activate_deactivate_cleanup_shutdown(ros_context,
                                                                   executor) -> None:
    # publish_rate above physics_rate: each value keeps its own rule, so the node comes
    # up; the rule between them is configure's.
    process = _start('-p', 'publish_rate:=2000.0')
    try:
        probe = Probe(ros_context, executor)
        lifecycle = Lifecycle(probe)
        assert lifecycle.state() == 'unconfigured'
        assert not lifecycle.change(Transition.TRANSITION_CONFIGURE)
        assert lifecycle.state() == 'unconfigured'
        result, = lifecycle.set(publish_rate=100.0)
        assert result.successful
        result, = lifecycle.set(vanes=2)                  # read-only whatever the state
        assert not result.successful
        assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
        assert lifecycle.state() == 'inactive'
        # Configured, its rules between values hold again.
        result, = lifecycle.set(publish_rate=2000.0)
        assert not result.successful and 'physics_rate' in result.reason
        assert _no_state_for(probe, 0.5)

        assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
        assert lifecycle.state() == 'active'
        probe.wait_for_subscribers()
        probe.hold(OPEN, -OPEN)
        spin_until(executor, lambda: probe.joint_states
                   and probe.joint_states[-1].velocity[0] > 20.0, 20.0, 'the motor to run')

        assert lifecycle.change(Transition.TRANSITION_DEACTIVATE)
        assert lifecycle.state() == 'inactive'
        probe.wait_for_silence(probe.joint_states, 1.0, 20.0, 'joint_states to stop')
        last, mark = probe.joint_states[-1], len(probe.joint_states)
        # Time does not run while inactive: the first state after activation is the held
        # one (it was at most a publish period and a physics tick ahead of the last
        # published), not 1 s further on.
        assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
        spin_until(executor, lambda: len(probe.joint_states) > mark, 10.0,
                   'states after activation')
        first = probe.joint_states[mark]
        speed = last.velocity[0]
        assert 0.0 <= first.position[0] - last.position[0] <= 0.02 * speed
        assert first.velocity[0] > 0.5 * speed
        assert stamp_seconds(first) - stamp_seconds(last) > 1.0
        # The valves were closed and commands stopped: the rotor comes to rest.
        probe.hold(None)
        spin_until(executor, lambda: probe.joint_states[-1].velocity[0] == 0.0, 20.0,
                   'the rotor to stop')

        # A command that comes while inactive is dropped: after activation the valves
        # stay closed (the physics thread, which takes the commands, was not running).
        assert lifecycle.change(Transition.TRANSITION_DEACTIVATE)
        probe.publish(OPEN, -OPEN)
        probe.spin_for(0.3)
        mark = len(probe.joint_states)
        assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
        spin_until(executor, lambda: probe.joint_states[mark:]
                   and stamp_seconds(probe.joint_states[-1])
                   - stamp_seconds(probe.joint_states[mark]) > 1.0, 20.0,
                   '1 s of states after activation')
        assert all(m.velocity[0] == 0.0 for m in probe.joint_states[mark:])

        assert lifecycle.change(Transition.TRANSITION_DEACTIVATE)
        assert lifecycle.change(Transition.TRANSITION_CLEANUP)
        assert lifecycle.state() == 'unconfigured'
        assert lifecycle.change(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert lifecycle.state() == 'finalized'
    finally:
        code, output = process.stop()
    assert code == 0, output
    assert 'Traceback' not in output
    assert ("configure refused: parameter 'publish_rate' = 2000.0: must be <= physics_rate"
            in output)
    assert output.count('air motor ready') == 1 and 'configured (inactive)' in output
    # Every transition says what it did, cleanup and shutdown too.
    assert 'unconfigured: topics destroyed; configure to run again' in output
    assert 'finalized: physics stopped, topics destroyed' in output


#: What the node logs after each failure of the active physics loop.
_FAILURE_LOGS = {
    'non-finite state': ('non-finite', 'error processing'),
    'exception': ("physics loop failed: RuntimeError('injected failure of a tick'): leaving "
                  'the active state', 'error processing (physics loop failed'),
}


@pytest.mark.parametrize('failure', list(_FAILURE_LOGS))
def test_a_failure_while_active_goes_through_error_processing_to_unconfigured(
        ros_context, executor, tmp_path: Path, failure: str) -> None:
    # A load torque of 1e300 N m (finite, so it is taken) makes the state non-finite at
    # once. No motor the node accepts blows up by itself: one too stiff to integrate in
    # real time (inertia 1e-12 kg m^2) is refused at configure (issue 15). Nor does
    # anything make the loop raise: the exception is injected (_FAILURES), on a load
    # torque of MARKER.
    exception = failure == 'exception'
    process = _start(env=_failing(tmp_path, 'tick') if exception else None)
    waited_in_vain = None
    try:
        probe = Probe(ros_context, executor)
        lifecycle = Lifecycle(probe)
        assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
        assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
        probe.wait_for_subscribers()
        probe.hold(OPEN, -OPEN)
        probe.load_torque(MARKER if exception else 1e300)
        spin_until(executor, lambda: lifecycle.state() == 'unconfigured', 20.0,
                   'error processing to end in unconfigured')
        probe.hold(None)
        # The process is alive and can be configured again.
        assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
        assert lifecycle.state() == 'inactive'
        assert State.PRIMARY_STATE_INACTIVE == 2
        assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
        assert lifecycle.state() == 'active'
    except TimeoutError as exc:         # with what the node said
        waited_in_vain = exc
    finally:
        code, output = process.stop()
    assert waited_in_vain is None, f'{waited_in_vain}:\n{output}'
    assert code == 0, output
    assert 'Traceback' not in output
    assert all(text in output for text in _FAILURE_LOGS[failure]), output


@pytest.mark.parametrize('active', [True, False], ids=['from active', 'from inactive'])
def test_shutdown_stops_and_destroys_everything_and_the_process_ends_cleanly(
        ros_context, executor, active: bool) -> None:
    process = _start()
    try:
        probe = Probe(ros_context, executor)
        lifecycle = Lifecycle(probe)
        assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
        if active:
            assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
            spin_until(executor, lambda: bool(probe.joint_states), 20.0, 'joint_states')
        shutdown = (Transition.TRANSITION_ACTIVE_SHUTDOWN if active
                    else Transition.TRANSITION_INACTIVE_SHUTDOWN)
        assert lifecycle.change(shutdown)
        assert lifecycle.state() == 'finalized'
        # The topics are gone from the graph, and nothing more is published.
        spin_until(executor, lambda: probe.node.count_publishers('/joint_states') == 0, 20.0,
                   'joint_states to leave the graph')
        probe.wait_for_silence(probe.joint_states, 0.5, 20.0, 'joint_states to stop')
    finally:
        code, output = process.stop()
    assert code == 0, output
    assert 'Traceback' not in output
    assert 'finalized: physics stopped, topics destroyed' in output


def test_a_transition_that_raises_is_named_and_ends_in_unconfigured(
        ros_context, executor, tmp_path: Path) -> None:
    process = _start(env=_failing(tmp_path, 'configure'))
    try:
        probe = Probe(ros_context, executor)
        lifecycle = Lifecycle(probe)
        assert not lifecycle.change(Transition.TRANSITION_CONFIGURE)
        assert lifecycle.state() == 'unconfigured'
        assert lifecycle.change(Transition.TRANSITION_CONFIGURE)      # the second works
        assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
        assert lifecycle.state() == 'active'
    finally:
        code, output = process.stop()
    assert code == 0, output
    assert ("error processing (configure raised RuntimeError('injected failure of "
            "configure')): physics stopped") in output


def test_a_value_that_breaks_its_own_rule_ends_the_start_with_exit_code_2() -> None:
    process = _start('-p', 'physics_rate:=-5.0')
    process.process.wait(timeout=60.0)           # it ends by itself
    code, output = process.stop()
    assert code == 2, output
    assert 'Traceback' not in output
    errors = [line for line in output.splitlines() if 'physics_rate' in line]
    assert len(errors) == 1 and "parameter 'physics_rate' = -5.0" in errors[0], output
