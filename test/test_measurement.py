"""The measurement stage alone (airmotor_sim.driver.measurement): the ideal measurement is
the truth, the ground truth is kept with a sensor model on, and the output faults."""

from __future__ import annotations

import pytest

from airmotor_sim.driver.faults import FEEDBACK_LOSS, LEAK, SENSOR_FREEZE
from airmotor_sim.driver.measurement import Measurement
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.sensors import Sample, SensorSettings

MS = 1_000_000


def truth(k: int) -> Sample:
    return Sample(k * 10 * MS, 0.1 * k, 1.0 * k, 0.01, 3e5 + k, 2e5, 293.15, 293.15)


def measurement(**config: object) -> Measurement:
    return Measurement(SensorSettings.of(NodeConfig(**config)))


def test_the_settings_are_the_stages_sub_table_of_the_node_config() -> None:
    settings = SensorSettings.of(NodeConfig(encoder_counts_per_rev=512, noise_seed=4))
    assert (settings.encoder_counts_per_rev, settings.noise_seed, settings.on) == (512, 4, True)
    assert not SensorSettings.of(NodeConfig(command_delay=0.01)).on


def test_without_sensor_models_the_truth_is_published_and_no_ground_truth_kept() -> None:
    ideal = measurement()
    state = truth(1)
    assert ideal.publish(state) is state
    assert ideal.take_ground_truth() is None
    assert not ideal.observes_ticks


def test_with_a_sensor_model_the_ground_truth_is_taken_once() -> None:
    noisy = measurement(velocity_noise_std=0.5)
    published = noisy.publish(truth(2))
    assert published.velocity != truth(2).velocity
    assert noisy.take_ground_truth() == truth(2)
    assert noisy.take_ground_truth() is None


def test_feedback_loss_publishes_nothing_and_keeps_the_ground_truth() -> None:
    noisy = measurement(velocity_noise_std=0.5)
    noisy.set_fault(FEEDBACK_LOSS, True)
    assert noisy.publish(truth(1)) is None
    assert noisy.take_ground_truth() == truth(1)
    noisy.set_fault(FEEDBACK_LOSS, False)
    assert noisy.publish(truth(2)) is not None


def test_sensor_freeze_repeats_the_last_measurement_before_it_with_new_stamps() -> None:
    frozen = measurement()
    frozen.publish(truth(1))
    frozen.set_fault(SENSOR_FREEZE, True)
    for k in (2, 3):
        sample = frozen.publish(truth(k))
        assert sample.stamp_ns == truth(k).stamp_ns
        assert (sample.position, sample.pressure_a) == (truth(1).position, truth(1).pressure_a)
    frozen.set_fault(SENSOR_FREEZE, False)
    assert frozen.publish(truth(4)) == truth(4)


def test_a_freeze_before_any_measurement_freezes_the_first_one() -> None:
    frozen = measurement()
    frozen.set_fault(SENSOR_FREEZE, True)
    frozen.publish(truth(1))
    assert frozen.publish(truth(2)).position == truth(1).position


def test_a_fault_of_another_stage_is_refused() -> None:
    with pytest.raises(ValueError, match='leak is not a fault of the measurement'):
        measurement().set_fault(LEAK, True)
