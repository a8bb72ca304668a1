"""The standard controller benchmark: the figures of each phase, the command line, the
speed loop's feedforward and reference rate limit, and the defaults on the profile."""

from __future__ import annotations

import csv
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from airmotor_sim.cli import load_params, main
from airmotor_sim.config_schema import read_params_file
from airmotor_sim.control.pid import PID
from airmotor_sim.control.speed_loop import ControllerConfig, SpeedLoop
from airmotor_sim.driver.node_config import NODE_SPECS, NodeConfig
from airmotor_sim.evaluation.controller_benchmark import (
    BENCHMARK_SCENARIO,
    COLUMNS,
    PHASES,
    Phase,
    benchmark_figures,
    phase_figures,
)
from airmotor_sim.evaluation.runners import (
    DDS_LATE_LATENCY,
    ClosedLoopResult,
    LoopLatency,
    run_driver_loop,
)
from airmotor_sim.evaluation.scenario import Event, Scenario
from airmotor_sim.harness.processes import shipped_config


def _first_order(tau: float, step: float, vanes: int = 1000) -> ClosedLoopResult:
    """A speed that follows a step at t = 0 to ``step`` with time constant ``tau``."""
    t = np.arange(0.0, 1.0, 0.001)
    omega = step * (1.0 - np.exp(-t / tau))
    phi = np.concatenate(([0.0], np.cumsum((omega[1:] + omega[:-1]) / 2 * 0.001)))
    air = 1e-3 * t                                        # 1 g/s
    zeros = np.zeros_like(t)
    return ClosedLoopResult(t, zeros, zeros, phi, omega, zeros, vanes, air_supplied=air)


def test_phase_figures_of_a_known_response() -> None:
    tau = 0.05
    figures = phase_figures(_first_order(tau, 40.0), Phase('step', 0.0, 1.0, 0.0, 40.0))
    # Rise 10 % -> 90 %: tau ln 9; settled to 2 %: tau ln 50 (the pitch average of a
    # 1000-vane motor is the speed itself, to within a few ms).
    assert figures.rise_time == pytest.approx(tau * math.log(9.0), abs=0.003)
    assert figures.settling_time == pytest.approx(tau * math.log(50.0), abs=0.003)
    assert figures.overshoot == 0.0
    assert figures.steady_error == pytest.approx(0.0, abs=1e-3)
    # IAE of a first-order step: step * tau; ITAE: step * tau^2.
    assert figures.iae == pytest.approx(40.0 * tau, rel=0.03)
    assert figures.itae == pytest.approx(40.0 * tau ** 2, rel=0.05)
    assert figures.air_used == pytest.approx(1.0 - 0.001, rel=1e-6)
    assert figures.meets_targets
    slow = phase_figures(_first_order(0.1, 40.0), Phase('step', 0.0, 1.0, 0.0, 40.0))
    assert slow.settling_time > 0.3 and not slow.meets_targets


def _realistic(sensors: bool = True) -> tuple:
    params = load_params(str(shipped_config('motor_realistic.yaml')), [])
    values = read_params_file(shipped_config('sensors_realistic.yaml')) if sensors else {}
    return params, NodeConfig.from_mapping({k: v for k, v in values.items() if k in NODE_SPECS})


def test_the_benchmark_is_deterministic_and_gives_every_figure_of_every_phase() -> None:
    params, node = _realistic()
    first = run_driver_loop(params, node, ControllerConfig(), BENCHMARK_SCENARIO)
    again = run_driver_loop(params, node, ControllerConfig(), BENCHMARK_SCENARIO)
    assert np.array_equal(first.phi, again.phi)
    assert np.array_equal(first.measured, again.measured, equal_nan=True)   # nan: none yet
    assert not np.array_equal(first.measured, first.omega)     # the sensors are on
    figures = benchmark_figures(first)
    assert [f.phase for f in figures] == list(PHASES)
    for f in figures:
        assert all(math.isfinite(v) for v in (f.overshoot, f.steady_error, f.iae, f.itae,
                                              f.air_used))
        assert f.air_used > 0.0 and f.iae > 0.0
        assert math.isfinite(f.rise_time) == f.phase.is_step
    # The supply drop is applied: the motor draws less air at the same speed and load.
    load, supply = figures[2], figures[3]
    assert supply.air_used / 0.8 < load.air_used / 0.6


