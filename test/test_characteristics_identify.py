"""Calibration from a recording, without ROS: the inputs of a run through motor_node's
command stage, the replay, the ripple-free comparison, the fit on a synthetic recording
and what it cannot identify; ``calibrate --recording``'s errors, and the storage
variants of ``ros2 bag record`` it reads."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from airmotor_sim.characteristics.identify import (
    RecordingError,
    identify,
    recording_from_run,
    replay,
    window_means,
)
from airmotor_sim.cli import load_params, main
from airmotor_sim.config_schema import shipped_config
from airmotor_sim.harness.excitation import EXCITATION, Step
from airmotor_sim.offline.simulate import SolverConfig, simulate, summarize
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.recording.runs import Run, Series, load_run

BASE = load_params(str(shipped_config('motor.yaml')), [])
TRUE = BASE.replace(viscous_friction=0.117, inertia=0.0012278, port_width_a=0.0021)
RATE = 100.0      # Hz of the synthetic joint_states and pressures
TS = get_typestore(Stores.ROS2_JAZZY)


def _inputs(steps: list[Step], start: float = 0.2) -> dict[str, Series]:
    """Valve and load commands every 50 ms through ``steps``, valve B 0.3 ms after A."""
    series = {}
    for name, offset in (('valve_a', 0.0), ('valve_b', 3e-4), ('load_torque', 5e-4)):
        t, v, begin = [], [], start
        for step in steps:
            times = np.arange(begin, begin + step.duration - 1e-9, 0.05)
            t += list(times + offset)
            v += [getattr(step, name)] * len(times)
            begin += step.duration
        series[name] = Series(np.array(t), np.array(v))
    return series


def _synthetic_run(params, steps: list[Step], delay: float, speed_noise: float,
                   pressure_noise: float, seed: int = 1) -> Run:
    """A recording of ``params`` (replayed with motor_node's RK4) sampled at RATE, the
    outputs ``delay`` s late and with Gaussian noise."""
    inputs = _inputs(steps)
    end = 0.2 + sum(s.duration for s in steps) + 0.3
    t = np.arange(0.0, end, 1.0 / RATE)
    skeleton = Run('synthetic', 0.0, end, {**inputs, 'speed': Series(t, np.zeros_like(t))})
    truth = replay(params, recording_from_run(skeleton, params, 0.5), SolverConfig('rk4'))
    rng = np.random.default_rng(seed)
    outputs = {name: Series(t, np.interp(t - delay, truth.t, truth.outputs[name])
                            + rng.normal(0.0, noise, len(t)))
               for name, noise in (('speed', speed_noise), ('p_a', pressure_noise),
                                   ('p_b', pressure_noise))}
    return Run('synthetic', 0.0, end, {**inputs, **outputs})


def test_means_over_whole_periods_remove_a_ripple_and_keep_a_line() -> None:
    t = np.linspace(0.0, 1.0, 2001)
    centres, half = np.array([0.3, 0.5, 0.7]), np.full(3, 0.05)   # 0.1 s: 5 periods
    ripple = np.sin(2 * math.pi * 50 * t)
    assert window_means(t, ripple, centres, half) == pytest.approx(0.0, abs=1e-4)
    assert window_means(t, 2 * t + 1, centres, half) == pytest.approx(2 * centres + 1)
    # Beyond the samples the values are held.
    assert window_means(t, 2 * t + 1, np.array([1.2]), np.array([0.1])) == pytest.approx(3.0)


def test_the_replay_of_constant_inputs_is_the_offline_simulation() -> None:
    command = ValveCommand(0.002, -0.002, -0.5)
    run = Run('constant', 0.0, 1.0, {
        'valve_a': Series(np.array([0.0]), np.array([command.valve_a])),
        'valve_b': Series(np.array([0.0]), np.array([command.valve_b])),
        'load_torque': Series(np.array([0.0]), np.array([command.load_torque])),
        'speed': Series(np.linspace(0.0, 1.0, 101), np.zeros(101))})
    replayed = replay(TRUE, recording_from_run(run, TRUE, 0.0))
    simulated = simulate(TRUE, command, 1.0)
    for name, column in (('speed', 'omega'), ('p_a', 'p_a'), ('p_b', 'p_b')):
        assert replayed.outputs[name] == pytest.approx(simulated[column], rel=1e-9, abs=1e-6)


def test_recorded_commands_are_clamped_and_the_watchdog_closes_the_valves() -> None:
    run = Run('commands', 0.0, 3.0, {
        'valve_a': Series(np.array([0.1, 0.2, 2.0]), np.array([0.002, 0.009, 0.001])),
        'valve_b': Series(np.array([0.1]), np.array([-0.002])),
        'speed': Series(np.linspace(0.0, 3.0, 31), np.zeros(31))})
    recording = recording_from_run(run, BASE, 0.5)
    changes = [(round(t, 6), c.valve_a, c.valve_b) for t, c in recording.changes]
    assert changes == [(0.0, 0.0, 0.0), (0.1, 0.002, 0.0), (0.1, 0.002, -0.002),
                       (0.2, 0.005, -0.002),      # clamped to max_spool_displacement
                       (0.7, 0.0, 0.0),           # no command for command_timeout
                       (2.0, 0.001, 0.0)]
    assert recording.recorded == ('valve_a/command', 'valve_b/command')
    assert recording.pressure_a is None and set(recording.outputs) == {'speed'}


@pytest.mark.parametrize('missing, named', [
    ('speed', 'joint_states (sensor_msgs/msg/JointState)'),
    ('valves', 'valve_a/command (std_msgs/msg/Float64) or valve_b/command'),
])
def test_a_run_without_speed_or_valve_commands_is_refused_naming_the_topic(
        missing: str, named: str) -> None:
    series = {'valve_a': Series(np.array([0.0]), np.array([0.001])),
              'speed': Series(np.linspace(0.0, 1.0, 50), np.zeros(50))}
    del series['speed' if missing == 'speed' else 'valve_a']
    with pytest.raises(RecordingError, match=named.replace('(', r'\(').replace(')', r'\)')):
        recording_from_run(Run('bag x', 0.0, 1.0, series), BASE, 0.5)


def test_a_motor_is_identified_from_a_noisy_delayed_recording() -> None:
    recording = recording_from_run(
        _synthetic_run(TRUE, [replace(s, duration=0.5) for s in EXCITATION], delay=0.004,
                       speed_noise=0.05, pressure_noise=500.0), BASE, 0.5)
    result = identify(recording, BASE)
    assert result.delay == pytest.approx(0.004, abs=0.002)
    estimates = {e.name: e for e in result.estimates}
    assert estimates['viscous_friction'].identified
    assert estimates['port_width_a'].value == pytest.approx(0.0021, rel=0.05)
    assert result.rms_fitted['speed'] < 0.2 * result.rms_base['speed']
    for e in result.estimates:
        assert e.identified == (e.relative_error <= 0.2)
        assert getattr(result.params, e.name) == e.value
    for point in ((0.003, -0.003, 0.0), (0.0015, -0.0015, -0.5), (-0.002, 0.002, 0.0)):
        want = summarize(simulate(TRUE, ValveCommand(*point), 2.0))
        got = summarize(simulate(result.params, ValveCommand(*point), 2.0))
        for figure in ('mean_speed', 'mean_p_a', 'mean_p_b'):
            assert got[figure] == pytest.approx(want[figure], rel=0.03), (point, figure)


@pytest.mark.parametrize('base_file, valves', [
    ('motor.yaml', 'port_width'), ('motor_realistic.yaml', 'sonic_conductance')])
def test_a_recording_of_a_motor_at_rest_identifies_nothing(base_file: str,
                                                          valves: str) -> None:
    base = load_params(str(shipped_config(base_file)), [])
    recording = recording_from_run(
        _synthetic_run(base, [Step(0.0, 0.0, 0.0, 1.0)], 0.0, 0.01, 100.0), base, 0.5)
    result = identify(recording, base)
    assert {f'{valves}_a', f'{valves}_b'} <= {e.name for e in result.estimates}
    assert not any(e.identified for e in result.estimates)
    assert result.params == base
    assert all(e.value == e.base and math.isnan(e.std_error) for e in result.estimates)


#: The topics of a bag written by :func:`_write_bag`, for each series it may hold.
_BAG_TOPICS = {'valve_a': ('/valve_a/command', 'std_msgs/msg/Float64'),
               'valve_b': ('/valve_b/command', 'std_msgs/msg/Float64'),
               'speed': ('/joint_states', 'sensor_msgs/msg/JointState'),
               'p_a': ('/chamber_a/pressure', 'sensor_msgs/msg/FluidPressure')}


def _message(name: str, value: float):
    stamp = TS.types['builtin_interfaces/msg/Time'](sec=0, nanosec=0)
    header = TS.types['std_msgs/msg/Header'](stamp=stamp, frame_id='')
    msgtype = _BAG_TOPICS[name][1]
    if name == 'speed':
        return TS.types[msgtype](header=header, name=['rotor_joint'], position=np.zeros(1),
                                 velocity=np.array([value]), effort=np.zeros(1))
    if name == 'p_a':
        return TS.types[msgtype](header=header, fluid_pressure=float(value), variance=0.0)
    return TS.types[msgtype](data=float(value))


def _write_bag(path: Path, series: dict[str, Series], storage: StoragePlugin,
               compression=None) -> Path:
    """Write the series of ``_BAG_TOPICS`` in ``series`` as ``ros2 bag record`` would."""
    writer = Writer(path, version=8, storage_plugin=storage)
    if compression is not None:
        writer.set_compression(compression, CompressionFormat.ZSTD)
    with writer:
        names = [name for name in _BAG_TOPICS if name in series]
        connections = {name: writer.add_connection(*_BAG_TOPICS[name], typestore=TS)
                       for name in names}
        messages = sorted((t, name, v) for name in names
                          for t, v in zip(series[name].t, series[name].values))
        for t, name, value in messages:
            writer.write(connections[name], 10**18 + round(t * 1e9),
                         TS.serialize_cdr(_message(name, value), _BAG_TOPICS[name][1]))
    return path


def _write_split_bag(path: Path, series: dict[str, Series], at: float) -> Path:
    """Write ``series`` as a sqlite3 bag split into two files at ``at`` s, as
    ``ros2 bag record --max-bag-duration`` splits one."""
    parts = [_write_bag(path.with_name(f'part{i}'), {
        name: Series(s.t[keep(s.t)], s.values[keep(s.t)]) for name, s in series.items()},
        StoragePlugin.SQLITE3) for i, keep in enumerate((lambda t: t < at, lambda t: t >= at))]
    infos = [yaml.safe_load((part / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
             for part in parts]
    path.mkdir()
    names = [f'{path.name}_{i}.db3' for i in range(2)]
    for part, name in zip(parts, names):
        (part / f'{part.name}.db3').rename(path / name)
    info = infos[0]
    info['relative_file_paths'] = names
    info['files'] = [{**entry, 'path': name} for entry, name in
                     zip(infos[0]['files'] + infos[1]['files'], names)]
    info['message_count'] += infos[1]['message_count']
    for topic, other in zip(info['topics_with_message_count'],
                            infos[1]['topics_with_message_count']):
        topic['message_count'] += other['message_count']
    last = infos[1]['starting_time']['nanoseconds_since_epoch'] + \
        infos[1]['duration']['nanoseconds']
    info['duration']['nanoseconds'] = last - info['starting_time']['nanoseconds_since_epoch']
    (path / 'metadata.yaml').write_text(yaml.safe_dump(
        {'rosbag2_bagfile_information': info}, sort_keys=False))
    return path


def test_a_split_bag_gives_the_recording_of_the_whole(tmp_path: Path) -> None:
    run = _synthetic_run(TRUE, [Step(0.002, -0.002, 0.0, 0.5)], 0.0, 0.0, 0.0)
    bag = _write_split_bag(tmp_path / 'bag', run.series, 0.4)
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.db3', 'bag_1.db3', 'metadata.yaml']
    recording = recording_from_run(load_run(bag), BASE, 0.5)
    expected = recording_from_run(run, BASE, 0.5)
    assert recording.speed.values == pytest.approx(expected.speed.values)
    assert [c for _, c in recording.changes] == [c for _, c in expected.changes]


@pytest.mark.parametrize('storage, compression', [
    (StoragePlugin.MCAP, None), (StoragePlugin.SQLITE3, None),
    (StoragePlugin.SQLITE3, CompressionMode.FILE),
    (StoragePlugin.MCAP, CompressionMode.MESSAGE)],
    ids=['mcap', 'sqlite3', 'sqlite3 file-compressed', 'mcap message-compressed'])
def test_the_storage_variants_of_ros2_bag_record_give_the_same_recording(
        tmp_path: Path, storage, compression) -> None:
    run = _synthetic_run(TRUE, [Step(0.002, -0.002, 0.0, 0.5)], 0.0, 0.0, 0.0)
    recording = recording_from_run(load_run(_write_bag(tmp_path / 'bag', run.series,
                                                       storage, compression)), BASE, 0.5)
    expected = recording_from_run(run, BASE, 0.5)
    assert recording.speed.values == pytest.approx(expected.speed.values)
    assert recording.pressure_a.values == pytest.approx(expected.pressure_a.values)
    assert recording.pressure_b is None
    assert [c for _, c in recording.changes] == [c for _, c in expected.changes]


@pytest.mark.parametrize('case, message', [
    ('missing', "parameter '--recording' = '{bag}': is not a bag directory"),
    ('no joint_states', 'has no rotor speed: no joint_states (sensor_msgs/msg/JointState)'),
    ('no valve commands', 'has no valve command: no valve_a/command'),
])
def test_calibrate_from_a_recording_without_what_it_needs_is_one_line_and_exit_2(
        tmp_path: Path, capsys, case: str, message: str) -> None:
    bag = tmp_path / 'bag'
    series = _synthetic_run(TRUE, [Step(0.002, -0.002, 0.0, 0.3)], 0.0, 0.0, 0.0).series
    dropped = {'missing': (), 'no joint_states': ('speed',),
               'no valve commands': ('valve_a', 'valve_b')}[case]
    if case != 'missing':
        _write_bag(bag, {n: s for n, s in series.items() if n not in dropped},
                   StoragePlugin.MCAP)
    assert main(['calibrate', '--recording', str(bag), '--output',
                 str(tmp_path / 'motor.yaml')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and message.format(bag=bag) in err, err
    assert not (tmp_path / 'motor.yaml').exists()


def test_calibrate_takes_a_datasheet_or_a_recording_not_both(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(['calibrate', str(shipped_config('example_datasheet.yaml')), '--recording',
              str(tmp_path), '--output', str(tmp_path / 'motor.yaml')])
    assert exit_.value.code == 2
    assert 'not allowed with argument' in capsys.readouterr().err
