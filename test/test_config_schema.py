"""The one configuration pattern: every table refuses an unknown name with a hint, and
checks its values with the same rules."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable

import pytest
import yaml

from airmotor_sim.config_schema import (
    ConfigTable,
    ParameterError,
    ParamSpec,
    load_yaml,
    merge_params_files,
    parse_value,
    read_params_file,
    specs_table,
)
from airmotor_sim.control.pid import PIDGains
from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.physics.params import MotorParams

TABLES = [(MotorParams, 'inertia'), (NodeConfig, 'publish_rate'),
          (ControllerConfig, 'feedback_timeout'), (PIDGains, 'output_limit')]


@pytest.mark.parametrize('table, name', TABLES)
def test_every_table_refuses_a_misspelt_name_with_the_close_one(
        table: type[ConfigTable], name: str) -> None:
    misspelt = name[:-1]
    with pytest.raises(ParameterError) as info:
        table.from_mapping({misspelt: 1.0})
    assert str(info.value) == (f"parameter '{misspelt}' = 1.0: is not a known parameter "
                               f"(did you mean '{name}'?)")


@pytest.mark.parametrize('table, name', TABLES)
def test_every_table_checks_values_with_its_specs(table: type[ConfigTable], name: str) -> None:
    with pytest.raises(ParameterError, match=f"parameter '{name}' = -1.0: must be"):
        table.from_mapping({name: -1.0})
    assert table.from_mapping({}) == table().validated()
    assert set(table().as_dict()) == set(table.SPECS)


@pytest.mark.parametrize('table, name', TABLES)
def test_replace_validates_and_refuses_unknown_names(table: type[ConfigTable], name: str) -> None:
    base = table().validated()
    with pytest.raises(ParameterError, match='is not a known parameter'):
        base.replace(no_such_name=1)
    with pytest.raises(ParameterError, match=f"'{name}'"):
        base.replace(**{name: float('nan')})


def test_names_of_another_table_pass_only_when_allowed() -> None:
    values = {'vanes': 4, 'physics_rate': 500.0}
    assert MotorParams.from_mapping(values, allowed_extra=NodeConfig.SPECS).vanes == 4
    assert NodeConfig.from_mapping(values, allowed_extra=MotorParams.SPECS).physics_rate == 500
    with pytest.raises(ParameterError, match="'physics_rate'"):
        MotorParams.from_mapping(values)


def test_a_table_cannot_specify_a_name_twice() -> None:
    spec = ParamSpec('x', float, 'm', 'a length')
    with pytest.raises(ValueError, match="'x' is specified twice"):
        specs_table(spec, spec)


def test_the_controller_gains_are_the_pid_defaults_and_validated_once() -> None:
    config = ControllerConfig().validated()
    gains = config.gains()
    assert (gains.kp, gains.ki, gains.kd, gains.output_limit) == (
        config.kp, config.ki, config.kd, config.output_limit)
    assert gains.sample_time == pytest.approx(1.0 / config.control_rate)
    assert gains == PIDGains().validated()


@pytest.mark.parametrize('table', [MotorParams, NodeConfig, ControllerConfig])
def test_every_numeric_ros_parameter_has_a_finite_range_holding_its_default(
        table: type[ConfigTable]) -> None:
    # The ROS descriptors publish these bounds: a GUI slider cannot span infinity.
    defaults = table().as_dict()
    for name, spec in table.SPECS.items():
        if spec.kind in (int, float):
            assert spec.low is not None and spec.high is not None, name
            assert math.isfinite(spec.low) and math.isfinite(spec.high), name
            assert spec.check(defaults[name]) == defaults[name], name
        assert defaults[name] is not None, name          # every parameter has a value


#: Plain scalars and what rcl_yaml_param_parser makes of them (ros2/rcl, Jazzy,
#: rcl_yaml_param_parser/src/parse.c, get_value): bool spellings, then strtoll(.., 0),
#: then strtod without ERANGE, then YAML's .nan/.inf, else a string.
ROS_SPELLINGS = [
    ('1e-9', 1e-9), ('1E-9', 1e-9), ('1.0e-9', 1e-9), ('2e+3', 2000.0), ('2e-8', 2e-8),
    ('.5', 0.5), ('+1.5', 1.5), ('3.', 3.0), ('-3', -3), ('0', 0), ('-0', 0),
    ('010', 8), ('08', 8.0), ('0x10', 16), ('-0x10', -16), ('0x1p-3', 0.125),
    ('9223372036854775807', 2 ** 63 - 1), ('9223372036854775808', 9.223372036854776e18),
    ('1e400', '1e400'), ('-1e400', '-1e400'), ('1e-400', '1e-400'), ('1e-310', '1e-310'),
    ('0e0', 0.0), ('inf', math.inf), ('-Infinity', -math.inf), ('.inf', math.inf),
    ('-.inf', -math.inf), ('+.INF', math.inf), ('.nan', math.nan), ('nan', math.nan),
    ('NaN', math.nan), ('-.nan', '-.nan'), ('1_000', '1_000'), ('0b11', '0b11'),
    ('1e', '1e'), ('0x', '0x'), ('1:30', '1:30'), ('2026-12-21', '2026-12-21'),
    ('null', 'null'), ('~', '~'), ('y', True), ('Yes', True), ('ON', True), ('n', False),
    ('Off', False), ('FALSE', False), ('tRue', 'tRue'), ('conservative', 'conservative'),
    ("'1e-9'", '1e-9'), ('"5"', '5'), ('!!str 2e-8', '2e-8'), ('!!float 1', 1),
]


def _same(a: Any, b: Any) -> bool:
    """Equal in value and type (NaN equal to NaN)."""
    if type(a) is not type(b):
        return False
    return (math.isnan(a) and math.isnan(b)) if isinstance(a, float) and a != a else a == b


@pytest.mark.parametrize('text, expected', ROS_SPELLINGS)
def test_yaml_scalars_are_typed_as_rcl_types_them(text: str, expected: Any) -> None:
    assert _same(load_yaml(f'value: {text}\n')['value'], expected)
    assert _same(parse_value(text), expected)


def test_yaml_sequences_keys_and_empty_values() -> None:
    assert load_yaml('a: [1e-9, .5]\n1: x\nb:\n') == {'a': [1e-9, 0.5], '1': 'x', 'b': None}
    with pytest.raises(yaml.YAMLError, match='alias'):
        load_yaml('a: &x 1\nb: *x\n')
    assert load_yaml('') is None


def _rcl_values(paths: list[Path], node_name: str, names: Iterable[str],
                domain_id: int) -> dict[str, Any]:
    """The parameters ``names`` that rcl gives the node ``node_name`` from
    ``--params-file`` of each of ``paths`` (rclpy's overrides come from
    rcl_yaml_param_parser, in C)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    context = Context()
    rclpy.init(args=['--ros-args', *(a for p in paths for a in ('--params-file', str(p)))],
               context=context, domain_id=domain_id)
    try:
        node = Node(node_name, context=context,
                    automatically_declare_parameters_from_overrides=True)
        values = {name: node.get_parameter(name).value for name in names}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    return values


