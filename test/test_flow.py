"""Valve flow (3.13)/(3.14): choked and subsonic, continuity, bidirectional, clamping."""

import math

import pytest

from airmotor_sim.physics.flow import FlowFunction, Valve, flow_slope
from airmotor_sim.physics.params import MotorParams

PARAMS = MotorParams()


@pytest.fixture
def f() -> FlowFunction:
    return FlowFunction(1.4, 0.528)


def test_subsonic_coefficient_is_the_papers_c_k(f: FlowFunction) -> None:
    assert f.subsonic_coefficient == pytest.approx(3.864, abs=2e-3)


def test_flow_function_is_continuous_at_critical_ratio(f: FlowFunction) -> None:
    assert f(0.528 - 1e-9) == 1.0
    assert f(0.528 + 1e-9) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize('k, c_r', [(1.4, 0.528), (1.3, 0.546), (1.67, 0.487)])
def test_flow_function_continuous_for_other_gases(k: float, c_r: float) -> None:
    g = FlowFunction(k, c_r)
    assert g(c_r + 1e-10) == pytest.approx(1.0, abs=1e-5)


def test_flow_function_is_monotonic_and_zero_at_equal_pressure(f: FlowFunction) -> None:
    ratios = [i / 10000 for i in range(10001)]
    values = [f(r) for r in ratios]
    assert all(a >= b for a, b in zip(values, values[1:]))
    assert values[-1] == 0.0
    assert values[0] == 1.0


def test_laminar_band_is_linear_and_continuous(f: FlowFunction) -> None:
    edge = PARAMS.laminar_pressure_ratio
    assert f(edge + 1e-12) == pytest.approx(f(edge), rel=1e-6)
    mid = 0.5 * (edge + 1.0)
    assert f(mid) == pytest.approx(0.5 * f(edge), rel=1e-9)
    # Unchanged outside the band: the printed (3.14).
    r = 0.9
    assert f(r) == pytest.approx(
        f.subsonic_coefficient * math.sqrt(r ** (2 / 1.4) - r ** (2.4 / 1.4)), rel=1e-12)


def test_mass_flow_directions_and_zero_at_equal_pressure() -> None:
    valve = Valve(PARAMS, 'a')
    x = 0.002
    assert valve.mass_flow(0.0, 3e5) == 0.0
    assert valve.mass_flow(x, PARAMS.supply_pressure) == 0.0
    assert valve.mass_flow(-x, PARAMS.exhaust_pressure) == 0.0
    assert valve.mass_flow(x, 2e5) > 0            # supply fills the chamber
    assert valve.mass_flow(x, 7e5) < 0            # back-flow into the supply
    assert valve.mass_flow(-x, 3e5) < 0           # the chamber exhausts
    assert valve.mass_flow(-x, 0.9e5) > 0         # exhaust flows back in


def test_choked_flow_matches_3_13_and_ignores_downstream() -> None:
    valve = Valve(PARAMS, 'a')
    x = 0.002
    expected = 0.8 * 0.0404 * 0.003 * x * PARAMS.supply_pressure / math.sqrt(293.0)
    assert valve.mass_flow(x, 1.5e5) == pytest.approx(expected, rel=1e-12)
    assert valve.mass_flow(x, 2.5e5) == pytest.approx(expected, rel=1e-12)


def test_flow_is_antisymmetric_in_the_pressures() -> None:
    """Swapping upstream and downstream reverses the flow through the same opening."""
    supply = Valve(PARAMS.replace(supply_pressure=4e5), 'a')
    exhaust = Valve(PARAMS.replace(exhaust_pressure=2e5, supply_pressure=5e5), 'a')
    forward = supply.mass_flow(0.002, 2e5)        # 4 bar -> 2 bar chamber
    backward = exhaust.mass_flow(-0.002, 4e5)     # 4 bar chamber -> 2 bar exhaust
    assert forward == pytest.approx(-backward, rel=1e-12)


def test_spool_displacement_is_clamped() -> None:
    valve = Valve(PARAMS, 'a')
    limit = PARAMS.max_spool_displacement
    assert valve.mass_flow(10 * limit, 2e5) == valve.mass_flow(limit, 2e5)
    assert valve.mass_flow(-10 * limit, 3e5) == valve.mass_flow(-limit, 3e5)
    assert valve.opening_area(-1.0) == pytest.approx(0.003 * limit)


@pytest.mark.parametrize('spool', [0.002, -0.002, 0.005])
def test_flow_slope_is_the_derivative_of_the_mass_flow(spool: float) -> None:
    """The integrators' step control uses |dw/dP|; check it against finite differences."""
    valve = Valve(PARAMS, 'a')
    for pressure in [0.95e5, 1.05e5, 1.5e5, 2.9e5, 3.3e5, 5.0e5, 5.9e5, 5.9999e5, 6.5e5]:
        h = pressure * 1e-7
        numeric = (valve.mass_flow(spool, pressure + h) - valve.mass_flow(spool, pressure - h)) \
            / (2 * h)
        assert flow_slope(valve.constants, spool, pressure) == pytest.approx(
            abs(numeric), rel=1e-4, abs=1e-14)
    assert flow_slope(valve.constants, 0.0, 2e5) == 0.0
