"""The position loop cascaded on the speed loop: the law, then the cascade on the model.

The cascade runs as speed_controller runs it (JointCommandFollower -> SpeedLoop at
200 Hz, joint_states at 100 Hz) against the motor model, offline and deterministic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from airmotor_sim.control.joint_command import JointCommandFollower, JointValues
from airmotor_sim.control.position_loop import position_speed_setpoint
from airmotor_sim.control.speed_loop import ControllerConfig, SpeedLoop
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams

CONFIG = ControllerConfig()


def test_the_law_is_a_saturated_gain_with_a_dead_band() -> None:
    assert position_speed_setpoint(1.0, 0.0, CONFIG) == CONFIG.position_gain
    assert position_speed_setpoint(-100.0, 0.0, CONFIG) == -CONFIG.max_position_speed
    assert position_speed_setpoint(0.01, 0.0, CONFIG) == 0.0            # at the tolerance
    assert position_speed_setpoint(0.0101, 0.0, CONFIG) > 0.0
    with pytest.raises(ValueError, match='must be finite'):
        position_speed_setpoint(math.nan, 0.0, CONFIG)


def _target(steps: list[tuple[float, float]], t: float) -> float:
    return [target for start, target in steps if start <= t + 1e-9][-1]


def _run(vanes: int, steps: list[tuple[float, float]], duration: float,
         feedback_lag: int) -> np.ndarray:
    """Rows (t, target, phi, omega) of a run from rest with position commands at 100 Hz.

    ``feedback_lag`` is the age of each joint state, in 5 ms control samples.
    """
    model = AirMotorModel(MotorParams(vanes=vanes))
    integrator = FixedStepIntegrator(model, 1e-4)
    loop, follower = SpeedLoop(CONFIG), JointCommandFollower(CONFIG)
    h = 1.0 / CONFIG.control_rate
    state, history, rows = model.initial_state(), [], []
    for k in range(int(round(duration / h))):
        t = k * h
        target = _target(steps, t)
        history.append((state.phi, state.omega))
        if k % 2 == 0:                 # the plugin's cycle and joint_states, both 100 Hz
            follower.receive(JointValues(position=target), t)
            phi, omega = history[max(0, k - feedback_lag)]
            loop.measure(omega, t)
            follower.measure(JointValues(phi, omega, 0.0), t)
        loop.set_setpoint(follower.speed_setpoint(t), position_loop=True)   # as the node
        out = loop.step(t)
        rows.append((t, target, state.phi, state.omega))
        state = integrator.advance(state, ValveCommand(out.valve_a, out.valve_b, 0.0), h)
    return np.array(rows)


#: A 6 rad step from rest, back by 1 rad, then 0.2 rad forward, 1.5 s each.
STEPS = [(0.0, 6.0), (1.5, 5.0), (3.0, 5.2)]
#: Band and time of settling.
BAND, SETTLING = 0.02, 1.2


@pytest.mark.parametrize('vanes', [4, 8, 16])
@pytest.mark.parametrize('feedback_lag', [0, 4])
def test_position_steps_settle_without_overshoot_and_end_within_the_tolerance(
        vanes: int, feedback_lag: int) -> None:
    rows = _run(vanes, STEPS, 4.5, feedback_lag)
    t, _, phi, _ = rows.T
    for (start, goal), end in zip(STEPS, [s for s, _ in STEPS[1:]] + [4.5]):
        window = (t >= start) & (t < end)
        error = phi[window] - goal
        outside = np.nonzero(np.abs(error) > BAND)[0]
        settled = t[window][outside[-1] + 1] - start if len(outside) else 0.0
        assert settled <= SETTLING, (start, settled)
        direction = math.copysign(1.0, goal - phi[window][0])
        assert np.max(error * direction) <= BAND                    # no overshoot
        # Near the target the rotor may creep (stuck just outside the tolerance, the
        # speed loop's integral breaks it away again), but never back past the target:
        # no hunting.
        assert abs(error[-1]) <= CONFIG.position_tolerance + 1e-3
