"""PID core: each term, the derivative filter, saturation, anti-windup, bumpless changes."""

import math

import pytest

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.control.pid import PID, PID_SPECS, PIDGains

H = 0.01


def make(**gains) -> PID:
    settings = dict(kp=0.0, ki=0.0, kd=0.0, derivative_filter_time=0.0,
                    output_limit=100.0, sample_time=H)
    settings.update(gains)
    return PID(PIDGains(**settings))


def test_proportional_alone_is_kp_times_error_both_signs() -> None:
    pid = make(kp=2.0)
    assert pid.update(3.0, 1.0) == pytest.approx(4.0)
    assert pid.update(-1.0, 1.5) == pytest.approx(-5.0)
    assert pid.integral == 0.0


def test_integral_ramps_by_ki_h_error_per_sample() -> None:
    pid = make(ki=3.0)
    outputs = [pid.update(1.0, 0.5) for _ in range(10)]
    assert outputs == pytest.approx([3.0 * H * 0.5 * n for n in range(1, 11)])
    assert pid.integral == pytest.approx(outputs[-1])


def test_derivative_acts_on_the_measurement_not_on_setpoint_steps() -> None:
    pid = make(kd=0.5)
    pid.update(0.0, 2.0)
    assert pid.update(10.0, 2.0) == 0.0      # setpoint step: no kick
    assert pid.update(-5.0, 2.0) == 0.0
    # Measurement rising at 4 units/s: D = -kd * 4 whatever the setpoint does.
    outputs = [pid.update(sp, 2.0 + 4.0 * H * k) for k, sp in enumerate((0.0, 3.0, 7.0), 1)]
    assert outputs == pytest.approx([-2.0, -2.0, -2.0])


def test_derivative_filter_is_first_order_with_time_constant_tf() -> None:
    tf = 4 * H
    pid = make(kd=1.0, derivative_filter_time=tf)
    pid.update(0.0, 0.0)
    step = 1.0
    outputs = [-pid.update(0.0, step) for _ in range(400)]
    # Backward-difference filter of a measurement step: peak step/(tf + h), then decay
    # by tf/(tf + h) per sample, and the filtered derivative integrates to the step.
    assert outputs[0] == pytest.approx(step / (tf + H))
    ratio = tf / (tf + H)
    assert outputs[5] / outputs[4] == pytest.approx(ratio)
    assert sum(outputs) * H == pytest.approx(step, rel=1e-9)
    # Time constant: after tf the response has fallen to about 1/e (discrete: ratio^4).
    assert outputs[4] / outputs[0] == pytest.approx(ratio ** 4)
    assert 0.3 < ratio ** 4 < 0.45


def test_unfiltered_derivative_is_the_plain_difference() -> None:
    pid = make(kd=1.0)
    pid.update(0.0, 0.0)
    assert pid.update(0.0, 0.3) == pytest.approx(-0.3 / H)
    assert pid.update(0.0, 0.3) == 0.0


def test_output_saturates_at_the_limit_both_ways() -> None:
    pid = make(kp=10.0, output_limit=0.5)
    assert pid.update(1.0, 0.0) == 0.5
    assert pid.update(-1.0, 0.0) == -0.5
    assert pid.update(0.01, 0.0) == pytest.approx(0.1)


def _recovery_samples(anti_windup: bool) -> int:
    """First-order plant y' = (u - y) / tau driven to an unreachable setpoint for 2 s,
    then asked for a reachable one: samples until y stays within 2 % of it."""
    tau = 0.05
    pid = make(kp=2.0, ki=40.0, output_limit=1.0, anti_windup=anti_windup)
    y = 0.0
    for _ in range(200):
        u = pid.update(3.0, y)
        y += H * (u - y) / tau
    assert u == 1.0
    target, last_outside = 0.5, 0
    for k in range(1, 1500):
        u = pid.update(target, y)
        y += H * (u - y) / tau
        if abs(y - target) > 0.02 * target:
            last_outside = k
    assert abs(y - target) < 0.02 * target
    return last_outside


def test_anti_windup_recovers_from_saturation_much_faster() -> None:
    with_aw = _recovery_samples(anti_windup=True)
    without = _recovery_samples(anti_windup=False)
    assert with_aw < 30
    assert without > 5 * with_aw


def test_anti_windup_stops_the_integral_only_while_it_drives_into_saturation() -> None:
    pid = make(kp=1.0, ki=10.0, output_limit=1.0)
    for _ in range(50):
        pid.update(5.0, 0.0)
    held = pid.integral
    assert held < 1.0           # not wound up to anything like 50 samples of error 5
    pid.update(-0.5, 0.0)       # error reverses: integrating out of saturation
    assert pid.integral == pytest.approx(held - 10.0 * H * 0.5)


