"""motor_node's sensor models in the driver core, without ROS.

Off by default (the publications are the true state, bit for bit), noise statistics and
seeding, encoder quantisation and the velocity from it, the pressure sensor's lag, the
sensor delay (stamps and values), the command dead time as the publications show it
(the stage itself: test_command.py), the ground truth, bad values.
"""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest

from airmotor_sim.config_schema import ParameterError, read_params_file
from airmotor_sim.driver.node_config import MAX_DELAY, NODE_SPECS, NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.driver.sensors import Sample, SensorChain, SensorSettings, quantised_angle
from airmotor_sim.harness.processes import shipped_config
from airmotor_sim.physics.params import MotorParams

MS = 1_000_000
FORWARD = ((Input.VALVE_A, 0.002), (Input.VALVE_B, -0.002))


def run(config: NodeConfig, seconds: float, commands=FORWARD, at: float = 0.0,
        params: MotorParams | None = None) -> list[tuple[Sample | None, Sample | None]]:
    """Run on the simulated clock; the commands arrive at ``at`` s and every 5 ms after.

    Returns (published sample or None, ground truth or None) of every publication due.
    """
    runtime = MotorRuntime(params or MotorParams(),
                           config.replace(publish_clock=True))
    due = []
    for k in range(round(seconds * config.physics_rate)):
        now = runtime.clock_ns if k else 0
        if k % 5 == 0 and now >= at * 1e9:
            for which, value in commands:
                runtime.receive(which, value, now)
        published = runtime.tick_simulated()
        truth = runtime.measurement.take_ground_truth()
        if published is not None or truth is not None:
            due.append((published, truth))
    return due


def test_every_option_at_its_default_publishes_the_true_state_as_without_the_options() -> None:
    # The shipped file states every sensor option at its default; without them the node
    # has the built-in defaults. Both publish the same values, and these are the truth.
    shipped = read_params_file(shipped_config('motor.yaml'))
    with_options = NodeConfig.from_mapping({k: v for k, v in shipped.items() if k in NODE_SPECS})
    sensor_names = {'encoder_counts_per_rev', 'velocity_noise_std', 'pressure_noise_std',
                    'pressure_sensor_bandwidth', 'sensor_delay', 'command_delay', 'noise_seed'}
    without = NodeConfig.from_mapping({k: v for k, v in shipped.items()
                                       if k in NODE_SPECS and k not in sensor_names})
    assert not with_options.sensors_on
    a, b = run(with_options, 0.3), run(without, 0.3)
    assert [s for s, _ in a] == [s for s, _ in b]
    assert all(truth is None for _, truth in a)          # no ground truth: nothing to compare
    runtime = MotorRuntime(MotorParams(), with_options.replace(publish_clock=True))
    for _ in range(50):
        sample = runtime.tick_simulated()
        if sample is not None:
            assert sample == runtime.sample(sample.stamp_ns)
    assert runtime.measurement.sensors.pressure_variance == 0.0


def _at_rest(config: NodeConfig, seconds: float) -> list[tuple[Sample, Sample]]:
    # Valves closed, the rotor at rest: the true state does not change.
    return run(config.replace(publish_rate=1000.0), seconds, commands=())


def test_noise_has_zero_mean_and_the_set_standard_deviation() -> None:
    config = NodeConfig(velocity_noise_std=0.5, pressure_noise_std=2000.0, noise_seed=7)
    pairs = _at_rest(config, 2.5)
    velocity = np.array([s.velocity - t.velocity for s, t in pairs])
    pressure = np.array([(s.pressure_a - t.pressure_a, s.pressure_b - t.pressure_b)
                         for s, t in pairs])
    n = len(velocity)
    assert n == 2500
    assert abs(velocity.mean()) < 4 * 0.5 / math.sqrt(n)
    assert np.std(velocity) == pytest.approx(0.5, rel=0.05)
    assert np.all(np.abs(pressure.mean(axis=0)) < 4 * 2000.0 / math.sqrt(n))
    assert np.std(pressure, axis=0) == pytest.approx([2000.0, 2000.0], rel=0.05)
    # The two chambers' noise is independent, and the position and effort carry none.
    assert abs(np.corrcoef(pressure.T)[0, 1]) < 0.1
    assert all(s.position == t.position and s.effort == t.effort for s, t in pairs)
    runtime = MotorRuntime(MotorParams(), config)
    assert runtime.measurement.sensors.pressure_variance == 2000.0 ** 2


def test_the_same_seed_gives_the_same_measurements_another_seed_others() -> None:
    config = NodeConfig(velocity_noise_std=0.2, pressure_noise_std=500.0,
                        encoder_counts_per_rev=1024, sensor_delay=0.003, noise_seed=11)
    first, again = run(config, 0.3), run(config, 0.3)
    other = run(config.replace(noise_seed=12), 0.3)
    assert [s for s, _ in first] == [s for s, _ in again]
    assert ([s.velocity for s, _ in first if s is not None]
            != [s.velocity for s, _ in other if s is not None])
    assert [t for _, t in first] == [t for _, t in other]     # the truth is the same


