"""Model and speed loop in one process: the tuned defaults meet the targets for N = 4, 8,
16; a load step is rejected."""

import numpy as np
import pytest

from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.evaluation.metrics import mean_speed, measure_standard
from airmotor_sim.evaluation.runners import run_closed_loop
from airmotor_sim.evaluation.scenario import STANDARD_SCENARIO, TARGETS, Event, Scenario
from airmotor_sim.physics.params import MotorParams


@pytest.mark.parametrize('vanes', [4, 8, 16])
def test_tuned_defaults_meet_every_target_without_retuning(vanes: int) -> None:
    run = run_closed_loop(MotorParams(vanes=vanes), ControllerConfig(),
                          STANDARD_SCENARIO)
    figures = measure_standard(run)
    for step in (figures.forward, figures.backward):
        assert step.settling_time <= TARGETS['settling_time']
        assert step.overshoot <= TARGETS['overshoot']
        assert abs(step.steady_state_error) <= TARGETS['steady_state_error']
    assert figures.forward_recovery <= TARGETS['recovery_time']
    assert figures.backward_recovery <= TARGETS['recovery_time']
    assert figures.rest.peak_speed <= TARGETS['rest_speed']
    assert figures.rest.breakaways == TARGETS['rest_breakaways']
    # The stop from 40 rad/s (load off at the same time) ends at rest without passing
    # zero: before the speed loop's stop rules the rotor reversed by 4-7 rad/s here.
    stopping = (run.t >= 1.6) & (run.t < 2.1)
    assert run.omega[stopping].min() >= 0.0
    assert run.omega[run.t >= 2.1][0] == 0.0


def test_load_step_is_rejected_by_the_integral_and_load_is_applied() -> None:
    scenario = Scenario(1.2, (Event(0.0, setpoint=40.0), Event(0.6, load_torque=-1.0)))
    run = run_closed_loop(MotorParams(), ControllerConfig(), scenario)
    before = np.mean(run.u[(run.t > 0.4) & (run.t < 0.6)])
    after = np.mean(run.u[run.t > 1.0])
    # More opening is needed against the load; the speed comes back to the setpoint.
    assert after > before * 1.05
    assert mean_speed(run, 0.9, 1.2) == pytest.approx(40.0, rel=0.005)
    assert np.all(run.load_torque[run.t >= 0.6] == -1.0)
    assert np.all(np.abs(run.u) <= ControllerConfig().output_limit)