def test_gain_change_is_bumpless() -> None:
    settings = dict(kp=1.0, ki=5.0, kd=0.2, derivative_filter_time=0.02)
    pid, twin = make(**settings), make(**settings)
    slope, error = 2.0, 3.0

    def both(k: int) -> tuple[float, float]:
        y = slope * H * k           # tracking a ramp with a constant error
        return pid.update(y + error, y), twin.update(y + error, y)

    for k in range(60):
        both(k)
    pid.set_gains(pid.gains.replace(kp=4.0, kd=0.05))
    # Same error and steady filtered derivative at the next sample: the changed
    # controller carries on from the same output; a plain swap of gains would jump.
    new, old = both(60)
    assert new == pytest.approx(old, abs=1e-9)
    assert abs((4.0 - 1.0) * error - (0.05 - 0.2) * slope) > 1.0
    # From then on the new gains act: an error change of -1 moves it by the new kp.
    y = slope * H * 61
    assert pid.update(y + error - 1.0, y) - twin.update(y + error - 1.0, y) == \
        pytest.approx(-(4.0 - 1.0), rel=1e-6)


def test_reset_clears_the_integral_and_gives_no_derivative_kick() -> None:
    pid = make(kp=1.0, ki=10.0, kd=5.0)
    for k in range(10):
        pid.update(1.0, 0.05 * k)
    assert pid.integral != 0.0
    pid.reset()
    assert (pid.integral, pid.output) == (0.0, 0.0)
    # The measurement jumped while reset: the first sample has no derivative term.
    assert pid.update(1.0, 7.0) == pytest.approx(1.0 * (1.0 - 7.0) + 10.0 * H * (1.0 - 7.0))
    pid.reset(integral=0.25)
    assert pid.update(2.0, 2.0) == pytest.approx(0.25)
    with pytest.raises(ValueError, match='integral'):
        pid.reset(integral=math.nan)


def test_hold_keeps_the_integral_and_restarts_the_derivative() -> None:
    pid = make(ki=10.0, kd=5.0)
    for _ in range(10):
        pid.update(1.0, 0.0)
    integral = pid.integral
    pid.hold()
    assert pid.integral == integral
    assert pid.update(0.0, 3.0) == pytest.approx(integral - 10.0 * H * 3.0)


@pytest.mark.parametrize('setpoint, measurement, name', [
    (math.nan, 0.0, 'setpoint'), (math.inf, 0.0, 'setpoint'),
    (0.0, math.nan, 'measurement'), (0.0, -math.inf, 'measurement'),
])
def test_non_finite_inputs_are_rejected_and_leave_the_state(setpoint, measurement, name) -> None:
    pid = make(kp=1.0, ki=2.0, kd=0.3)
    twin = make(kp=1.0, ki=2.0, kd=0.3)
    for k in range(5):
        pid.update(1.0, 0.1 * k)
        twin.update(1.0, 0.1 * k)
    with pytest.raises(ValueError, match=f'^{name} = '):
        pid.update(setpoint, measurement)
    assert (pid.integral, pid.output) == (twin.integral, twin.output)
    assert pid.update(1.0, 0.6) == twin.update(1.0, 0.6)


@pytest.mark.parametrize('name, value, words', [
    ('kp', -1.0, '>= 0'),
    ('ki', math.nan, 'finite number'),
    ('kd', 'big', 'finite number'),
    ('derivative_filter_time', -0.1, '>= 0'),
    ('output_limit', 0.0, '> 0'),
    ('sample_time', math.inf, 'finite number'),
])
def test_bad_gains_name_the_setting(name: str, value, words: str) -> None:
    with pytest.raises(ParameterError) as info:
        PIDGains(**{name: value})
    assert str(info.value).startswith(f"parameter '{name}' = {value!r}: ")
    assert words in str(info.value)
    with pytest.raises(ParameterError, match=f"'{name}'"):
        PID().set_gains(PIDGains(**{name: value}))
    assert set(PID_SPECS) <= set(PIDGains().__dataclass_fields__)


def test_anti_windup_flag_must_be_boolean() -> None:
    with pytest.raises(ParameterError, match="'anti_windup' = 'yes'"):
        PIDGains(anti_windup='yes')


def test_rejected_gain_change_keeps_the_old_gains() -> None:
    pid = make(kp=1.0)
    with pytest.raises(ParameterError):
        pid.set_gains(PIDGains(kp=-1.0))
    assert pid.gains.kp == 1.0
    assert pid.update(1.0, 0.0) == 1.0


def test_integral_range_clips_the_integral_in_that_sample_only() -> None:
    pid, free = make(kp=0.5, ki=3.0), make(kp=0.5, ki=3.0)
    for _ in range(5):
        pid.update(10.0, 0.0)
        free.update(10.0, 0.0)
    assert pid.integral == free.integral > 0.0
    # A range below the integral clips it, and the output with it...
    out = pid.update(10.0, 0.0, integral_range=(-math.inf, 0.0))
    assert pid.integral == 0.0
    assert out == pytest.approx(0.5 * 10.0)
    # ... a range (I, I) holds it, whatever the error...
    held = pid.integral
    pid.update(-50.0, 0.0, integral_range=(held, held))
    assert pid.integral == held
    # ... and the default range leaves the integral as the plain law has it.
    pid.update(10.0, 0.0)
    assert pid.integral == pytest.approx(3.0 * H * 10.0)
