"""Calibration to a datasheet (issues 17 and 28): a round trip through ``python -m
airmotor_sim calibrate`` (run in process: the command's own code, without a second
interpreter's start-up), datasheets no parameter set can meet or that contradict
themselves, an implausible motor refused unless allowed, figures at several pressures,
the same file whatever the order and the threads of the measurements, and motor_node
running the calibrated file."""

from __future__ import annotations

import math
import signal
from pathlib import Path

import pytest
from node_harness import Probe

from airmotor_sim.characteristics.calibrate import (
    BUDGET,
    TOLERANCE,
    CalibrationError,
    calibrate,
    local_map,
)
from airmotor_sim.characteristics.datasheet import read_datasheet
from airmotor_sim.characteristics.datasheet import FIGURES
from airmotor_sim.characteristics.measure import measure_characteristics, rated_figures
from airmotor_sim.characteristics.report import write_params_file
from airmotor_sim.characteristics.units import RPM_PER_RAD_S, normal_density
from airmotor_sim.cli import load_params, main
from airmotor_sim.config_schema import read_params_file
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.driver.node_config import NODE_SPECS
from airmotor_sim.harness.processes import NodeProcess, shipped_config

REALISTIC = str(shipped_config('motor_realistic.yaml'))
EXAMPLE = str(shipped_config('example_datasheet.yaml'))
SHEETS = shipped_config('datasheets')
RATED = 6.3e5 + 101325.0


@pytest.fixture(scope='module')
def known():
    """A motor unlike the shipped profile (longer, bigger ports, other losses) and its
    datasheet figures at 6.3 bar gauge."""
    params = load_params(REALISTIC, []).replace(
        supply_pressure=RATED, vane_length=0.052, sonic_conductance_a=3.5e-8,
        sonic_conductance_b=3.5e-8, viscous_friction=0.006, vane_friction=5e-6,
        internal_leakage=2.5e-9)
    summary = rated_figures([params], params.max_spool_displacement)[0][0]
    return params, summary


def _datasheet(summary, path: Path) -> Path:
    # Mixed units, as datasheets give them.
    density = normal_density(287.0)
    path.write_text(
        'name: round trip\n'
        'supply_pressure: 6.3 bar gauge\n'
        f'free_speed: {summary.free_speed * RPM_PER_RAD_S:.6f} rpm\n'
        f'max_power: {summary.max_power / 1e3:.8f} kW\n'
        f'speed_at_max_power: {summary.speed_at_max_power:.6f} rad/s\n'
        f'air_consumption_at_max_power: {summary.air_at_max_power * 1e3:.6f} g/s\n'
        f'air_consumption_at_free_speed: '
        f'{summary.air_at_free_speed / density * 60e3:.5f} Nl/min\n'
        'vanes: 8\n')
    return path


def test_round_trip_reproduces_every_figure(known, tmp_path: Path, capsys) -> None:
    _, figures = known
    # The base (the shipped profile) is another motor: off by far more than 2 %.
    base = load_params(REALISTIC, []).replace(supply_pressure=RATED)
    base_figures = rated_figures([base], base.max_spool_displacement)[0][0]
    assert abs(base_figures.max_power / figures.max_power - 1.0) > 0.1
    sheet = _datasheet(figures, tmp_path / 'sheet.yaml')
    assert main(['calibrate', str(sheet), '--output', str(tmp_path / 'motor.yaml')]) == 0
    out = capsys.readouterr().out
    assert 'free_speed' in out and 'residual' in out and 'ros2 run airmotor_sim' in out
    # A complete motor_node params file: every model and node parameter, in the layout of
    # config/motor*.yaml, read back as the node and the offline tools read it.
    text = (tmp_path / 'motor.yaml').read_text()
    assert '/**:\n  ros__parameters:\n' in text
    values = read_params_file(tmp_path / 'motor.yaml')
    calibrated = MotorNodeParameters.from_mapping(values).params
    assert MotorNodeParameters.model_from_mapping(values) == calibrated
    assert set(values) >= {n for n, v in calibrated.as_dict().items() if v is not None}
    assert set(NODE_SPECS) <= set(values)
    assert calibrated.supply_pressure == RATED
    # The characteristic of the written file gives the datasheet's figures.
    model = measure_characteristics(calibrated)[0].summary
    for name in ('free_speed', 'max_power', 'speed_at_max_power', 'air_at_max_power',
                 'air_at_free_speed'):
        assert getattr(model, name) == pytest.approx(getattr(figures, name), rel=TOLERANCE), \
            name


def test_figures_no_parameter_set_meets_are_refused_naming_them(known, tmp_path) -> None:
    _, figures = known
    base = load_params(REALISTIC, [])
    # Consumption falling with speed, to a third at free speed: the model's consumption
    # grows with speed, whatever its size, ports, friction and leakage.
    sheet_path = tmp_path / 'sheet.yaml'
    sheet_path.write_text(
        'supply_pressure: 6.3 bar gauge\n'
        f'free_speed: {figures.free_speed:.4f} rad/s\n'
        f'max_power: {figures.max_power:.4f} W\n'
        f'stall_torque: {figures.stall_torque:.4f} N m\n'
        f'air_consumption_at_max_power: {figures.air_at_max_power * 1e3:.4f} g/s\n'
        f'air_consumption_at_free_speed: {figures.air_at_max_power * 1e3 / 3:.4f} g/s\n')
    with pytest.raises(CalibrationError) as error:
        calibrate(read_datasheet(sheet_path, base), base)
    message = str(error.value)
    assert message.startswith('no parameter set reproduces the datasheet within 2%')
    assert 'air_consumption_at_free_speed' in message and '\n' not in message
    # What stopped the fit: its budget, a bound, or neither.
    assert any(text in message for text in (f'budget of {BUDGET} parameter sets',
                                            'bound of', 'inside its bounds'))


