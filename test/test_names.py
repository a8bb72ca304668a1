"""Names under a namespace: start-up error lines, the diagnostic status, the aggregator file.

Two motors in /left and /right (as one launch file would start them) must be told apart
in their log lines and in diagnostic tools.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from airmotor_sim.harness.processes import NodeProcess, installed_executable, shipped_config
from airmotor_sim.harness.scenario import spin_until
from airmotor_sim.interfaces import MOTOR_NODE, fully_qualified_name, motor_status_name
from airmotor_sim.ros.support import logger_name, remapped_name

NAMESPACES = ('/left', '/right')


@pytest.mark.parametrize('ros_args, expected', [
    ([], '/air_motor'),
    (['-r', '__ns:=/left'], '/left/air_motor'),
    (['--remap', '__ns:=/robot/left'], '/robot/left/air_motor'),
    (['-r', '__ns:=left'], '/left/air_motor'),
    (['-r', '__node:=m1', '-r', '__ns:=/a'], '/a/m1'),
    (['-r', '__name:=m2'], '/m2'),
    (['-r', 'air_motor:__ns:=/mine', '-r', 'other:__ns:=/theirs'], '/mine/air_motor'),
    (['-r', 'other:__node:=x'], '/air_motor'),
    (['-r', '__ns:=/first', '-r', '__ns:=/second'], '/first/air_motor'),   # rcl: first match
    (['-r', 'joint_states:=js'], '/air_motor'),
])
def test_the_remapped_name_is_read_from_the_ros_arguments(ros_args, expected) -> None:
    assert remapped_name(['motor_node', '--ros-args', *ros_args], MOTOR_NODE) == expected
    assert remapped_name(['motor_node', '--ros-args', '-r', '__ns:=/x', '--', '-r',
                          '__ns:=/y'], MOTOR_NODE) == '/x/air_motor'


def test_logger_and_status_names_follow_the_fully_qualified_name() -> None:
    assert logger_name('/left/air_motor') == 'left.air_motor'
    assert logger_name('/air_motor') == 'air_motor'
    assert fully_qualified_name('/', 'air_motor') == '/air_motor'
    assert motor_status_name('/left/air_motor') == '/left/air_motor: simulated air motor'


@pytest.mark.parametrize('executable, node', [('motor_node', 'air_motor'),
                                              ('speed_controller', 'speed_controller')])
def test_start_up_errors_name_the_node_in_its_namespace(
        ros_domain_id, tmp_path: Path, executable: str, node: str) -> None:
    # Two nodes of one launch, both misconfigured, each in its namespace.
    processes = [subprocess.Popen(
        [str(installed_executable(executable)), '--ros-args', '-r', f'__ns:={namespace}',
         '--params-file', str(tmp_path / 'missing.yaml')],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        for namespace in NAMESPACES]
    errors = [process.communicate(timeout=30.0)[1] for process in processes]
    for namespace, process, err in zip(NAMESPACES, processes, errors):
        assert process.returncode == 2
        (line,) = err.strip().splitlines()
        assert re.match(rf'\[ERROR\] \[[0-9.]+\] \[{namespace[1:]}\.{node}\]: ', line), line
        assert 'cannot be read' in line
    # And a bad value, found once the node exists, under a renamed node.
    result = subprocess.run(
        [str(installed_executable(executable)), '--ros-args', '-r', '__ns:=/left', '-r',
         f'{node}:__node:=renamed', '-p', 'control_rate:=0.0' if node == 'speed_controller'
         else 'vanes:=2'], capture_output=True, text=True, timeout=30.0)
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert '[left.renamed]: parameter ' in line, line


def _analyzers() -> dict:
    config = yaml.safe_load(shipped_config('diagnostic_aggregator.yaml').read_text())
    group = config['analyzers']['ros__parameters']['air_motors']
    assert group['type'] == 'diagnostic_aggregator/AnalyzerGroup'
    return group['analyzers']


def _matches(analyzer: dict, name: str) -> bool:
    """Whether diagnostic_aggregator's GenericAnalyzer takes the status ``name``."""
    assert analyzer['type'] == 'diagnostic_aggregator/GenericAnalyzer'
    starts = [*analyzer.get('startswith', []), *analyzer.get('find_and_remove_prefix', [])]
    return (any(re.fullmatch(r, name) for r in analyzer.get('regex', []))
            or name in analyzer.get('expected', [])
            or any(name.startswith(s) for s in starts)
            or any(c in name for c in analyzer.get('contains', [])))


def test_two_motors_in_namespaces_publish_distinct_statuses_each_in_its_group(
        ros_context, executor) -> None:
    statuses: dict[str, str] = {}
    watcher = Node('watcher', context=ros_context)
    watcher.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.update(
        {s.name: s.hardware_id for s in m.status}), 10)
    executor.add_node(watcher)
    motors = [NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                         '-r', f'__ns:={namespace}'])
              for namespace in NAMESPACES]
    expected = {motor_status_name(fully_qualified_name(namespace, MOTOR_NODE)): namespace
                for namespace in NAMESPACES}
    try:
        spin_until(executor, lambda: set(expected) <= set(statuses), 30.0,
                   'a diagnostics status from each motor')
    finally:
        outputs = [motor.stop() for motor in motors]
    for code, output in outputs:
        assert code == 0, output
    assert set(expected) == {'/left/air_motor: simulated air motor',
                             '/right/air_motor: simulated air motor'}
    analyzers = _analyzers()
    for name, namespace in expected.items():
        assert statuses[name] == f'airmotor_sim{namespace}/air_motor'
        taking = [key for key, analyzer in analyzers.items() if _matches(analyzer, name)]
        assert taking == [namespace.strip('/')], (name, taking)
    # A motor without a namespace is in neither group (the file says how to add one).
    assert not any(_matches(a, motor_status_name('/air_motor')) for a in analyzers.values())
