"""Model and speed loop in one process: the tuned defaults meet the targets for N = 4, 8, 16."""

import math

import numpy as np
import pytest

from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.offline.closed_loop import (
    STANDARD_SCENARIO,
    TARGETS,
    ClosedLoopResult,
    Event,
    Scenario,
    mean_speed,
    measure_standard,
    pitch_average,
    run_closed_loop,
    step_figures,
)
from airmotor_sim.physics.params import MotorParams


@pytest.mark.parametrize('vanes', [4, 8, 16])
def test_tuned_defaults_meet_every_target_without_retuning(vanes: int) -> None:
    run = run_closed_loop(MotorParams(vanes=vanes).validated(), ControllerConfig(),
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
    run = run_closed_loop(MotorParams().validated(), ControllerConfig(), scenario)
    before = np.mean(run.u[(run.t > 0.4) & (run.t < 0.6)])
    after = np.mean(run.u[run.t > 1.0])
    # More opening is needed against the load; the speed comes back to the setpoint.
    assert after > before * 1.05
    assert mean_speed(run, 0.9, 1.2) == pytest.approx(40.0, rel=0.005)
    assert np.all(run.load_torque[run.t >= 0.6] == -1.0)
    assert np.all(np.abs(run.u) <= ControllerConfig().output_limit)


def _synthetic(t: np.ndarray, phi: np.ndarray, vanes: int = 4) -> ClosedLoopResult:
    omega = np.gradient(phi, t)
    zeros = np.zeros_like(t)
    return ClosedLoopResult(t, zeros, zeros, phi, omega, zeros, vanes)


def test_pitch_average_removes_ripple_at_the_vane_frequency() -> None:
    vanes, speed = 4, 40.0
    t = np.arange(0.0, 1.0, 0.005)
    ripple = 4.0 / (vanes * speed) * np.sin(vanes * speed * t)   # +-4 rad/s of speed
    run = _synthetic(t, speed * t + ripple, vanes)
    assert np.ptp(run.omega) > 7.0
    averaged = pitch_average(t, run.phi, 2 * math.pi / (vanes * speed))
    assert np.allclose(averaged[t > 0.05], speed, atol=0.05)
    assert mean_speed(run, 0.2, 0.9) == pytest.approx(speed, rel=1e-4)


def test_step_figures_of_a_known_response() -> None:
    # First-order response with 20 % overshoot-free rise: y = 40 (1 - exp(-t / 0.05)).
    t = np.arange(0.0, 1.0, 0.001)
    tau, target = 0.05, 40.0
    phi = target * (t - tau * (1.0 - np.exp(-t / tau)))
    figures = step_figures(_synthetic(t, phi, vanes=16), 0.0, 1.0, 0.0, target)
    # Within 2 %: t = tau ln 50 plus half the pitch averaging window (~5 ms).
    assert figures.settling_time == pytest.approx(tau * math.log(50) + 0.005, abs=0.004)
    assert figures.overshoot == 0.0
    assert figures.steady_state_error == pytest.approx(0.0, abs=0.01)


def test_scenario_events_must_be_ordered() -> None:
    with pytest.raises(ValueError, match='time order'):
        Scenario(1.0, (Event(0.5, setpoint=1.0), Event(0.2, setpoint=2.0)))