def test_encoder_quantises_the_position_and_the_velocity_comes_from_it() -> None:
    counts = 1000
    step = 2.0 * math.pi / counts
    pairs = run(NodeConfig(encoder_counts_per_rev=counts), 0.5)
    for (previous, _), (sample, truth) in pairwise(pairs):
        assert 0.0 <= truth.position - sample.position < step
        assert sample.position == quantised_angle(truth.position, counts)
        assert (sample.position / step) == pytest.approx(round(sample.position / step),
                                                         abs=1e-6)
        # The difference of two quantised positions over the time between them.
        assert sample.velocity == pytest.approx((sample.position - previous.position) / 0.01,
                                                rel=1e-12)
    assert pairs[0][0].velocity == 0.0                         # no previous count yet
    # Not the true speed, but its mean over the period, to one count per period.
    moving = [(s, t) for s, t in pairs[10:]]
    errors = [abs(s.velocity - t.velocity) for s, t in moving]
    assert max(errors) > 0.0
    assert abs(np.mean([s.velocity for s, _ in moving])
               - np.mean([t.velocity for _, t in moving])) < step / 0.01


def test_pressure_sensor_is_a_first_order_lag() -> None:
    bandwidth, tick = 20.0, 1e-3
    chain = SensorChain(SensorSettings.of(NodeConfig(pressure_sensor_bandwidth=bandwidth)))
    assert chain.observes_ticks

    def sample(k: int, pressure: float) -> Sample:
        return Sample(k * MS, 0.0, 0.0, 0.0, pressure, 2 * pressure, 293.0, 293.0)
    chain.observe(sample(0, 1e5))
    measured = []
    for k in range(1, 101):                                    # a step to 5e5 Pa at once
        chain.observe(sample(k, 5e5))
        measured.append(chain.measure(sample(k, 5e5)))
    expected = [5e5 - 4e5 * math.exp(-2 * math.pi * bandwidth * k * tick) for k in range(1, 101)]
    assert [m.pressure_a for m in measured] == pytest.approx(expected, rel=1e-12)
    assert [m.pressure_b for m in measured] == pytest.approx([2 * e for e in expected],
                                                              rel=1e-12)
    time_constant = 1.0 / (2 * math.pi * bandwidth)            # 63 % after one
    k = round(time_constant / tick)
    assert (measured[k - 1].pressure_a - 1e5) / 4e5 == pytest.approx(0.63, abs=0.02)


def test_sensor_delay_publishes_the_state_of_that_long_ago_with_its_stamp() -> None:
    delay = 0.02                                   # two publish periods
    pairs = run(NodeConfig(sensor_delay=delay, velocity_noise_std=0.0,
                           encoder_counts_per_rev=0, pressure_noise_std=0.0), 0.5)
    truth_by_stamp = {t.stamp_ns: t for _, t in pairs}
    # Nothing is published before a state that old exists.
    assert [s for s, _ in pairs[:2]] == [None, None]
    published = [(s, t) for s, t in pairs if s is not None]
    assert len(published) == len(pairs) - 2
    for sample, truth in published:
        assert truth.stamp_ns - sample.stamp_ns == round(delay * 1e9)
        assert sample == truth_by_stamp[sample.stamp_ns]        # values and stamp


def test_command_delay_is_a_dead_time_of_the_valve_commands() -> None:
    delay = 0.05
    delayed = run(NodeConfig(command_delay=delay), 0.4, at=0.1)
    prompt = run(NodeConfig(), 0.4 - delay, at=0.1)
    # Rest until the command acts, then the same motion, 50 ms later.
    start = delayed[0][0]
    assert all(s.position == start.position and s.pressure_a == start.pressure_a
               for s, _ in delayed[:15])
    assert delayed[16][0].pressure_a > start.pressure_a
    shift = round(delay / 0.01)
    for (late, _), (early, _) in zip(delayed[shift:], prompt):
        assert late.stamp_ns - early.stamp_ns == round(delay * 1e9)
        assert late.position == pytest.approx(early.position, rel=1e-12, abs=1e-12)
        assert late.pressure_a == pytest.approx(early.pressure_a, rel=1e-12)


def test_ground_truth_equals_the_run_without_sensor_models() -> None:
    noisy = NodeConfig(encoder_counts_per_rev=512, velocity_noise_std=1.0,
                       pressure_noise_std=1000.0, pressure_sensor_bandwidth=50.0,
                       sensor_delay=0.004, noise_seed=3)
    ideal = run(NodeConfig(), 0.4)
    measured = run(noisy, 0.4)
    assert [t for _, t in measured] == [s for s, _ in ideal]
    assert [s for s, _ in measured if s is not None] != [s for s, _ in ideal]


@pytest.mark.parametrize('name, value, message', [
    ('velocity_noise_std', -0.1,
     "parameter 'velocity_noise_std' = -0.1: must be a finite number >= 0"),
    ('pressure_noise_std', -1.0,
     "parameter 'pressure_noise_std' = -1.0: must be a finite number >= 0"),
    ('sensor_delay', 0.6,
     f"parameter 'sensor_delay' = 0.6: must be a finite number >= 0 and <= {MAX_DELAY:g}"),
    ('command_delay', 1.0,
     "parameter 'command_delay' = 1.0: must be a finite number >= 0 and <= 0.5"),
    ('encoder_counts_per_rev', -4,
     "parameter 'encoder_counts_per_rev' = -4: must be an integer >= 0"),
    ('noise_seed', 1.5, "parameter 'noise_seed' = 1.5: must be an integer"),
    ('pressure_sensor_bandwidth', math.inf, "parameter 'pressure_sensor_bandwidth' = inf"),
])
def test_bad_sensor_values_are_refused_with_one_line(name: str, value: object,
                                                     message: str) -> None:
    with pytest.raises(ParameterError) as info:
        NodeConfig.from_mapping({name: value})
    assert str(info.value).startswith(message)
    assert '\n' not in str(info.value)
    assert NODE_SPECS[name].read_only
