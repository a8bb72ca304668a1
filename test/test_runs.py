"""Loading, summarising and plotting runs: a bag written here with known contents, a CSV
from ``simulate``; the ``plot`` and ``summary`` sub-commands."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from recording_helpers import talker_messages, write_bag
from rosbags.typesys import Stores, get_typestore

from airmotor_sim.cli import main
from airmotor_sim.offline.simulate import (
    SolverConfig,
    simulate,
    summarize,
    write_csv,
    write_npz,
)
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams
from airmotor_sim.recording.bag import BagWriter
from airmotor_sim.recording.runs import (
    air_consumption,
    format_run_summary,
    load_run,
    overview_figure,
    speed_statistics,
)

TS = get_typestore(Stores.ROS2_JAZZY)
T0 = 1_700_000_000 * 10**9   # bag start, ns since the epoch
NS = '/m1'


def _cdr(msgtype: str, **fields) -> bytes:
    return bytes(TS.serialize_cdr(TS.types[msgtype](**fields), msgtype))


def _header(t: float):
    stamp = TS.types['builtin_interfaces/msg/Time'](sec=int(t), nanosec=0)
    return TS.types['std_msgs/msg/Header'](stamp=stamp, frame_id='')


def _setpoint(t: float) -> float:
    return 0.0 if t < 1.0 else 40.0


def _speed(k: int, t: float) -> float:
    """Setpoint plus an alternating +-0.2 rad/s ripple."""
    return _setpoint(t) + (0.2 if k % 2 else -0.2)


@pytest.fixture(scope='module')
def bag_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s run in namespace /m1: joint_states and pressures at 100 Hz, valve commands
    at 200 Hz, setpoint 0 then 40 rad/s at t = 1 s, /diagnostics at 1 Hz with the
    cumulative supply mass growing by 1 g/s, and a topic the loader does not use."""
    path = tmp_path_factory.mktemp('runs') / 'bag'
    float64, array = 'std_msgs/msg/Float64', np.array
    with BagWriter(path) as bag:
        for topic, msgtype in [('/m1/joint_states', 'sensor_msgs/msg/JointState'),
                               ('/m1/chamber_a/pressure', 'sensor_msgs/msg/FluidPressure'),
                               ('/m1/chamber_b/pressure', 'sensor_msgs/msg/FluidPressure'),
                               ('/m1/valve_a/command', float64), ('/m1/valve_b/command', float64),
                               ('/m1/speed_setpoint', float64), ('/other', float64),
                               ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')]:
            bag.add_topic(topic, msgtype)
        for k in range(200):
            t = k / 100
            stamp = T0 + k * 10_000_000
            bag.write('/m1/joint_states', stamp, _cdr(
                'sensor_msgs/msg/JointState', header=_header(t), name=['rotor_joint'],
                position=array([0.1 * k]), velocity=array([_speed(k, t)]),
                effort=array([1.0])))
            for topic, pressure in (('/m1/chamber_a/pressure', 5e5),
                                    ('/m1/chamber_b/pressure', 1.2e5)):
                bag.write(topic, stamp + 1000, _cdr('sensor_msgs/msg/FluidPressure',
                                                    header=_header(t),
                                                    fluid_pressure=pressure, variance=0.0))
        for k in range(400):
            stamp, t = T0 + k * 5_000_000, k / 200
            u = 0.001 * _setpoint(t) / 40
            bag.write('/m1/valve_a/command', stamp + 2000, _cdr(float64, data=u))
            bag.write('/m1/valve_b/command', stamp + 2000, _cdr(float64, data=-u))
        for t in (0.0, 0.999):   # the step just before the speed sample at 1 s shows it
            bag.write('/m1/speed_setpoint', T0 + int(round(t * 1e9)),
                      _cdr(float64, data=_setpoint(t + 0.001)))
        bag.write('/other', T0 + 500_000_000, _cdr(float64, data=1.0))
        kv = TS.types['diagnostic_msgs/msg/KeyValue']
        status = TS.types['diagnostic_msgs/msg/DiagnosticStatus']
        for t in (0.5, 1.5):
            bag.write('/diagnostics', T0 + int(t * 1e9), _cdr(
                'diagnostic_msgs/msg/DiagnosticArray', header=_header(t), status=[
                    status(level=0, name='other node', message='', hardware_id='',
                           values=[kv(key='air supplied [kg]', value='bad')]),
                    status(level=0, name='/air_motor: simulated air motor', message='ok',
                           hardware_id='', values=[
                               kv(key='air supplied [kg]', value=repr(1e-3 * t)),
                               kv(key='vanes', value='8')])]))
    return path


def test_bag_loads_into_series_on_the_receive_time_axis(bag_dir: Path) -> None:
    run = load_run(bag_dir)
    assert run.start == 0.0 and run.end == pytest.approx(1.995, abs=1e-5)
    speed = run.series['speed']
    assert len(speed.t) == 200 and speed.t[1] == pytest.approx(0.01)
    assert speed.values[150] == pytest.approx(39.8) and speed.values[151] == pytest.approx(40.2)
    assert run.series['position'].values[10] == pytest.approx(1.0)
    assert np.all(run.series['p_a'].values == 5e5) and np.all(run.series['p_b'].values == 1.2e5)
    assert len(run.series['valve_a'].t) == 400
    assert run.series['valve_b'].values[-1] == pytest.approx(-0.001)
    assert list(run.series['setpoint'].values) == [0.0, 40.0]
    assert list(run.series['air_supplied'].values) == pytest.approx([0.5e-3, 1.5e-3])
    stats = {s.topic: s for s in run.topic_stats()}
    assert stats['/m1/joint_states'].count == 200
    assert stats['/m1/joint_states'].rate == pytest.approx(100.0)
    assert stats['/m1/valve_a/command'].rate == pytest.approx(200.0)
    assert stats['/other'].count == 1 and math.isnan(stats['/other'].rate)
    assert stats['/diagnostics'].msgtype == 'diagnostic_msgs/msg/DiagnosticArray'


def test_speed_statistics_over_second_halves(bag_dir: Path) -> None:
    overall, segments = speed_statistics(load_run(bag_dir))
    assert overall.start == pytest.approx(0.995) and overall.end == pytest.approx(1.99)
    assert overall.minimum == pytest.approx(39.8) and overall.maximum == pytest.approx(40.2)
    assert overall.mean == pytest.approx(40.0, abs=0.01)
    assert overall.std == pytest.approx(0.2, abs=0.005)
    assert [s.setpoint for s in segments] == [0.0, 40.0]
    first, second = segments
    assert first.start == 0.0 and first.end == pytest.approx(0.999, abs=1e-5)
    assert first.mean == pytest.approx(0.0, abs=0.01) and first.maximum == pytest.approx(0.2)
    assert second.start == pytest.approx(0.999, abs=1e-5)
    assert second.mean == pytest.approx(40.0, abs=0.01)


def test_air_consumption_from_diagnostics(bag_dir: Path) -> None:
    air = air_consumption(load_run(bag_dir))
    assert air.mass == pytest.approx(1e-3) and air.rate == pytest.approx(1e-3)
    assert (air.start, air.end) == pytest.approx((0.5, 1.5))
    assert "'/air_motor: simulated air motor'" in air.source


def test_window_cuts_every_series_and_topic(bag_dir: Path) -> None:
    run = load_run(bag_dir).window(1.0, 5.0)
    assert (run.start, run.end) == pytest.approx((1.0, 1.995), abs=1e-5)
    stats = {s.topic: s.count for s in run.topic_stats()}
    assert stats['/m1/joint_states'] == 100 and stats['/other'] == 0
    assert run.series['speed'].t[0] == pytest.approx(1.0)
    assert air_consumption(run) is None       # one diagnostics report left
    with pytest.raises(ValueError, match='must be before'):
        load_run(bag_dir).window(1.0, 1.0)
    with pytest.raises(ValueError, match='outside the run'):
        load_run(bag_dir).window(3.0, 4.0)


def test_summary_command_prints_the_figures(bag_dir: Path, capsys) -> None:
    assert main(['summary', str(bag_dir)]) == 0
    out = capsys.readouterr().out
    assert out == format_run_summary(load_run(bag_dir)) + '\n'
    lines = out.splitlines()
    joint = next(line for line in lines if line.startswith('/m1/joint_states'))
    assert joint.split()[1:] == ['sensor_msgs/msg/JointState', '200', '100.0']
    assert next(line for line in lines if line.startswith('/other')).split()[-1] == '-'
    assert 'speed over the second half of the run (0.995 s .. 1.990 s): mean 40.0' in out
    row = lines[lines.index(next(line for line in lines if 'per setpoint step' in line)) + 3]
    assert [float(x) for x in row.split()[:3]] == pytest.approx([0.999, 1.99, 40.0], abs=1e-4)
    assert ('air consumption: 1.0000 g over 0.500 s .. 1.500 s, mean 1.0000 g/s '
            "(from /diagnostics '/air_motor: simulated air motor'") in out


def _labels(fig) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes] + [fig.axes[-1].get_xlabel()]


