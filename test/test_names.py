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
from airmotor_sim.harness.dds_loop import spin_until
from airmotor_sim.interfaces import (
    MOTOR_DIAGNOSTIC_TASK,
    MOTOR_NODE,
    fully_qualified_name,
    motor_status_name,
)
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


# diagnostic_aggregator's naming, reimplemented from ros/diagnostics, branch ros2-jazzy
# (diagnostic_aggregator is C++ and not installable here). Cited by file and function.


def _output_name(name: str) -> str:
    """include/diagnostic_aggregator/status_item.hpp, getOutputName: each '/' to ' '."""
    return name.replace('/', ' ')


def _remove_leading_name_chaff(name: str, chaff: str) -> str:
    """include/diagnostic_aggregator/status_item.hpp, removeLeadingNameChaff."""
    if not chaff:
        return name
    last_slash = name.rfind('/')
    start_of_name = name[:last_slash] + '/'
    if name.find(chaff) == last_slash + 1:
        name = name[:last_slash + 1] + name[last_slash + 1 + len(chaff):]
    if name.find(':', last_slash) == last_slash + 1:
        name = start_of_name + name[last_slash + 2:]
    while name.find(' ', last_slash) == last_slash + 1:
        name = start_of_name + name[last_slash + 2:]
    return name


def _aggregated_names(status: str) -> list[str]:
    """The names the aggregator with the shipped file gives the status ``status``.

    src/aggregator.cpp, Aggregator::initAnalyzers: the base path is '/' + ``path``.
    src/analyzer_group.cpp, AnalyzerGroup::init: a group's path is its parent's path,
    '/', its ``path``; a GenericAnalyzer is initialised with its group's path.
    include/diagnostic_aggregator/generic_analyzer_base.hpp, GenericAnalyzerBase::init:
    the analyzer's path is that path, '/', its ``path``. src/generic_analyzer.cpp,
    GenericAnalyzer::init: ``find_and_remove_prefix`` is both ``startswith`` (as given)
    and the chaff, the chaff converted with getOutputName ("Fixes #17");
    GenericAnalyzer::match compares the raw status name. src/status_item.cpp,
    StatusItem::toStatusMsg: the item's name is the path, '/', getOutputName(name);
    GenericAnalyzer::report then removes each chaff with removeLeadingNameChaff.
    """
    parameters = yaml.safe_load(shipped_config('diagnostic_aggregator.yaml').read_text())[
        'analyzers']['ros__parameters']
    base = '/' + parameters['path']
    group = parameters['air_motors']
    group_path = base + '/' + group['path']
    names = []
    for analyzer in group['analyzers'].values():
        if not _matches(analyzer, status):
            continue
        name = group_path + '/' + analyzer['path'] + '/' + _output_name(status)
        for chaff in [*analyzer.get('find_and_remove_prefix', []),
                      *analyzer.get('remove_prefix', [])]:
            name = _remove_leading_name_chaff(name, _output_name(chaff))
        names.append(name)
    return names


def test_the_upstream_rule_strips_the_node_name_of_a_status_as_its_source_says() -> None:
    # The example of removeLeadingNameChaff's own documentation.
    assert _remove_leading_name_chaff('/Hokuyo/Tilt HK/tilt_node: Connection',
                                      'tilt_node') == '/Hokuyo/Tilt HK/Connection'
    # A prefix compared with the name before getOutputName would miss: the slashes matter.
    name = '/A/B/' + _output_name('/left/air_motor: x')
    assert _remove_leading_name_chaff(name, '/left/air_motor:') == '/A/B/left air_motor: x'
    assert _remove_leading_name_chaff(name, _output_name('/left/air_motor:')) == '/A/B/x'


@pytest.mark.parametrize('namespace, group', [('/left', 'Left motor'),
                                              ('/right', 'Right motor')])
def test_each_motors_status_is_aggregated_under_its_motor_as_the_docs_say(
        namespace: str, group: str) -> None:
    # The name motor_node publishes (its status name of its fully qualified name).
    status = motor_status_name(fully_qualified_name(namespace, MOTOR_NODE))
    aggregated = f'/Aggregation/Air motors/{group}/{MOTOR_DIAGNOSTIC_TASK}'
    assert _aggregated_names(status) == [aggregated]


def test_the_docs_and_the_file_give_the_aggregated_name_of_the_rule() -> None:
    left, = _aggregated_names(motor_status_name(fully_qualified_name('/left', MOTOR_NODE)))
    docs = (Path(__file__).resolve().parents[1] / 'docs' / 'launch.md').read_text()
    assert f'\n    {left}\n' in docs
    assert f'"{left}"' in shipped_config('diagnostic_aggregator.yaml').read_text()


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
        assert _aggregated_names(name) == [
            f'/Aggregation/Air motors/{namespace[1:].capitalize()} motor/'
            f'{MOTOR_DIAGNOSTIC_TASK}']
    # A motor without a namespace is in neither group (the file says how to add one).
    assert not any(_matches(a, motor_status_name('/air_motor')) for a in analyzers.values())