@pytest.mark.parametrize('figures, named', [
    ({'speed_at_max_power': '2000 rpm'}, ('speed_at_max_power', 'free_speed')),
    ({'stall_torque': '2 N m', 'speed_at_max_power': None},
     ('max_power', 'stall_torque x free_speed')),
    ({'air_consumption_at_max_power': '2 l/s'},
     ('max_power', 'isentropic expansion power', 'efficiency above 1')),
    ({'supply_pressure': '0.5 bar absolute'}, ('supply_pressure',)),
])
def test_contradicting_figures_are_refused_at_once(tmp_path: Path, capsys, figures: dict,
                                                   named: tuple) -> None:
    lines = {'supply_pressure': '6.3 bar gauge', 'free_speed': '1800 rpm',
             'max_power': '400 W', 'speed_at_max_power': '900 rpm',
             'air_consumption_at_max_power': '9.5 l/s', **figures}
    (tmp_path / 'sheet.yaml').write_text(
        ''.join(f'{k}: {v}\n' for k, v in lines.items() if v is not None))
    assert main(['calibrate', str(tmp_path / 'sheet.yaml'), '--output',
                 str(tmp_path / 'm.yaml'), '--base', REALISTIC]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ')
    for text in named:
        assert text in err[0]
    assert not (tmp_path / 'm.yaml').exists()


def test_example_datasheet_is_calibrated_and_runs_in_motor_node(tmp_path: Path,
                                                                ros_context,
                                                                executor) -> None:
    # The README's worked example, end to end: calibrate, then motor_node on the file.
    assert main(['calibrate', EXAMPLE, '--output', str(tmp_path / 'motor.yaml')]) == 0
    sheet = read_datasheet(EXAMPLE, load_params(REALISTIC, []))
    motor = NodeProcess('motor_node', ['--params-file', str(tmp_path / 'motor.yaml')])
    try:
        probe = Probe(ros_context, executor)
        probe.wait_for_subscribers(timeout=20.0)
        probe.hold(0.005, -0.005)
        probe.wait_for_samples(1.5)
        speed = probe.mean_speed(1.0)
    finally:
        rc, output = motor.stop(signal.SIGINT)
    assert rc == 0, output
    # The node integrates with its own 0.1 ms step on the wall clock: within 3 %.
    assert speed == pytest.approx(sheet.figures['free_speed'], rel=0.03)
    assert math.isfinite(speed)


def test_same_sheet_gives_the_same_file_whatever_the_order_and_threads(tmp_path) -> None:
    # The 0.2 kW, 9000 rpm sheet fits, plausibly; measured on two threads, or one
    # parameter set after another in reverse order, it gives the same file.
    base = load_params(REALISTIC, [])
    sheet = read_datasheet(SHEETS / 'small_0.2kW.yaml', base)

    def backwards(function, items):
        return [function(item) for item in reversed(list(items))][::-1]

    texts = []
    for n, mapper in enumerate((local_map(2), backwards)):
        result = calibrate(sheet, base, mapper=mapper)
        assert all(abs(r) <= TOLERANCE for r in result.residuals.values())
        assert all(check.ok for check in result.checks)
        assert result.evaluations <= BUDGET
        texts.append(write_params_file(result, sheet, tmp_path / f'{n}.yaml',
                                       ('sheet', 'base'), {}).read_text())
    assert texts[0] == texts[1]


def test_a_motor_outside_the_rules_of_catalogue_motors_is_refused_unless_allowed(
        tmp_path: Path, capsys) -> None:
    # The 0.5 kW, 6000 rpm motor in the paper's 73 mm bore: a short vane (L/D
    # well below the usual range). Refused, naming the rule; kept when allowed.
    sheet = tmp_path / 'sheet.yaml'
    sheet.write_text((SHEETS / 'medium_0.5kW.yaml').read_text()
                     + 'dimensions:\n  body_radius: 36.5 mm\n')
    output = tmp_path / 'm.yaml'
    assert main(['calibrate', str(sheet), '--output', str(output)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith('error: the fitted motor is not plausible: L/D 0.')
    assert '(outside 0.4 to 2)' in err and '--allow-implausible' in err
    assert not output.exists()
    assert main(['calibrate', str(sheet), '--output', str(output),
                 '--allow-implausible']) == 0
    assert 'NO  L/D 0.' in capsys.readouterr().out
    assert '#   NO  L/D 0.' in output.read_text()
    params = MotorNodeParameters.from_mapping(read_params_file(output)).params
    assert params.body_radius == 0.0365


def test_figures_at_several_pressures_are_all_fitted_from_a_preset_base(tmp_path: Path,
                                                                      capsys) -> None:
    # A preset as the base; every figure at each of the sheet's pressures is met, and no
    # catalogue factor is added.
    path = SHEETS / 'medium_0.5kW_three_pressures.yaml'
    output = tmp_path / 'm.yaml'
    assert main(['calibrate', str(path), '--base', str(shipped_config('motor_medium.yaml')),
                 '--output', str(output)]) == 0
    captured = capsys.readouterr()
    assert 'parameter sets measured' in captured.err
    assert 'max_power at 5 bar gauge' in captured.out and 'catalogue' not in captured.out
    params = MotorNodeParameters.from_mapping(read_params_file(output)).params
    sheet = read_datasheet(path, params)
    parts = (sheet, *sheet.other_pressures)
    curves = measure_characteristics(params, [part.supply_pressure for part in parts])
    for part, curve in zip(parts, curves):
        for name, value in part.figures.items():
            assert getattr(curve.summary, FIGURES[name][1]) == pytest.approx(
                value, rel=TOLERANCE), (part.given['supply_pressure'], name)