def test_rcl_reads_every_spelling_as_the_loader(ros_domain_id: int, tmp_path: Path) -> None:
    """rcl itself parses a params file with every spelling and gives the values the
    loader gives."""
    names = {f'p{i}': text for i, (text, _) in enumerate(ROS_SPELLINGS)}
    path = tmp_path / 'spellings.yaml'
    path.write_text('/**:\n  ros__parameters:\n'
                    + ''.join(f'    {name}: {text}\n' for name, text in names.items()))
    ros = _rcl_values([path], 'spellings', names, ros_domain_id)
    ours = read_params_file(path, 'spellings')
    wrong = [(names[n], ros[n], ours[n]) for n in names if not _same(ros[n], ours[n])]
    assert not wrong, wrong


#: Parameters of motor_node given in the spellings above, each valid for its parameter.
NODE_SPELLINGS = {
    'internal_leakage': '1e-9', 'external_leakage': '1E-9', 'sonic_conductance_a': '2e-8',
    'sonic_conductance_b': '1.0e-8', 'physics_rate': '2e+3', 'coulomb_ratio': '.5',
    'initial_angle': '-3', 'initial_velocity': '+1.5', 'command_timeout': '3.',
    'viscous_friction': '08', 'fourier_harmonics': '010', 'noise_seed': '0x10',
    'vane_friction': '0x1p-3', 'batch_ticks': 'n', 'publish_clock': 'On',
    'joint_name': "'1e-9'", 'vane_transition': '"conservative"',
}
#: Spellings motor_node refuses for ``internal_leakage`` (a double) and
#: ``fourier_harmonics`` (an integer): its error line shows the value as ROS typed it.
NODE_REFUSALS = [('internal_leakage', '1e400'), ('internal_leakage', '1e-310'),
                 ('internal_leakage', 'nan'), ('internal_leakage', '-.inf'),
                 ('internal_leakage', 'null'), ('fourier_harmonics', '9223372036854775808'),
                 ('fourier_harmonics', '0b11')]


