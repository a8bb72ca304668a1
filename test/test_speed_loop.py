"""Speed-loop core: settings and their file, valve mapping, watchdog."""

import math
from pathlib import Path

import pytest

from airmotor_sim.config_schema import ParameterError, read_params_file
from airmotor_sim.control.pid import PID, PIDGains
from airmotor_sim.control.speed_loop import (
    CONTROLLER_SPECS,
    CONTROLLING,
    NO_FEEDBACK,
    ControllerConfig,
    SpeedLoop,
    valve_commands,
)

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'speed_controller.yaml'
#: The plain PID with the stop rules: no feedforward, no rate limit (the reference is the
#: setpoint), so that each sample's error is the setpoint less the speed fed.
PLAIN = ControllerConfig(feedforward_gain=0.0, dead_band_compensation=0.0,
                         setpoint_rate_limit=0.0)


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
    ('initial_setpoint', math.nan, 'finite number'),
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
    loop = SpeedLoop(ControllerConfig(initial_setpoint=10.0))
    out = loop.step(0.0)
    assert (out.valve_a, out.valve_b, out.status) == (0.0, 0.0, NO_FEEDBACK)
    loop.measure(0.0, 0.0)
    out = loop.step(0.005)
    assert out.status == CONTROLLING
    assert out.valve_a > 0.0 and out.valve_b == -out.valve_a


def test_stale_feedback_closes_the_valves_and_holds_the_integral() -> None:
    config = PLAIN.replace(initial_setpoint=20.0, feedback_timeout=0.1)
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
    loop = SpeedLoop(PLAIN.replace(initial_setpoint=12.0))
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
    loop = SpeedLoop(PLAIN.replace(initial_setpoint=30.0))
    for k in range(20):
        loop.measure(10.0, k * 0.005)
        loop.step(k * 0.005)
    before = loop.pid.output
    loop.configure(loop.config.replace(kp=4e-5, initial_setpoint=-5.0))
    assert loop.setpoint == 30.0
    assert loop.config.kp == 4e-5
    loop.measure(10.0, 0.1)
    assert loop.step(0.1).u == pytest.approx(before + loop.config.ki * 0.005 * 20.0, rel=1e-9)
    with pytest.raises(ParameterError, match="'ki'"):
        loop.configure(ControllerConfig(ki=-1.0))
    assert loop.config.kp == 4e-5


def _run(loop: SpeedLoop, speeds: list[float], t0: float) -> list:
    """Feed one measured speed per control sample from ``t0``; return the outputs."""
    h = 1.0 / loop.config.control_rate
    outputs = []
    for k, speed in enumerate(speeds):
        loop.measure(speed, t0 + k * h)
        outputs.append(loop.step(t0 + k * h))
    return outputs


@pytest.mark.parametrize('direction', [1.0, -1.0])
def test_a_stop_brakes_without_the_integral_driving_against_the_motion(
        direction: float) -> None:
    loop = SpeedLoop(PLAIN.replace(initial_setpoint=40.0 * direction))
    free = PID(PLAIN.gains())                            # the plain PID beside it
    speeds = [30.0 * direction] * 40                     # below the setpoint: drive
    _run(loop, speeds, 0.0)
    for speed in speeds:
        free.update(40.0 * direction, speed)
    assert loop.pid.integral == pytest.approx(free.integral) and free.integral * direction > 0
    loop.set_setpoint(0.0)
    assert loop.stopping
    integrals, outputs = [], []
    for k in range(50):                                  # still running: 30 -> 5.5 rad/s
        speed = direction * (30.0 - 0.5 * k)
        outputs += _run(loop, [speed], 0.2 + k * 0.005)
        free.update(0.0, speed)
        integrals.append(loop.pid.integral * direction)
    # The integral loses its drive down to 0 and never pushes the other way...
    assert all(b <= a for a, b in zip(integrals, integrals[1:]))
    assert min(integrals) == 0.0 and integrals[-1] == 0.0
    assert outputs[-1].u * direction < 0.0                # the proportional term brakes
    # ... where the plain PID's does.
    assert free.integral * direction < -1e-3


def test_the_integral_is_cleared_when_the_stopping_rotor_is_at_rest_then_held_there() -> None:
    config = PLAIN.replace(initial_setpoint=20.0)
    loop = SpeedLoop(config)
    _run(loop, [15.0] * 40, 0.0)
    loop.set_setpoint(0.0)
    _run(loop, [15.0, 14.0, 13.0], 0.2)
    assert loop.stopping and loop.pid.integral > 0.0
    _run(loop, [config.stop_rest_speed], 0.215)           # at rest: cleared
    assert not loop.stopping
    assert loop.pid.integral == 0.0
    # At rest the residual errors of a stuck rotor do not creep into the integral (on
    # a valve without overlap any opening breaks the rotor away again)...
    _run(loop, [0.3, -0.2, 0.1, 0.05] * 25, 0.22)
    assert loop.pid.integral == 0.0
    # ... but a load that moves the rotor beyond the rest band is resisted, and what
    # the integral learnt is held once the rotor is back in the band.
    _run(loop, [-2.0] * 20, 0.8)
    pushing = loop.pid.integral
    assert pushing > 0.0
    _run(loop, [-0.2] * 20, 0.9)
    assert loop.pid.integral == pushing


def test_a_stop_at_rest_clears_the_integral_at_once_and_a_new_setpoint_ends_a_stop() -> None:
    loop = SpeedLoop(PLAIN.replace(initial_setpoint=20.0))
    _run(loop, [0.2] * 4, 0.0)                            # setpoint 20, the rotor still stuck
    assert loop.pid.integral > 0.0
    loop.set_setpoint(0.0)
    assert not loop.stopping                              # at rest: nothing to brake...
    assert loop.pid.integral == 0.0                       # ... and nothing to hold
    loop.set_setpoint(20.0)
    _run(loop, [15.0] * 4, 0.02)
    loop.set_setpoint(0.0)
    assert loop.stopping
    loop.set_setpoint(-10.0)                              # a new setpoint ends the stop
    assert not loop.stopping


def test_a_position_loop_stop_gets_the_stop_rules_but_no_compensation() -> None:
    loop = SpeedLoop(PLAIN.replace(initial_setpoint=5.0, dead_band_compensation=1e-4))
    _run(loop, [3.0] * 40, 0.0)
    assert loop.feedforward(5.0) == pytest.approx(1e-4)
    loop.set_setpoint(5.0, position_loop=True)
    assert loop.feedforward(5.0) == 0.0
    loop.set_setpoint(0.0, position_loop=True)            # in the position tolerance
    assert loop.stopping
    _run(loop, [3.0] * 40, 0.2)
    assert loop.pid.integral == 0.0                       # brakes, never drives back
    _run(loop, [0.1], 0.4)
    assert not loop.stopping and loop.pid.integral == 0.0


def test_the_rate_limited_reference_starts_at_the_first_measured_speed() -> None:
    config = ControllerConfig(initial_setpoint=40.0)     # started with a setpoint
    loop = SpeedLoop(config)
    assert loop.reference == 40.0
    step = config.setpoint_rate_limit / config.control_rate
    _run(loop, [0.0], 0.0)                               # the rotor at rest: ramp from 0
    assert loop.reference == pytest.approx(step)
    beside = SpeedLoop(config.replace(initial_setpoint=-10.0))  # restarted beside a running motor
    _run(beside, [25.0, 25.0], 0.0)
    assert beside.reference == pytest.approx(25.0 - 2 * step)
