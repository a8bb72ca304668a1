"""The hybrid model: conservation laws, vane transitions, stiction, ripple, symmetry."""

import math
import random

import numpy as np
import pytest

from airmotor_sim.offline.simulate import SolverConfig, simulate, summarize
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import (
    M_A,
    M_B,
    M_EXHAUSTED,
    M_SUPPLIED,
    OMEGA,
    P_A,
    P_B,
    PHI,
    SPOOL_A,
    SPOOL_A_RATE,
    SPOOL_B,
    SPOOL_B_RATE,
    AirMotorModel,
    Mode,
    MotorState,
    ValveCommand,
)
from airmotor_sim.physics.params import MotorParams

FRICTIONLESS = dict(stiction_torque=0.0, viscous_friction=0.0)
FORWARD = ValveCommand(0.002, -0.002)


def model_with(**changes) -> AirMotorModel:
    return AirMotorModel(MotorParams(**changes))


def run(model: AirMotorModel, command: ValveCommand, duration: float,
        state: MotorState | None = None, step: float = 1e-3) -> list[MotorState]:
    integrator = FixedStepIntegrator(model)
    states = [state or model.initial_state()]
    for _ in range(int(round(duration / step))):
        states.append(integrator.advance(states[-1], command, step))
    return states


def energy(model: AirMotorModel, state: MotorState) -> float:
    """Internal energy of both chambers plus kinetic energy of the rotor, J."""
    out = model.outputs(state, ValveCommand())
    k = model.params.heat_capacity_ratio
    return ((state.p_a * out.v_a + state.p_b * out.v_b) / (k - 1)
            + 0.5 * model.params.inertia * state.omega ** 2)