def test_motor_node_reports_the_values_the_loader_reads(ros_context, executor,
                                                        tmp_path: Path) -> None:
    from rclpy.node import Node
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    from airmotor_sim.harness.processes import NodeProcess
    from airmotor_sim.harness.dds_loop import spin_until
    from airmotor_sim.ros.motor_node import ALL_SPECS

    path = tmp_path / 'motor.yaml'
    path.write_text('/**:\n  ros__parameters:\n'
                    + ''.join(f'    {name}: {text}\n' for name, text in NODE_SPELLINGS.items()))
    refusals = []
    for index, (name, text) in enumerate(NODE_REFUSALS):
        refused = tmp_path / f'refused_{index}.yaml'
        refused.write_text(f'/**:\n  ros__parameters:\n    {name}: {text}\n')
        refusals.append(NodeProcess('motor_node', ['--params-file', str(refused)]))
    process = NodeProcess('motor_node', ['--params-file', str(path)])
    try:
        node = Node('client', context=ros_context)
        executor.add_node(node)
        client = AsyncParameterClient(node, '/air_motor')
        assert client.wait_for_services(timeout_sec=30.0)
        future = client.get_parameters(list(NODE_SPELLINGS))
        spin_until(executor, future.done, 20.0, 'get_parameters')
        reported = [parameter_value_to_python(v) for v in future.result().values]
    finally:
        code, output = process.stop()
    assert code == 0, output
    read = read_params_file(path)
    expected = [ALL_SPECS[name].check(read[name]) for name in NODE_SPELLINGS]
    assert [(v, type(v)) for v in reported] == [(v, type(v)) for v in expected]
    wrong = []
    for refused, (name, text) in zip(refusals, NODE_REFUSALS):
        refused.process.wait(timeout=60.0)
        code, output = refused.stop()
        with pytest.raises(ParameterError) as info:
            ALL_SPECS[name].check(parse_value(text))
        if code != 2 or str(info.value) not in output:
            wrong.append(f'{text!r}: exit code {code}, said {output!r}, not {info.value}')
    assert not wrong, '\n'.join(wrong)


#: Params files whose sections overlap: a later file overrides a section of an earlier
#: one per parameter; sections apply in the order they first appeared (rclpy).
MERGED_FILES = [
    '/**:\n  ros__parameters:\n    inertia: 0.001\n    vanes: 5\n    stiction_torque: 0.4\n'
    'air_motor:\n  ros__parameters:\n    vanes: 16\n'
    'other_node:\n  ros__parameters:\n    vanes: 3\n',
    '/**:\n  ros__parameters:\n    inertia: 0.002\n    vanes: 6\n'
    '/*:\n  ros__parameters:\n    stiction_torque: 0.3\n',
]


def test_params_files_merge_as_ros_merges_them(ros_domain_id: int, tmp_path: Path) -> None:
    paths = []
    for index, text in enumerate(MERGED_FILES):
        paths.append(tmp_path / f'{index}.yaml')
        paths[-1].write_text(text)
    merged = merge_params_files(paths)
    assert merged == {'inertia': 0.002, 'vanes': 16, 'stiction_torque': 0.3}
    assert _rcl_values(paths, 'air_motor', merged, ros_domain_id) == merged
    flat = tmp_path / 'flat.yaml'
    flat.write_text('vanes: 4\n')
    assert merge_params_files([*paths, flat])['vanes'] == 4