def test_plot_of_a_bag_has_every_quantity_with_units(bag_dir: Path, tmp_path: Path) -> None:
    fig = overview_figure(load_run(bag_dir))
    assert _labels(fig) == ['speed [rad/s]', 'pressure [kPa, absolute]',
                            'spool displacement [mm]', 'time [s]']
    lines = [[line.get_label() for line in ax.get_lines()] for ax in fig.axes]
    assert lines == [['speed', 'setpoint'], ['chamber A', 'chamber B'],
                     ['valve A command', 'valve B command']]
    setpoint = fig.axes[0].get_lines()[1]      # a step line held to the end of the run
    assert list(setpoint.get_xdata()[-2:]) == pytest.approx([0.999, 1.995], abs=1e-5)
    assert list(setpoint.get_ydata()) == [0.0, 40.0, 40.0]
    assert fig.axes[1].get_lines()[0].get_ydata()[0] == pytest.approx(500.0)   # kPa
    assert fig.axes[2].get_lines()[0].get_ydata()[-1] == pytest.approx(1.0)    # mm
    proc = subprocess.run([sys.executable, '-m', 'airmotor_sim', 'plot', str(bag_dir),
                           '--output', 'fig/run.png', '--start', '0.5', '--end', '1.5'],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == 'wrote fig/run.png'
    image = matplotlib.image.imread(tmp_path / 'fig/run.png')
    assert image.shape[0] > 400 and image.shape[1] > 400


@pytest.fixture(scope='module')
def csv_run(tmp_path_factory: pytest.TempPathFactory):
    result = simulate(MotorParams(), ValveCommand(0.002, -0.002), 0.3, SolverConfig())
    path = tmp_path_factory.mktemp('csv') / 'run.csv'
    write_csv(result, path)
    return path, result


def test_csv_run_summary_and_air_consumption(csv_run) -> None:
    path, result = csv_run
    run = load_run(path)
    assert run.series['speed'].values == pytest.approx(result['omega'])
    assert set(run.series) == {'speed', 'position', 'effort', 'p_a', 'p_b', 'mdot_a', 'mdot_b'}
    assert run.topic_stats() == []
    offline = summarize(result)      # over the second half, from the supply mass counter
    overall, segments = speed_statistics(run)
    assert overall.mean == pytest.approx(offline['mean_speed'], rel=1e-9) and segments == []
    air = air_consumption(run.window(0.15, None))
    assert air.rate == pytest.approx(offline['air_consumption'], rel=5e-3)
    text = format_run_summary(run)
    assert 'positive parts of mdot_a and mdot_b' in text


def test_csv_plot_names_what_is_not_recorded(csv_run, tmp_path: Path) -> None:
    path, _ = csv_run
    assert main(['plot', str(path), '--output', str(tmp_path / 'csv.png')]) == 0
    assert (tmp_path / 'csv.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    fig = overview_figure(load_run(path))
    assert _labels(fig)[-1] == 'time [s]' and all('[' in label for label in _labels(fig))
    notes = [text.get_text() for ax in fig.axes for text in ax.texts]
    assert notes == ['not recorded: setpoint', 'not recorded: valve A command, valve B command']


def test_an_npz_run_is_the_csv_run_of_the_same_samples(csv_run, tmp_path: Path) -> None:
    path, result = csv_run
    write_npz(result, tmp_path / 'run.npz')
    from_npz, from_csv = load_run(tmp_path / 'run.npz'), load_run(path)
    assert from_npz.source == f'NPZ {tmp_path / "run.npz"}'
    assert set(from_npz.series) == set(from_csv.series)
    for name, series in from_npz.series.items():
        assert np.array_equal(series.values, result[_CSV_NAMES[name]]), name
        np.testing.assert_allclose(series.values, from_csv.series[name].values, rtol=5e-15)


#: Series name -> simulate's column.
_CSV_NAMES = {'speed': 'omega', 'position': 'phi', 'effort': 'torque', 'p_a': 'p_a',
              'p_b': 'p_b', 'mdot_a': 'mdot_a', 'mdot_b': 'mdot_b'}


def test_bad_runs_give_one_error_line(tmp_path: Path, capsys) -> None:
    (tmp_path / 'notes.txt').write_text('x')
    (tmp_path / 'bad.csv').write_text('a,b\n1,2\n')
    (tmp_path / 'nobag').mkdir()
    (tmp_path / 'bad.npz').write_bytes(b'not a zip')
    np.savez(tmp_path / 'ragged.npz', t=np.arange(3.0), omega=np.arange(2.0))
    np.savez(tmp_path / 'nospeed.npz', t=np.arange(3.0))
    for args, message in [(['summary', 'missing'], 'neither a bag directory nor a .csv'),
                          (['summary', 'notes.txt'], 'neither a bag directory nor a .csv'),
                          (['summary', 'bad.csv'], "no samples with 't' and 'omega'"),
                          (['summary', 'bad.npz'], 'is not an NPZ of numeric arrays'),
                          (['summary', 'ragged.npz'], 'its arrays are not columns of one'),
                          (['summary', 'nospeed.npz'], "no samples with 't' and 'omega'"),
                          (['plot', 'nobag', '--output', 'x.png'], 'not a readable rosbag2'),
                          (['summary', 'bad.csv', '--start', 'nan'], None)]:
        if message is None:
            with pytest.raises(SystemExit):
                main([str(a) if a != 'bad.csv' else str(tmp_path / a) for a in args])
            capsys.readouterr()
            continue
        args = [str(tmp_path / a) if i == 1 else a for i, a in enumerate(args)]
        assert main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith('error: ') and message in err[0], err
    assert not (tmp_path / 'x.png').exists()


def test_a_bag_without_the_motors_topics_or_messages_is_refused_saying_so(
        tmp_path: Path) -> None:
    # rosbag2's own test bag talker holds /topic only; once rosbags read none of its
    # messages, the window of 0 s .. 0 s was refused for --start and --end.
    talker = write_bag(tmp_path / 'talker', '/topic', 'std_msgs/msg/String', talker_messages())
    with pytest.raises(ValueError, match=r"'.*talker' has none of the air motor's topics "
                                         r'\(such as /joint_states .*\): it holds /topic '
                                         r'\(std_msgs/msg/String\)$'):
        load_run(talker)
    empty = write_bag(tmp_path / 'empty', '/joint_states', 'sensor_msgs/msg/JointState', [])
    with pytest.raises(ValueError, match=r"'.*empty' holds no messages$"):
        load_run(empty)


def test_a_cell_model_run_plots_every_cell_over_the_last_revolution(tmp_path: Path) -> None:
    result = simulate(MotorParams(vanes=5, volume_model='cells'), ValveCommand(0.002, -0.002),
                      0.4)
    path = tmp_path / 'cells.csv'
    write_csv(result, path)
    run = load_run(path)
    assert {f'p_cell_{k}' for k in range(5)} <= set(run.series)
    fig = overview_figure(run)
    cells = fig.axes[3]
    assert cells.get_ylabel() == 'cell pressure [kPa, absolute]'
    assert [line.get_label() for line in cells.get_lines()] == [f'cell {k}' for k in range(5)]
    angles = np.concatenate([line.get_xdata() for line in cells.get_lines()])
    assert angles.min() >= -180.0 and angles.max() <= 180.0 and np.ptp(angles) > 300.0
    pressures = cells.get_lines()[0].get_ydata()
    assert pressures.max() > 450.0 and pressures.min() < 300.0          # kPa: both ports


def test_a_bag_of_the_cell_pressures_topic_loads_each_cell(tmp_path: Path) -> None:
    array_type = 'std_msgs/msg/Float64MultiArray'
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        bag.add_topic('/cell_pressures', array_type)
        for k in range(10):
            stamp = T0 + k * 10_000_000
            bag.write('/joint_states', stamp, _cdr(
                'sensor_msgs/msg/JointState', header=_header(k / 100), name=['rotor_joint'],
                position=np.array([0.3 * k]), velocity=np.array([30.0]),
                effort=np.array([1.0])))
            bag.write('/cell_pressures', stamp + 1000, _cdr(
                array_type, layout=TS.types['std_msgs/msg/MultiArrayLayout'](
                    dim=[], data_offset=0),
                data=np.array([1e5 + k, 2e5, 3e5, 4e5])))
    run = load_run(tmp_path / 'bag')
    assert run.series['p_cell_0'].values == pytest.approx([1e5 + k for k in range(10)])
    assert run.series['p_cell_3'].values == pytest.approx([4e5] * 10)
    assert len(overview_figure(run).axes) == 4
