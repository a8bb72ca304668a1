"""End to end: the installed motor_node runs a motor that differs from the shipped base,
the excitation of harness/excitation.py drives it, the installed ``record`` records it,
and ``calibrate --recording`` fits the base to the bag; the calibrated motor must
predict operating points the recording never went through."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from recording_helpers import recorder_running

from airmotor_sim.cli import load_params, main
from airmotor_sim.config_schema import read_params_file, shipped_config
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.harness.excitation import EXCITATION, ExcitationDriver
from airmotor_sim.harness.excitation import main as run_excitation
from airmotor_sim.harness.processes import NodeProcess
from airmotor_sim.offline.simulate import simulate, summarize
from airmotor_sim.physics.model import ValveCommand

#: The motor on the bench: the shipped base with friction, inertia and valve A's port
#: changed by 30 %, 40 % and -30 %.
TRUE_CHANGES = {'viscous_friction': 0.117, 'inertia': 0.0012278, 'port_width_a': 0.0021}
#: Operating points not in the excitation (valve A, valve B in m, load in N m).
UNSEEN = ((0.003, -0.003, 0.0), (0.0015, -0.0015, -0.5), (-0.002, 0.002, 0.0),
          (0.0008, -0.0008, 0.0), (0.004, -0.0012, 0.0))
#: Steady speed and mean chamber pressures must be predicted within this fraction.
TOLERANCE = 0.03


def _record_excitation(tmp_path: Path, context, extra_params: list[str]) -> Path:
    motor_args = ['--params-file', str(shipped_config('motor.yaml')), *extra_params]
    for name, value in TRUE_CHANGES.items():
        motor_args += ['-p', f'{name}:={value!r}']
    motor = NodeProcess('motor_node', motor_args)
    driver = ExcitationDriver(context)
    try:
        with recorder_running('-o', 'bench', cwd=tmp_path) as stopped:
            driver.wait_for_subscribers(2, 60.0)     # the motor and the recorder
            driver.run(EXCITATION)
    finally:
        code, output = motor.stop(signal.SIGINT, timeout=20.0)
        driver.destroy()
    assert stopped.code == 0 and 'Traceback' not in stopped.err, stopped.err
    assert code == 0, output
    return tmp_path / 'bench'


def _steady(params, point) -> dict[str, float]:
    return summarize(simulate(params, ValveCommand(*point), 2.0))


@pytest.mark.parametrize('sensors', [None, 'sensors_realistic.yaml'],
                         ids=['ideal sensors', 'realistic sensors'])
def test_a_motor_calibrated_from_its_recording_predicts_unseen_operating_points(
        tmp_path: Path, ros_context, capsys, sensors: str | None) -> None:
    extra = ['--params-file', str(shipped_config(sensors))] if sensors else []
    bag = _record_excitation(tmp_path, ros_context, extra)
    output = tmp_path / 'motor.yaml'
    assert main(['calibrate', '--recording', str(bag), '--output', str(output)]) == 0
    printed = capsys.readouterr().out
    assert 'viscous_friction' in printed and 'fitted' in printed

    # A params file of motor_node's layout, which its parameter set accepts.
    values = read_params_file(output)
    node_params = MotorNodeParameters.from_mapping(values)
    fitted = node_params.params
    assert set(values) == set(MotorNodeParameters.SPECS)
    assert (tmp_path / 'motor.md').read_text().count('| ') > 10
    assert (tmp_path / 'motor.png').read_bytes()[:4] == b'\x89PNG'

    base = load_params(str(shipped_config('motor.yaml')), [])
    true = base.replace(**TRUE_CHANGES)
    for point in UNSEEN:
        want, got, before = _steady(true, point), _steady(fitted, point), _steady(base, point)
        for figure in ('mean_speed', 'mean_p_a', 'mean_p_b'):
            assert got[figure] == pytest.approx(want[figure], rel=TOLERANCE), (point, figure)
        # The base itself does not predict them: the recording taught the fit something.
        assert abs(before['mean_speed'] / want['mean_speed'] - 1) > 2 * TOLERANCE or \
            abs(before['mean_p_b'] / want['mean_p_b'] - 1) > 2 * TOLERANCE, point


def test_the_excitation_without_a_motor_to_drive_is_one_line_and_exit_2(ros_domain_id,
                                                                       capsys) -> None:
    assert run_excitation(['--subscribers', '1', '--timeout', '0.5']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '1 subscribers of the valve and load topics' in err, err
