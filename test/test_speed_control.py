"""Speed-loop core: settings and their file, valve mapping, watchdog."""

import math
from pathlib import Path

import pytest

from airmotor_sim.config_schema import ParameterError, read_params_file
from airmotor_sim.control.pid import PIDGains
from airmotor_sim.control.speed_loop import (
    CONTROLLER_SPECS,
    CONTROLLING,
    NO_FEEDBACK,
    ControllerConfig,
    SpeedLoop,
    valve_commands,
)

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'speed_controller.yaml'


def test_params_file_holds_exactly_the_defaults() -> None:
    values = read_params_file(CONFIG, node_name='speed_controller')
    assert set(values) == set(CONTROLLER_SPECS)
    assert ControllerConfig.from_mapping(values) == ControllerConfig()
    assert ControllerConfig().gains() == PIDGains()


@pytest.mark.parametrize('name, value, words', [
    ('kp', -1e-5, '>= 0'),
    ('control_rate', 0.0, '>= 1'),
    ('output_limit', 0.0, '> 0'),
    ('feedback_timeout', 0.0, '> 0'),
    ('setpoint', math.nan, 'finite number'),
    ('joint_name', '', 'non-empty string'),
    ('joint_name', 3, 'non-empty string'),
])
def test_bad_setting_names_parameter_value_and_rule(name: str, value, words: str) -> None:
    with pytest.raises(ParameterError) as info:
        ControllerConfig.from_mapping({name: value})
    assert str(info.value).startswith(f"parameter '{name}' = {value!r}: ")
    assert words in str(info.value)


def test_unknown_setting_suggests_the_close_one() -> None:
    with pytest.raises(ParameterError, match="did you mean 'feedback_timeout'"):
        ControllerConfig.from_mapping({'feedback_timout': 0.1})


def test_output_drives_the_valves_in_opposition() -> None:
    assert valve_commands(0.002) == (0.002, -0.002)
    assert valve_commands(-0.001) == (-0.001, 0.001)


def test_valves_stay_closed_until_the_first_measurement() -> None:
    loop = SpeedLoop(ControllerConfig(setpoint=10.0))
    out = loop.step(0.0)
    assert (out.valve_a, out.valve_b, out.status) == (0.0, 0.0, NO_FEEDBACK)
    loop.measure(0.0, 0.0)
    out = loop.step(0.005)
    assert out.status == CONTROLLING
    assert out.valve_a > 0.0 and out.valve_b == -out.valve_a


def test_stale_feedback_closes_the_valves_and_holds_the_integral() -> None:
    config = ControllerConfig(setpoint=20.0, feedback_timeout=0.1)
    loop = SpeedLoop(config)
    h = 1.0 / config.control_rate
    loop.measure(5.0, 0.0)
    statuses = [loop.step(k * h) for k in range(40)]      # 0.2 s, one measurement
    fresh = [out for k, out in enumerate(statuses) if k * h <= 0.1 - 1e-9]
    stale = [out for k, out in enumerate(statuses) if k * h > 0.1 + 1e-9]
    assert all(out.status == CONTROLLING and out.valve_a > 0.0 for out in fresh)
    assert all((out.valve_a, out.valve_b, out.status) == (0.0, 0.0, NO_FEEDBACK)
               for out in stale)
    held = loop.pid.integral
    controlled = sum(out.status == CONTROLLING for out in statuses)
    assert held == pytest.approx(config.ki * h * 15.0 * controlled)
    loop.step(0.5)
    assert loop.pid.integral == held
    loop.measure(5.0, 0.5)
    assert loop.step(0.5).status == CONTROLLING
    assert loop.pid.integral == pytest.approx(held + config.ki * h * 15.0)


def test_non_finite_setpoint_and_measurement_are_rejected_and_ignored() -> None:
    loop = SpeedLoop(ControllerConfig(setpoint=12.0))
    with pytest.raises(ValueError, match='setpoint = nan'):
        loop.set_setpoint(math.nan)
    assert loop.setpoint == 12.0
    loop.measure(2.0, 0.0)
    with pytest.raises(ValueError, match='measured speed = inf'):
        loop.measure(math.inf, 0.001)
    out = loop.step(0.005)
    assert out.status == CONTROLLING and math.isfinite(out.u)
    assert out.u == pytest.approx(loop.feedforward(12.0) + ControllerConfig().gains().kp * 10.0
                                  + ControllerConfig().ki * 0.005 * 10.0)


def test_configure_changes_gains_bumplessly_and_keeps_the_setpoint() -> None:
    loop = SpeedLoop(ControllerConfig(setpoint=30.0))
    for k in range(20):
        loop.measure(10.0, k * 0.005)
        loop.step(k * 0.005)
    before = loop.pid.output
    loop.configure(loop.config.replace(kp=4e-5, setpoint=-5.0))
    assert loop.setpoint == 30.0
    assert loop.config.kp == 4e-5
    loop.measure(10.0, 0.1)
    assert loop.step(0.1).u == pytest.approx(before + loop.config.ki * 0.005 * 20.0, rel=1e-9)
    with pytest.raises(ParameterError, match="'ki'"):
        loop.configure(ControllerConfig(ki=-1.0))
    assert loop.config.kp == 4e-5
