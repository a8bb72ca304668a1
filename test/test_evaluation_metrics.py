"""The figures of a closed-loop run on synthetic runs of known response: the pitch
average, the step figures."""

import math

import numpy as np
import pytest

from airmotor_sim.evaluation.metrics import mean_speed, pitch_average, step_figures
from airmotor_sim.evaluation.runners import ClosedLoopResult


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
