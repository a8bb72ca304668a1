"""The serialized templates motor_node publishes its outputs with (airmotor_sim.ros.serialized)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import FluidPressure, JointState, Temperature

from airmotor_sim.ros.serialized import MAX_FIELDS, SerializedTemplate

STAMP = ('header.stamp.sec', 'header.stamp.nanosec')


def joint_template(name: str = 'rotor_joint') -> SerializedTemplate:
    return SerializedTemplate(
        JointState(name=[name], position=[0.0], velocity=[0.0], effort=[0.0]),
        (*STAMP, 'position[0]', 'velocity[0]', 'effort[0]'))


@pytest.mark.parametrize('name', ['rotor_joint', 'j', 'a_joint_name_of_odd_length'])
def test_a_packed_joint_state_is_the_message_with_those_values(name: str) -> None:
    template = joint_template(name)
    rng = np.random.default_rng(3)
    for _ in range(50):
        sec, nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
        position, velocity, effort = (float(v) for v in rng.normal(0.0, 1e3, 3))
        packed = template.pack(sec, nanosec, position, velocity, effort)
        expected = JointState(name=[name], position=[position], velocity=[velocity],
                              effort=[effort])
        expected.header.stamp.sec, expected.header.stamp.nanosec = sec, nanosec
        message = deserialize_message(packed, JointState)
        assert message == expected
        assert (message.header.stamp.sec, message.header.stamp.nanosec) == (sec, nanosec)
        assert message.name == [name] and message.header.frame_id == ''
        assert list(message.position) == [position]
        assert list(message.velocity) == [velocity] and list(message.effort) == [effort]


def test_pressure_and_temperature_templates_write_their_fields() -> None:
    pressure = SerializedTemplate(FluidPressure(), (*STAMP, 'fluid_pressure', 'variance'))
    message = deserialize_message(pressure.pack(7, 8, 612_345.5, 250.0), FluidPressure)
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (7, 8)
    assert (message.fluid_pressure, message.variance) == (612_345.5, 250.0)
    temperature = SerializedTemplate(Temperature(variance=0.5), (*STAMP, 'temperature'))
    message = deserialize_message(temperature.pack(1, 2, -12.25), Temperature)
    assert (message.temperature, message.variance) == (-12.25, 0.5)     # variance kept


def test_one_template_packs_any_number_of_messages_independently() -> None:
    template = joint_template()
    first = template.pack(1, 2, 3.0, 4.0, 5.0)
    second = template.pack(6, 7, 8.0, 9.0, 10.0)
    assert deserialize_message(first, JointState).position[0] == 3.0   # not overwritten
    assert deserialize_message(second, JointState).position[0] == 8.0


def test_non_finite_values_are_written_as_they_are() -> None:
    # The runtime never hands out a non-finite sample; the template does not hide one.
    message = deserialize_message(joint_template().pack(0, 0, math.inf, -math.inf, math.nan),
                                  JointState)
    assert message.position[0] == math.inf and message.velocity[0] == -math.inf
    assert math.isnan(message.effort[0])


@pytest.mark.parametrize('fields, error', [
    (['name[0]'], "'name[0]': string is not a fixed-size number"),
    (['header.frame_id'], "'header.frame_id': string is not a fixed-size number"),
    (['position'], "'position': sequence<double> is not a fixed-size number"),
    (['position[1]'], "'position[1]': position has 1 elements in the template"),
    (['header.stamp.sec[0]'], "'header.stamp.sec[0]': sec (int32) is not a sequence or array"),
    (['header[0].stamp.sec'], "'header[0].stamp.sec': only the last step may be indexed"),
    (['velocity_of_light'], "'velocity_of_light': no field 'velocity_of_light' in JointState"),
    (['position[0]'] * (MAX_FIELDS + 1), f'{MAX_FIELDS + 1} fields: a template writes at most'),
])
def test_a_field_it_cannot_write_is_refused_by_name(fields: list[str], error: str) -> None:
    with pytest.raises(ValueError, match=re.escape(error)):
        SerializedTemplate(JointState(name=['j'], position=[0.0]), fields)


def test_the_same_field_twice_cannot_be_located() -> None:
    with pytest.raises(ValueError, match='not found exactly once'):
        SerializedTemplate(FluidPressure(), ['variance', 'variance'])


def test_packing_needs_a_value_per_field() -> None:
    with pytest.raises(TypeError, match='4 values for 5 fields'):
        joint_template().pack(1, 2, 3.0, 4.0)