@pytest.mark.parametrize('sensors', [True, False])
@pytest.mark.parametrize('motor', ['motor_realistic.yaml', 'motor.yaml'])
def test_the_defaults_meet_the_targets_on_the_profile(motor: str, sensors: bool) -> None:
    params, node = _realistic(sensors)
    if motor == 'motor.yaml':                   # the paper's motor: valves without overlap
        params = load_params(str(shipped_config(motor)), [])
    figures = benchmark_figures(run_driver_loop(params, node, ControllerConfig(),
                                                BENCHMARK_SCENARIO))
    for f in figures:
        if f.phase.is_step:
            assert f.meets_targets, f
            assert abs(f.steady_error) < 0.5, f


def test_the_command_line_prints_and_writes_the_figures(tmp_path: Path, capsys) -> None:
    output = tmp_path / 'figures.csv'
    assert main(['benchmark-controller', '--output', str(output)]) == 0
    printed = capsys.readouterr().out
    assert 'motor_realistic.yaml, sensor models of sensors_realistic.yaml:' in printed
    assert 'ideal sensors (every sensor model off)' in printed
    for phase in PHASES:
        assert printed.count(phase.name) == 2
    with output.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ['case', *COLUMNS] and len(rows) == 1 + 2 * len(PHASES)
    assert main(['benchmark-controller', '--sensors', str(tmp_path / 'missing.yaml')]) == 2


def test_without_feedforward_rate_limit_and_a_stop_the_loop_is_the_plain_pid() -> None:
    config = ControllerConfig(feedforward_gain=0.0, dead_band_compensation=0.0,
                              setpoint_rate_limit=0.0, initial_setpoint=30.0)
    loop, pid = SpeedLoop(config), PID(config.gains())
    for k in range(20):                                   # the plain PID, bit for bit
        loop.measure(0.5 * k, k * 0.005)
        assert loop.step(k * 0.005).u == pid.update(30.0, 0.5 * k)


def test_feedforward_and_rate_limit_act_as_documented() -> None:
    tuned = ControllerConfig().replace(feedforward_gain=2e-5, dead_band_compensation=1e-4,
                                       dead_band_compensation_speed=5.0,
                                       setpoint_rate_limit=400.0)
    loop = SpeedLoop(tuned)
    assert loop.feedforward(40.0) == pytest.approx(2e-5 * 40.0 + 1e-4)
    assert loop.feedforward(-2.5) == pytest.approx(-2e-5 * 2.5 - 0.5e-4)    # fading
    assert loop.feedforward(0.0) == 0.0
    loop.set_setpoint(40.0, position_loop=True)            # a position loop's setpoint
    assert loop.feedforward(40.0) == pytest.approx(2e-5 * 40.0)
    loop.set_setpoint(40.0)
    references = []
    for k in range(30):
        loop.measure(0.0, k * 0.005)
        loop.step(k * 0.005)
        references.append(loop.reference)
    assert references[:3] == pytest.approx([2.0, 4.0, 6.0])      # 400 rad/s^2 at 200 Hz
    assert references[-1] == 40.0


def test_the_latency_of_the_dds_loop_moves_the_samples_and_worsens_the_defaults() -> None:
    params, node = _realistic()
    config = ControllerConfig()
    in_process = run_driver_loop(params, node, config, BENCHMARK_SCENARIO)
    assert np.array_equal(in_process.t[:3], [0.0, 0.005, 0.01])
    # The controller samples 2.2 ms after the publications: in the ticks at 2, 7, ... ms.
    phased = run_driver_loop(params, node, config, BENCHMARK_SCENARIO,
                             LoopLatency(timer_phase=0.0022))
    assert np.allclose(phased.t[:3], [0.002, 0.007, 0.012])
    late = benchmark_figures(run_driver_loop(params, node, config, BENCHMARK_SCENARIO,
                                             replace(DDS_LATE_LATENCY, timer_phase=0.0002)))
    one = benchmark_figures(in_process)
    assert late[0].overshoot > one[0].overshoot + 5.0     # issue 29: 15-20 % over DDS
    with pytest.raises(ValueError, match='must be finite and >= 0'):
        LoopLatency(command_delivery=-0.001)


def test_a_command_delivered_late_acts_late() -> None:
    """Open loop through the controller's feedforward: a setpoint step's first opening
    reaches the motor ``command_delivery`` later (to the physics tick)."""
    params, node = _realistic(sensors=False)
    config = ControllerConfig(kp=0.0, ki=0.0, kd=0.0, setpoint_rate_limit=0.0)
    scenario = Scenario(0.2, (Event(0.0, setpoint=40.0),))
    moved = []
    for delivery in (0.0, 0.01):
        run = run_driver_loop(params, node, config, scenario,
                              LoopLatency(command_delivery=delivery))
        moved.append(run.t[np.argmax(np.abs(run.omega) > 1e-3)])
    assert 0.009 <= moved[1] - moved[0] <= 0.011
