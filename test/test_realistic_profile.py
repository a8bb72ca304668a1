"""config/motor_realistic.yaml: every option of a real motor on at once, offline, in the
sweep and in motor_node, and the speed controller on it."""

from __future__ import annotations

import csv
import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from node_harness import Probe, diagnostic_values, spin_until
from rclpy.node import Node
from sensor_msgs.msg import Temperature

from airmotor_sim.cli import load_params
from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.evaluation.metrics import mean_speed
from airmotor_sim.evaluation.runners import run_closed_loop
from airmotor_sim.evaluation.scenario import BACKWARD_SPEED, FORWARD_SPEED, STANDARD_SCENARIO
from airmotor_sim.harness.processes import NodeProcess, shipped_config
from airmotor_sim.interfaces import CHAMBER_A_TEMPERATURE, CHAMBER_B_TEMPERATURE
from airmotor_sim.offline.simulate import SolverConfig, simulate, summarize
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

REALISTIC = shipped_config('motor_realistic.yaml')


def _realistic() -> MotorParams:
    return load_params(str(REALISTIC), [])


def test_the_profile_turns_every_option_on() -> None:
    params, paper = _realistic(), MotorParams()
    assert (params.flow_model, params.thermal_model, params.vane_transition) == (
        'iso6358', 'energy', 'conservative')
    for name in ('valve_bandwidth', 'valve_damping', 'valve_dead_band', 'internal_leakage',
                 'external_leakage', 'dead_volume_a', 'dead_volume_b', 'vane_friction',
                 'stribeck_velocity', 'heat_transfer'):
        assert getattr(params, name) > 0.0 == getattr(paper, name), name
    # The paper's geometry.
    for name in ('vanes', 'body_radius', 'eccentricity', 'rotor_radius', 'vane_length',
                 'sealing_angle', 'inertia'):
        assert getattr(params, name) == getattr(paper, name), name


def test_offline_run_is_finite_and_consumes_air_at_stall_and_running() -> None:
    params = _realistic()
    running = summarize(simulate(params, ValveCommand(0.005, -0.005), 1.0,
                                 SolverConfig(max_step=1e-4)))
    held = params.replace(stiction_torque=100.0)
    stalled = summarize(simulate(held, ValveCommand(0.005, -0.005), 1.0,
                                 SolverConfig(max_step=1e-4)))
    assert all(math.isfinite(v) for v in running.values())
    assert running['mean_speed'] > 100.0
    assert stalled['mean_speed'] == 0.0
    assert 0.0 < stalled['air_consumption'] < running['air_consumption']


def test_free_speed_depends_only_weakly_on_the_supply_pressure() -> None:
    # Catalogue behaviour: torque scales with gauge pressure, free speed hardly does.
    def free_speed(supply: float) -> float:
        params = _realistic().replace(supply_pressure=supply)
        return summarize(simulate(params, ValveCommand(0.005, -0.005), 1.5,
                                  SolverConfig(max_step=1e-4)))['mean_speed']

    low, high = free_speed(4e5), free_speed(8e5)
    gauge_ratio = (8e5 - 1.01325e5) / (4e5 - 1.01325e5)
    assert 1.0 < high / low < 0.6 * gauge_ratio


def test_sweep_runs_the_profile(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, '-m', 'airmotor_sim', 'sweep', '--params', str(REALISTIC),
         '--duration', '0.3', '--valve-a', '0.004', '--valve-b', '-0.004', '--vary',
         'supply_pressure=400000,600000', '--output', 'sweep.csv'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with (tmp_path / 'sweep.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 2 and float(rows[1]['mean_speed']) > float(rows[0]['mean_speed']) > 0


def test_speed_controller_reaches_its_setpoints_on_the_profile() -> None:
    run = run_closed_loop(_realistic(), ControllerConfig(), STANDARD_SCENARIO)
    assert mean_speed(run, 0.5, 1.0) == pytest.approx(FORWARD_SPEED, rel=0.01)
    assert mean_speed(run, 5.5, 5.9) == pytest.approx(BACKWARD_SPEED, rel=0.01)


def test_motor_node_runs_the_profile_and_publishes_chamber_temperatures(
        ros_context, executor) -> None:
    motor = NodeProcess('motor_node', ['--params-file', str(REALISTIC)])
    temperatures: dict[str, list[Temperature]] = {CHAMBER_A_TEMPERATURE: [],
                                                  CHAMBER_B_TEMPERATURE: []}
    try:
        probe = Probe(ros_context, executor)
        for topic, received in temperatures.items():
            probe.node.create_subscription(Temperature, topic, received.append, 10)
        probe.wait_for_subscribers(timeout=20.0)
        probe.hold(0.004, -0.004)
        speed = probe.mean_speed(1.0)
        spin_until(executor, lambda: all(len(r) > 20 for r in temperatures.values()), 20.0,
                   'chamber temperatures')
        status = probe.latest_diagnostics(
            lambda s: float(diagnostic_values(s)['velocity [rad/s]']) > 10.0, 10.0,
            'diagnostics of the running motor')
    finally:
        rc, output = motor.stop(signal.SIGINT)
    assert rc == 0, output
    assert speed > 10.0
    for received in temperatures.values():
        celsius = [m.temperature for m in received]
        # Filling from the supply heats the gas, expansion cools it: physical, not kelvins.
        assert all(math.isfinite(t) and -100.0 < t < 150.0 for t in celsius), max(celsius)
        assert received[-1].header.frame_id == '' and received[-1].variance == 0.0
    values = diagnostic_values(status)
    assert 200.0 < float(values['temperature A [K]']) < 320.0


def test_the_paper_motor_has_no_temperature_topics(ros_context, executor) -> None:
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml'))])
    node = Node('watcher', context=ros_context)
    executor.add_node(node)
    try:
        probe = Probe(ros_context, executor)
        probe.wait_for_samples(0.2, timeout=20.0)
        assert node.count_publishers(CHAMBER_A_TEMPERATURE) == 0
        assert node.count_publishers('/joint_states') == 1
    finally:
        rc, output = motor.stop(signal.SIGINT)
    assert rc == 0, output


@pytest.mark.parametrize('vanes', [3, 4, 16])
@pytest.mark.parametrize('transition', ['paper', 'conservative'])
@pytest.mark.parametrize('volumes', ['exact', 'fourier'])
def test_every_option_runs_for_any_vane_count_transition_and_volume_model(
        vanes: int, transition: str, volumes: str) -> None:
    params = _realistic().replace(vanes=vanes, vane_transition=transition,
                                  volume_model=volumes, fourier_harmonics=4)
    result = simulate(params, ValveCommand(0.004, -0.004, 0.2), 0.3,
                      SolverConfig(max_step=1e-4))
    assert all(np.all(np.isfinite(result[name])) for name in result.columns)
    assert result['omega'][-1] > 10.0
    stored = (result['m_a'][-1] + result['m_b'][-1]) - (result['m_a'][0] + result['m_b'][0])
    assert stored == pytest.approx(result['m_supplied'][-1] - result['m_exhausted'][-1],
                                   rel=1e-6, abs=1e-12)
