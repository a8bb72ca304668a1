"""``ros2 param dump`` and ``ros2 param load`` against the installed nodes, over DDS.

The test does what ros2param does (ros2cli ``ros2param/verb/dump.py`` and ``load.py``):
it lists every parameter name through the node's ListParameters service, gets all values
in ONE GetParameters request (rclpy answers an empty list for a whole request that holds
one unset name), writes the dump file, and loads it back with ``load_parameter_file``
(one SetParameters request). Then it starts a second node from the dump.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from airmotor_sim.config_schema import read_params_file
from airmotor_sim.control.speed_loop import CONTROLLER_SPECS
from airmotor_sim.harness.processes import NodeProcess, shipped_config
from airmotor_sim.harness.dds_loop import spin_until
from airmotor_sim.ros.motor_node import ALL_SPECS

#: The parameters every rclpy node of Jazzy declares itself.
ROS_PARAMETERS = {'use_sim_time', 'start_type_description_service'}
CASES = [('motor_node', 'motor.yaml', '/air_motor', ALL_SPECS),
         ('motor_node', 'motor_n16.yaml', '/air_motor', ALL_SPECS),
         ('speed_controller', 'speed_controller.yaml', '/speed_controller', CONTROLLER_SPECS)]


def _call(executor, request, what: str, attempts: int = 3):
    """Return the answer of ``request()`` (a parameter service call; idempotent).

    A request sent before the server has matched the client is lost (the graph may
    already list the service, or still list that of a node just stopped): after 10 s
    without an answer it is sent again, at most ``attempts`` times.
    """
    for attempt in range(attempts):
        future = request()
        try:
            spin_until(executor, future.done, 10.0, what)
        except TimeoutError:
            future.cancel()
            if attempt == attempts - 1:
                raise
        else:
            return future.result()


def _dump(executor, client: AsyncParameterClient) -> tuple[dict, dict]:
    """Return {name: value} and {name: descriptor} as ros2 param dump and describe get them."""
    assert client.wait_for_services(timeout_sec=20.0)
    names = sorted(_call(executor, client.list_parameters, 'list_parameters').result.names)
    values = _call(executor, lambda: client.get_parameters(names), 'get_parameters').values
    assert len(values) == len(names), 'GetParameters answered an empty list'
    descriptors = _call(executor, lambda: client.describe_parameters(names),
                        'describe_parameters').descriptors
    assert all(v.type != ParameterType.PARAMETER_NOT_SET for v in values)
    return ({n: parameter_value_to_python(v) for n, v in zip(names, values)},
            {d.name: d for d in descriptors})


@pytest.mark.parametrize('executable, params_file, node_name, specs', CASES)
def test_dump_and_load_round_trip_every_parameter(
        ros_context, executor, tmp_path: Path, executable: str, params_file: str,
        node_name: str, specs: dict) -> None:
    cli = Node('ros2param_cli', context=ros_context)
    executor.add_node(cli)
    client = AsyncParameterClient(cli, node_name)
    process = NodeProcess(executable, ['--params-file', str(shipped_config(params_file))])
    try:
        values, descriptors = _dump(executor, client)
        dump = tmp_path / 'dump.yaml'
        dump.write_text(yaml.dump({node_name: {'ros__parameters': values}},
                                  default_flow_style=False))
        results = _call(executor, lambda: client.load_parameter_file(str(dump)),
                        'set_parameters').results
        after, _ = _dump(executor, client)
    finally:
        code, output = process.stop()
    assert code == 0, output
    assert set(values) == set(specs) | ROS_PARAMETERS
    # Every value is the params file's (or the default where the file has none).
    given = read_params_file(shipped_config(params_file), node_name.lstrip('/'))
    assert {n: values[n] for n in given} == given
    # Loading the dump is accepted, except for the read-only parameters, which ROS 2
    # refuses to set whatever the value (as `ros2 param load` reports), and changes nothing.
    names = sorted(values)
    for name, result in zip(names, results):
        if descriptors[name].read_only:
            assert not result.successful and 'read-only' in result.reason, (name, result)
        else:
            assert result.successful, (name, result.reason)
    assert after == values
    # Every floating-point parameter publishes a finite range (GUI sliders).
    for name, descriptor in descriptors.items():
        if descriptor.type == ParameterType.PARAMETER_DOUBLE and name in specs:
            (span,) = descriptor.floating_point_range
            assert math.isfinite(span.from_value) and math.isfinite(span.to_value), name
    # A node started from the dump has the same values (a new client: the first one's
    # services may still be matched to the node that has stopped).
    again = NodeProcess(executable, ['--params-file', str(dump)])
    try:
        restarted, _ = _dump(executor, AsyncParameterClient(cli, node_name))
    finally:
        code, output = again.stop()
    assert code == 0, output
    assert restarted == values
