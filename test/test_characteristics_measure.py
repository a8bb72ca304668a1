"""Catalogue characteristics (issue 17): operating points against the offline simulator,
stall and free-speed detection, the starting torque against the static torque over one
pitch, the datasheet figures, and ``python -m airmotor_sim characteristics`` refusing
bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from airmotor_sim.characteristics.measure import (
    OperatingPoint,
    isentropic_power,
    max_power_point,
    measure_characteristics,
    rated_figures,
)
from airmotor_sim.characteristics.steady import RUNNING, STALLED, Settling
from airmotor_sim.cli import load_params, main
from airmotor_sim.harness.processes import shipped_config
from airmotor_sim.offline.simulate import simulate
from airmotor_sim.physics.geometry import ChamberGeometry
from airmotor_sim.physics.model import ValveCommand

REALISTIC = str(shipped_config('motor_realistic.yaml'))
PAPER = str(shipped_config('motor.yaml'))


@pytest.fixture(scope='module')
def realistic_curve():
    """The realistic profile at its 6 bar, five load points (0, 1/4, ..., stall)."""
    params = load_params(REALISTIC, [])
    return measure_characteristics(params, points=5)[0]


def _whole_revolution_means(params, load: float, duration: float) -> tuple[float, float]:
    """Mean speed and supply flow over the last 10 whole revolutions of a run from rest,
    computed here from the samples, independently of the module."""
    x = params.max_spool_displacement
    run = simulate(params, ValveCommand(x, -x, -load), duration)
    t, phi, supplied = run['t'], run['phi'], run['m_supplied']
    start_angle = phi[-1] - 10 * 2 * math.pi
    t_start = np.interp(start_angle, phi, t)
    return (10 * 2 * math.pi / (t[-1] - t_start),
            (supplied[-1] - np.interp(t_start, t, supplied)) / (t[-1] - t_start))


@pytest.mark.parametrize('index', [0, 1, 2])
def test_points_are_the_steady_state_of_the_offline_simulator(realistic_curve,
                                                              index: int) -> None:
    # Each point starts near its expected state; a run from rest with the same load
    # reaches the same steady state (these loads are below the starting torque).
    point = realistic_curve.points[index]
    assert point.status == RUNNING and point.load_fraction == pytest.approx(index / 4)
    speed, air = _whole_revolution_means(realistic_curve.params, point.torque, 3.0)
    assert point.speed == pytest.approx(speed, rel=2e-3)
    assert point.air_consumption == pytest.approx(air, rel=5e-3)
    assert point.power == point.torque * point.speed


def test_free_speed_and_stall_are_detected(realistic_curve) -> None:
    points, summary = realistic_curve.points, realistic_curve.summary
    assert points[0].torque == 0.0 and summary.free_speed == points[0].speed > 100.0
    stall = points[-1]
    # At the stall torque the rotor comes to rest and stays there, consuming the leakage.
    assert stall.status == STALLED and stall.speed == 0.0 and stall.revolutions == 0
    assert stall.torque == pytest.approx(summary.stall_torque)
    assert 0.0 < stall.air_consumption < points[0].air_consumption
    # Speed falls and torque rises along the curve.
    speeds = [p.speed for p in points]
    assert speeds == sorted(speeds, reverse=True)


def test_a_rotor_rocking_at_the_stall_torque_is_stalled() -> None:
    # At 7 bar gauge the realistic profile's rotor, braked by its stall torque, rocks
    # about an angle for good (the Stribeck friction falls with speed: negative damping
    # against the gas spring of the chambers) without turning: stalled, not unsettled.
    params = load_params(REALISTIC, ['supply_pressure=801325.0'])
    stall = measure_characteristics(params, points=3)[0].points[-1]
    assert stall.status == STALLED and stall.speed == 0.0
    assert stall.duration < Settling().longest_duration


def test_a_motor_that_cannot_turn_has_no_curve() -> None:
    params = load_params(REALISTIC, ['stiction_torque=50.0'])
    curve = measure_characteristics(params, points=3)[0]
    assert [p.status for p in curve.points] == [STALLED]
    assert math.isnan(curve.summary.max_power) and curve.summary.free_speed == 0.0


@pytest.mark.parametrize('params_file', [PAPER, REALISTIC])
def test_starting_torque_is_the_static_torque_over_one_pitch(params_file: str) -> None:
    params = load_params(params_file, [])
    starting = measure_characteristics(params, points=3, angles=24)[0].starting
    geometry = ChamberGeometry(params)
    pitch = 2 * math.pi / params.vanes
    low, high = geometry.sector_bounds(0, True)
    assert starting.angles[0] == low and starting.angles[-1] < high
    assert np.allclose(np.diff(starting.angles), pitch / 24)
    slopes = np.array([geometry.volumes(a, 0, True)[2] for a in starting.angles])
    static = (starting.p_a - starting.p_b) * slopes
    assert np.allclose(starting.torques, static, rtol=1e-9)
    # The pressures the held rotor reaches: supply and exhaust without leakage; with
    # it, the supply flow is the leakage out of chamber A.
    p_a, p_b = np.mean(starting.p_a), np.mean(starting.p_b)
    if params.internal_leakage == 0.0:
        assert p_a == pytest.approx(params.supply_pressure, rel=1e-4)
        assert p_b == pytest.approx(params.exhaust_pressure, rel=1e-4)
        assert starting.air_consumption == pytest.approx(0.0, abs=1e-7)
    else:
        leakage = (params.internal_leakage * (p_a - p_b)
                   + params.external_leakage * (p_a - params.exhaust_pressure))
        assert starting.air_consumption == pytest.approx(leakage, rel=1e-2)
    # Minimum and mean against the static torque over the whole pitch.
    fine = np.linspace(low, high, 4001)[:-1]
    torque = (p_a - p_b) * np.array([geometry.volumes(a, 0, True)[2] for a in fine])
    assert starting.minimum == pytest.approx(torque.min(), rel=1e-3)
    mean_slope = (geometry.volumes(high - 1e-12, 0, True)[0]
                  - geometry.volumes(low, 0, True)[0]) / pitch
    assert starting.mean == pytest.approx((p_a - p_b) * mean_slope, rel=5e-3)


def test_max_power_is_the_vertex_of_the_power_parabola() -> None:
    # Torque against speed linear (free speed 100 rad/s, stall 4 N m): P = M (100 - 25 M)
    # peaks at M = 2 N m, 50 rad/s, 100 W, wherever the three points lie around it.
    def point(torque: float) -> OperatingPoint:
        return OperatingPoint(torque / 4, torque, RUNNING, 100.0 - 25.0 * torque,
                              1e-3 * (100.0 - 25.0 * torque), 0.0, 0.0, 1, 1.0)
    power, speed, torque, air = max_power_point([point(m) for m in (0.0, 1.3, 2.2, 3.0)])
    assert (power, speed, torque, air) == pytest.approx((100.0, 50.0, 2.0, 0.05))
    # Without a running neighbour on each side: the best point itself.
    edge = [point(1.3), point(2.2)]
    assert max_power_point(edge)[2] == 2.2


def test_efficiency_is_over_the_isentropic_expansion_power(realistic_curve) -> None:
    params, summary = realistic_curve.params, realistic_curve.summary
    expansion = 1e-2 * 1004.5 * params.supply_temperature * (
        1 - (params.exhaust_pressure / params.supply_pressure) ** (0.4 / 1.4))
    assert isentropic_power(params, 1e-2) == pytest.approx(expansion)
    assert summary.efficiency_at_max_power == pytest.approx(
        summary.max_power / isentropic_power(params, summary.air_at_max_power))
    assert 0.1 < summary.efficiency_at_max_power < 0.5


def test_rated_figures_are_those_of_the_full_curve(realistic_curve) -> None:
    summaries, best = rated_figures([realistic_curve.params],
                                    realistic_curve.params.max_spool_displacement, [1],
                                    points=5)
    assert summaries[0] == realistic_curve.summary and best == [2]


@pytest.mark.parametrize('args, message', [
    (['--points', '2'], "'--points' = 2: must be an integer >= 3"),
    (['--opening', '0.01'], "'--opening' = 0.01: must be > valve_dead_band"),
    (['--supply-pressure', '90000'], "'supply_pressure' = 90000.0: must be > exhaust_pressure"),
    (['--set', 'vanes=2'], "'vanes' = 2: must be an integer >= 3"),
])
def test_characteristics_bad_input_is_one_error_line(tmp_path: Path, capsys, args: list,
                                                     message: str) -> None:
    assert main(['characteristics', '--output', str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and message in err[0]