def test_rhs_is_energy_consistent() -> None:
    """d/dt of internal energy = enthalpy in at T_s minus shaft power M omega."""
    model = model_with()
    k, rt = 1.4, 287.0 * 293.0
    rng = random.Random(1)
    for _ in range(200):
        phi = rng.uniform(-10, 10)
        a_drives = rng.random() < 0.5
        mode = Mode(model.geometry.sector_of(phi, a_drives), a_drives, False)
        x = (phi, rng.uniform(-80, 80), rng.uniform(1.1e5, 6e5), rng.uniform(1.1e5, 6e5),
             1e-4, 1e-4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        u = ValveCommand(rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005),
                         rng.uniform(-1, 1))
        dx = model.derivatives(x, mode, u)
        v_a, v_b, slope = model.geometry.volumes(phi, mode.sector, a_drives)
        du_dt = (dx[P_A] * v_a + x[P_A] * slope * dx[PHI]
                 + dx[P_B] * v_b - x[P_B] * slope * dx[PHI]) / (k - 1)
        enthalpy_in = k * rt / (k - 1) * (dx[M_A] + dx[M_B])
        shaft_power = (x[P_A] - x[P_B]) * slope * x[OMEGA]
        assert du_dt == pytest.approx(enthalpy_in - shaft_power, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize('vanes', [4, 8, 16])
def test_p_v_k_is_conserved_with_closed_valves_between_switches(vanes: int) -> None:
    model = model_with(vanes=vanes, initial_velocity=20.0, initial_pressure_a=3e5,
                       initial_pressure_b=2e5, **FRICTIONLESS)
    start = model.initial_state()
    low, high = model.geometry.sector_bounds(start.mode.sector, True)
    duration = 0.8 * (high - start.phi) / 20.0   # stay inside the sector
    end = FixedStepIntegrator(model).advance(start, ValveCommand(), duration)
    assert end.mode.sector == start.mode.sector
    assert end.phi > start.phi + 0.1
    out0, out1 = model.outputs(start, ValveCommand()), model.outputs(end, ValveCommand())
    assert end.p_a * out1.v_a ** 1.4 == pytest.approx(start.p_a * out0.v_a ** 1.4, rel=1e-9)
    assert end.p_b * out1.v_b ** 1.4 == pytest.approx(start.p_b * out0.v_b ** 1.4, rel=1e-9)
    assert end.p_a != pytest.approx(start.p_a, rel=1e-3)   # the volumes did change


@pytest.mark.parametrize('vanes', [4, 8, 16])
def test_conservative_transition_conserves_mass_and_energy(vanes: int) -> None:
    model = model_with(vanes=vanes, vane_transition="conservative", initial_velocity=150.0,
                       initial_pressure_a=3e5, initial_pressure_b=1.5e5, **FRICTIONLESS)
    states = run(model, ValveCommand(), 0.3)
    passages = sum(abs(b.mode.sector - a.mode.sector) for a, b in zip(states, states[1:]))
    assert passages >= 5
    e0 = energy(model, states[0])
    for state in states[::20]:
        assert energy(model, state) == pytest.approx(e0, rel=1e-7)
        assert state.x[M_A] + state.x[M_B] == pytest.approx(
            states[0].x[M_A] + states[0].x[M_B], rel=1e-12)


def test_paper_transition_does_not_conserve_energy() -> None:
    model = model_with(vane_transition='paper', initial_velocity=30.0,
                       initial_pressure_a=3e5, initial_pressure_b=1.5e5, **FRICTIONLESS)
    states = run(model, ValveCommand(), 0.3)
    assert energy(model, states[-1]) != pytest.approx(energy(model, states[0]), rel=1e-2)


@pytest.mark.parametrize('transition', ['paper', 'conservative'])
def test_mass_balance_closes_and_masses_stay_bounded(transition: str) -> None:
    """Chamber masses change only through the ports; the jumps move gas between them."""
    model = model_with(vane_transition=transition)
    states = run(model, FORWARD, 2.0)
    x0 = states[0].x
    for state in states[::100]:
        x = state.x
        stored = (x[M_A] + x[M_B]) - (x0[M_A] + x0[M_B])
        assert stored == pytest.approx(x[M_SUPPLIED] - x[M_EXHAUSTED], rel=1e-9, abs=1e-15)
        assert 0 < x[M_A] < 1e-3 and 0 < x[M_B] < 1e-2


@pytest.mark.parametrize('transition', ['paper', 'conservative'])
def test_vane_passage_moves_the_cell_gas(transition: str) -> None:
    model = model_with(vane_transition=transition)
    x = (0.5, 50.0, 5e5, 1.2e5, 1e-4, 2e-5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    before, after = Mode(0, True, False), Mode(1, True, False)
    _, high = model.geometry.sector_bounds(0, True)
    x = (high,) + x[1:]
    y = model.volume_jump(x, before, after)
    v_a0, v_b0, _ = model.geometry.volumes(high, 0, True)
    v_a1, v_b1, _ = model.geometry.volumes(high, 1, True)
    moved = x[M_A] * (v_a0 - v_a1) / v_a0
    assert y[M_A] == pytest.approx(x[M_A] - moved) and y[M_B] == pytest.approx(x[M_B] + moved)
    assert y[P_A] == x[P_A]
    if transition == 'paper':
        assert y[P_B] == x[P_B]               # the moved gas does not show in P_b
    else:
        assert y[P_B] * v_b1 == pytest.approx(x[P_B] * v_b0 + x[P_A] * (v_a0 - v_a1))


def test_conservative_transition_runs_slower_than_paper() -> None:
    speeds = {}
    for transition in ('paper', 'conservative'):
        result = simulate(MotorParams(vane_transition=transition), FORWARD, 0.4)
        speeds[transition] = summarize(result)['mean_speed']
    assert speeds['conservative'] < 0.98 * speeds['paper']


@pytest.mark.parametrize('vanes', [5, 8, 16])
def test_pressure_ripple_at_n_times_rotation_frequency(vanes: int) -> None:
    result = simulate(MotorParams(vanes=vanes), FORWARD, 1.0,
                      SolverConfig(sample_interval=5e-4))
    t, p_a, omega = result['t'], result['p_a'], result['omega']
    steady = t >= 0.3
    spectrum = np.abs(np.fft.rfft(p_a[steady] - p_a[steady].mean()))
    freqs = np.fft.rfftfreq(int(steady.sum()), d=5e-4)
    peak = freqs[np.argmax(spectrum[1:]) + 1]
    rotation = np.mean(omega[steady]) / (2 * math.pi)
    assert peak == pytest.approx(vanes * rotation, abs=freqs[1] * 1.01)


def test_stiction_holds_the_rotor_below_m_c() -> None:
    model = model_with()
    states = run(model, ValveCommand(load_torque=0.45), 0.2)
    assert all(s.mode.stuck and s.phi == 0.0 and s.omega == 0.0 for s in states)


def test_stiction_breaks_away_above_m_c() -> None:
    """The load turns the rotor until the gas spring of the closed chambers holds it."""
    model = model_with()
    for load in (0.55, -0.55):
        states = run(model, ValveCommand(load_torque=load), 0.2)
        assert not states[1].mode.stuck
        assert max(abs(s.omega) for s in states) > 0.1
        assert all(s.omega * load >= 0 for s in states)          # never moves backwards
        assert states[-1].phi * load > 0 and states[-1].mode.stuck
        torque = model.applied_torque(states[-1].x, states[-1].mode, ValveCommand(0, 0, load))
        assert abs(torque) <= 0.5


def test_resting_rotor_is_not_pushed_backwards() -> None:
    """The literal (3.19) (S = 1 at rest) would drive a resting rotor by -M_c."""
    model = model_with()
    states = run(model, ValveCommand(), 0.1)
    assert states[-1].phi == 0.0 and states[-1].mode.stuck


def test_breakaway_happens_when_drive_torque_reaches_m_c() -> None:
    model = model_with()
    command = ValveCommand(0.0002, -0.002)
    states = run(model, command, 0.1, step=1e-4)
    moving = next(i for i, s in enumerate(states) if s.phi != 0.0)
    torque_before = model.applied_torque(states[moving - 1].x, states[moving - 1].mode, command)
    torque_at = model.applied_torque(states[moving].x, states[moving].mode, command)
    assert torque_before <= 0.5 < torque_at + 1e-9
    assert torque_at == pytest.approx(0.5, rel=0.02)


@pytest.mark.parametrize('transition', ['paper', 'conservative'])
def test_rotor_sticks_when_the_valves_close_with_pressure_trapped(transition: str) -> None:
    """Near omega = 0 the Coulomb sign must not flip inside a step (no endless creep)."""
    model = model_with(vane_transition=transition)
    spinning = run(model, FORWARD, 0.3)[-1]
    states = run(model, ValveCommand(), 0.5, spinning)
    assert states[-1].mode.stuck and states[-1].omega == 0.0
    assert abs(model.applied_torque(states[-1].x, states[-1].mode, ValveCommand())) <= 0.5
    assert all(s.phi == states[-1].phi for s in states[-100:])


def test_decelerating_rotor_comes_to_rest_and_sticks() -> None:
    model = model_with(initial_velocity=20.0)
    states = run(model, ValveCommand(), 0.5)
    assert states[-1].mode.stuck and states[-1].omega == 0.0
    stop_angle = states[-1].phi
    assert all(s.phi == stop_angle for s in states[-50:])


@pytest.mark.parametrize('transition', ['paper', 'conservative'])
@pytest.mark.parametrize('vanes', [4, 8])
def test_reverse_run_is_the_forward_run_reflected(transition: str, vanes: int) -> None:
    model = model_with(vanes=vanes, vane_transition=transition)
    forward = run(model, ValveCommand(0.002, -0.002, 0.1), 0.2)
    reverse = run(model, ValveCommand(-0.002, 0.002, -0.1), 0.2)
    assert forward[-1].omega > 30
    for f, r in zip(forward[::10], reverse[::10]):
        assert r.phi == pytest.approx(-f.phi, rel=1e-9, abs=1e-12)
        assert r.omega == pytest.approx(-f.omega, rel=1e-9, abs=1e-9)
        assert r.p_a == pytest.approx(f.p_b, rel=1e-9)
        assert r.p_b == pytest.approx(f.p_a, rel=1e-9)


def test_reversing_the_valves_brakes_and_reverses_the_rotor() -> None:
    model = model_with(vane_transition='conservative')
    states = run(model, FORWARD, 0.2)
    assert states[-1].omega > 30 and states[-1].mode.a_drives
    m_before = states[-1].x[M_A] + states[-1].x[M_B] - states[-1].x[M_SUPPLIED] \
        + states[-1].x[M_EXHAUSTED]
    states = run(model, ValveCommand(-0.002, 0.002), 0.3, states[-1])
    assert states[-1].omega < -30 and not states[-1].mode.a_drives
    m_after = states[-1].x[M_A] + states[-1].x[M_B] - states[-1].x[M_SUPPLIED] \
        + states[-1].x[M_EXHAUSTED]
    assert m_after == pytest.approx(m_before, rel=1e-9)
    assert all(s.is_finite() for s in states)


def test_driving_chamber_stays_when_neither_valve_is_on_supply() -> None:
    model = model_with()
    states = run(model, ValveCommand(-0.002, 0.002), 0.05)
    assert not states[-1].mode.a_drives
    states = run(model, ValveCommand(-0.002, -0.002), 0.05, states[-1])
    assert not states[-1].mode.a_drives
    states = run(model, ValveCommand(0.002, 0.002), 0.05, states[-1])
    assert not states[-1].mode.a_drives


def test_initial_state_uses_exhaust_pressure_by_default() -> None:
    model = model_with(exhaust_pressure=1.2e5)
    state = model.initial_state()
    assert state.p_a == state.p_b == 1.2e5
    assert state.mode.a_drives and state.mode.stuck


def test_a_held_spool_keeps_its_position_and_stops() -> None:
    model = model_with(valve_bandwidth=80.0, valve_damping=0.7)
    state = run(model, ValveCommand(0.002, -0.002), 0.005)[-1]
    assert state.x[SPOOL_A_RATE] != 0.0 and state.x[SPOOL_B_RATE] != 0.0
    held = model.hold_spool(state, 'a')
    assert held.x[SPOOL_A_RATE] == 0.0 and held.x[SPOOL_B_RATE] == state.x[SPOOL_B_RATE]
    assert held.x[:SPOOL_A_RATE] == state.x[:SPOOL_A_RATE]
    assert (held.t, held.mode) == (state.t, state.mode)
    assert model.spool_position(held, 'a') == state.x[SPOOL_A]
    assert model.spool_position(held, 'b') == state.x[SPOOL_B]


def test_a_state_rebased_on_other_parameters_keeps_its_values_and_gets_their_mode() -> None:
    model = model_with()
    moving = run(model, ValveCommand(0.002, -0.002), 0.05)[-1]
    rebased = model_with(stiction_torque=1e3).rebase(moving, ValveCommand())
    assert (rebased.t, rebased.x, rebased.mode) == (moving.t, moving.x, moving.mode)
    rest = model.initial_state()
    assert rest.mode.stuck
    free = model_with(stiction_torque=0.0).rebase(rest, ValveCommand(load_torque=1.0))
    assert (free.t, free.x) == (rest.t, rest.x) and not free.mode.stuck
