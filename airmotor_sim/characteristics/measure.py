"""Catalogue-style characteristics: torque, power and air consumption against speed.

The model is measured the way a motor is on a test stand (docs/characteristics.md):

- **Operating points.** Valve A at the opening on supply, valve B on exhaust, a constant
  load torque braking the rotor. The load points are fractions 0, 1/(K-1), ..., 1 of the
  stall torque of that supply pressure, so that a curve spans free speed to stall. Each
  point is simulated by the batch API until its speed has settled: the mean speed over
  whole revolutions at the end of the run differs from the mean over as many
  revolutions just before by at most ``Settling.tolerance``; a run that has not settled
  is repeated with twice the simulated time. A point whose rotor stays within one vane
  pitch over the last half of its run (at rest, or rocking about an angle) is *stalled*.
  A loaded point starts near its
  expected state (speed and chamber pressures interpolated between the free-speed run
  and the held rotor), as a motor braked down from running does: started from rest, a
  motor loaded above its minimum starting torque would never turn.
- **Starting torque.** The rotor held (stiction far above any torque) at angles
  spread over one vane pitch, valves as above: once the chamber pressures have settled,
  the static torque (P_a - P_b) dV_a/dphi at each angle. Its minimum is what catalogues
  call the minimum starting torque, its mean the torque at standstill averaged over the
  rotor position. The supply flow with the rotor held is the air consumption at
  standstill (the leakage).
- **Stall torque.** The torque at zero speed of the torque-speed curve: the mean static
  torque less the dry friction as the speed tends to zero (``stiction_torque`` with the
  Stribeck effect, the Coulomb level ``coulomb_ratio * stiction_torque`` without it).
- **Air consumption.** The mean mass flow drawn from the supply, also as a normal
  volume flow at the ANR reference atmosphere (20 C, 1.01325 bar).
- **Efficiency.** Shaft power over the isentropic expansion power of the air consumed:
  ``mdot c_p T_s (1 - (P_e/P_s)^((k-1)/k))``, the power of that air expanding
  reversibly and adiabatically from the supply pressure and temperature to the exhaust
  pressure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from airmotor_sim.characteristics.steady import (
    RUNNING,
    STALLED,
    HeldState,
    Progress,
    RunCounter,
    Settling,
    SteadyState,
    held_state,
    run_until_settled,
    steady_state,
)
from airmotor_sim.config_schema import ParameterError
from airmotor_sim.offline.batch import Case
from airmotor_sim.offline.simulate import SimulationResult, SolverConfig
from airmotor_sim.physics.friction import friction_constants, sliding_torque
from airmotor_sim.physics.geometry import ChamberGeometry
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: A stiction torque that holds the rotor against any gas torque: the largest the
#: parameter allows (N m), thousands of times a vane motor's stall torque.
HOLDING_TORQUE = PARAM_SPECS['stiction_torque'].high


@dataclass(frozen=True)
class OperatingPoint:
    """One steady operating point of a motor.

    Attributes
    ----------
    load_fraction : float
        Load torque as a fraction of the stall torque.
    torque : float
        Torque the motor delivers against the load in N m (the braking load, >= 0).
    status : str
        RUNNING, STALLED or UNSETTLED.
    speed : float
        Mean speed over the last whole revolutions in rad/s (0 when stalled).
    air_consumption : float
        Mean mass flow drawn from the supply over the same window in kg/s.
    p_a, p_b : float
        Mean chamber pressures over the window in Pa.
    revolutions : int
        Revolutions in the averaging window (0 when stalled).
    duration : float
        Simulated time of the run in s.
    """

    load_fraction: float
    torque: float
    status: str
    speed: float
    air_consumption: float
    p_a: float
    p_b: float
    revolutions: int
    duration: float

    @property
    def power(self) -> float:
        """Shaft power torque x speed in W."""
        return self.torque * self.speed


@dataclass(frozen=True)
class StartingTorque:
    """The static torque with the rotor held at angles over one vane pitch.

    Attributes
    ----------
    angles : numpy.ndarray
        Rotor angles in rad, from a vane passage on over one pitch 2 pi / N.
    torques : numpy.ndarray
        Static torque (P_a - P_b) dV_a/dphi at each angle once the pressures settled, N m.
    p_a, p_b : numpy.ndarray
        The settled chamber pressures at each angle in Pa.
    air_consumption : float
        Mean supply mass flow with the rotor held (leakage) in kg/s.
    settled : bool
        True if every held run's torque settled within the tolerance.
    """

    angles: np.ndarray
    torques: np.ndarray
    p_a: np.ndarray
    p_b: np.ndarray
    air_consumption: float
    settled: bool

    @property
    def minimum(self) -> float:
        """Minimum starting torque over the pitch in N m."""
        return float(np.min(self.torques))

    @property
    def mean(self) -> float:
        """Mean static torque over the pitch in N m."""
        return float(np.mean(self.torques))


@dataclass(frozen=True)
class Summary:
    """The figures of a datasheet at one supply pressure (NaN where there are none).

    Attributes
    ----------
    supply_pressure, exhaust_pressure : float
        Absolute pressures in Pa.
    free_speed : float
        Mean speed without load in rad/s (0 if the motor does not run).
    stall_torque : float
        Mean static torque less the dry friction at zero speed, N m.
    starting_torque_min, starting_torque_mean : float
        Minimum and mean static torque over one pitch, N m.
    max_power, speed_at_max_power, torque_at_max_power : float
        The maximum of the power curve (a parabola through the three highest points) in
        W, and the speed (rad/s) and torque (N m) at it.
    air_at_max_power, air_at_free_speed, air_at_standstill : float
        Supply mass flows in kg/s.
    efficiency_at_max_power : float
        Shaft power over the isentropic expansion power of the air consumed, there.
    """

    supply_pressure: float
    exhaust_pressure: float
    free_speed: float
    stall_torque: float
    starting_torque_min: float
    starting_torque_mean: float
    max_power: float
    speed_at_max_power: float
    torque_at_max_power: float
    air_at_max_power: float
    air_at_free_speed: float
    air_at_standstill: float
    efficiency_at_max_power: float


@dataclass(frozen=True)
class Characteristic:
    """The measured characteristic of a motor at one supply pressure.

    Attributes
    ----------
    params : MotorParams
        The parameters, with this supply pressure.
    opening : float
        Spool displacement of both valves in m (A on supply, B on exhaust).
    starting : StartingTorque
        The held-rotor measurement.
    points : list of OperatingPoint
        The operating points by increasing load, the free-speed point first.
    summary : Summary
        The figures of a datasheet.
    """

    params: MotorParams
    opening: float
    starting: StartingTorque
    points: list[OperatingPoint]
    summary: Summary


def isentropic_power(params: MotorParams, mass_flow: float) -> float:
    """Return the isentropic expansion power of a mass flow in W.

    Parameters
    ----------
    params : MotorParams
        Supply pressure and temperature, exhaust pressure, k and R.
    mass_flow : float
        Mass flow in kg/s.

    Returns
    -------
    float
        mdot c_p T_s (1 - (P_e/P_s)^((k-1)/k)), c_p = k R / (k - 1): the power of the
        air expanding reversibly and adiabatically from supply to exhaust pressure.
    """
    k = params.heat_capacity_ratio
    c_p = k * params.gas_constant / (k - 1.0)
    ratio = params.exhaust_pressure / params.supply_pressure
    return mass_flow * c_p * params.supply_temperature * (1.0 - ratio ** ((k - 1.0) / k))


def efficiency(params: MotorParams, power: float, mass_flow: float) -> float:
    """Return shaft power over the isentropic expansion power of the air (0 at no power)."""
    if power <= 0.0:
        return 0.0
    return power / isentropic_power(params, mass_flow)


def zero_speed_friction(params: MotorParams) -> float:
    """Return the dry friction torque as the speed tends to zero from above, N m."""
    return float(sliding_torque(friction_constants(params), 0.0, 1.0))


def _operating_point(fraction: float, torque: float,
                     measured: tuple[SteadyState, float]) -> OperatingPoint:
    state, duration = measured
    return OperatingPoint(fraction, torque, state.status, state.speed,
                          state.air_consumption, state.p_a, state.p_b, state.revolutions,
                          duration)


def _pitch_angles(params: MotorParams, angles: int) -> np.ndarray:
    """Return ``angles`` rotor angles over one pitch from a vane passage (A driving)."""
    pitch = 2.0 * math.pi / params.vanes
    low = ChamberGeometry(params).sector_bounds(0, True)[0]
    return low + pitch * np.arange(angles) / angles


def _free_and_held(params_list: Sequence[MotorParams], opening: float, angles: int,
                   settling: Settling, solver: SolverConfig, workers: int | None,
                   counter: RunCounter) -> list[tuple[OperatingPoint, StartingTorque]]:
    """Run the free-speed point from rest and the held rotor at the pitch angles."""
    command = ValveCommand(opening, -opening, 0.0)
    cases, durations, angle_sets = [], [], []
    for params in params_list:
        cases.append(Case(params, command))
        durations.append(settling.first_duration)
        pitch_angles = _pitch_angles(params, angles)
        angle_sets.append(pitch_angles)
        for angle in pitch_angles:
            held = params.replace(stiction_torque=HOLDING_TORQUE, initial_angle=float(angle),
                                  initial_velocity=0.0,
                                  initial_pressure_a=params.supply_pressure,
                                  initial_pressure_b=params.exhaust_pressure)
            cases.append(Case(held, command))
            durations.append(settling.held_duration)

    def measure(result: SimulationResult) -> SteadyState | HeldState:
        if result.params.stiction_torque == HOLDING_TORQUE:
            return held_state(result, settling)
        return steady_state(result, settling)

    measured = run_until_settled(cases, durations, measure, settling, solver, workers,
                                  counter)
    out = []
    per_params = 1 + angles
    for n in range(len(params_list)):
        block = measured[n * per_params:(n + 1) * per_params]
        free = _operating_point(0.0, 0.0, block[0])
        held = [m for m, _ in block[1:]]
        starting = StartingTorque(
            angles=angle_sets[n], torques=np.array([h.torque for h in held]),
            p_a=np.array([h.p_a for h in held]), p_b=np.array([h.p_b for h in held]),
            air_consumption=float(np.mean([h.air_consumption for h in held])),
            settled=all(h.status == STALLED for h in held))
        out.append((free, starting))
    return out


def stall_torque(params: MotorParams, starting: StartingTorque) -> float:
    """Return the stall torque: mean static torque less the zero-speed dry friction, N m."""
    return starting.mean - zero_speed_friction(params)


def _loaded_points(params_list: Sequence[MotorParams], opening: float,
                   bases: Sequence[tuple[OperatingPoint, StartingTorque]],
                   fractions: Sequence[Sequence[float]], settling: Settling,
                   solver: SolverConfig, workers: int | None,
                   counter: RunCounter) -> list[list[OperatingPoint]]:
    """Run the loaded points of each motor, each started near its expected state."""
    cases, durations, where = [], [], []
    for n, (params, (free, starting), wanted) in enumerate(zip(params_list, bases,
                                                               fractions)):
        stall = stall_torque(params, starting)
        free_speed = free.speed if free.status != STALLED else 0.0
        for fraction in wanted:
            load = fraction * stall
            # Expected state: linear between free speed and the held rotor.
            speed = max(free_speed * (1.0 - fraction), 0.0)
            p_a = free.p_a + fraction * (float(np.mean(starting.p_a)) - free.p_a)
            p_b = free.p_b + fraction * (float(np.mean(starting.p_b)) - free.p_b)
            start = params.replace(initial_velocity=speed, initial_pressure_a=p_a,
                                   initial_pressure_b=p_b)
            cases.append(Case(start, ValveCommand(opening, -opening, -load)))
            slowest = max(speed, 0.05 * free_speed, 1e-3)
            revolution = 2.0 * math.pi / slowest
            settle = max(0.2, 10.0 * params.inertia * free_speed / max(stall, 1e-9))
            durations.append(min(settle + 2.0 * (max(settling.window, revolution)
                                                  + revolution),
                                 settling.longest_duration))
            where.append((n, fraction, load))
    measured = run_until_settled(cases, durations, lambda r: steady_state(r, settling),
                                  settling, solver, workers, counter)
    out: list[list[OperatingPoint]] = [[] for _ in params_list]
    for (n, fraction, load), result in zip(where, measured):
        out[n].append(_operating_point(fraction, load, result))
    return out


def _parabola_vertex(x: Sequence[float], y: Sequence[float]) -> tuple[float, np.ndarray]:
    """Return the abscissa of the vertex of the parabola through three points, and the
    Lagrange weights that interpolate any quantity at it."""
    x0, x1, x2 = x
    y0, y1, y2 = y
    denominator = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / denominator
    b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / denominator
    vertex = -b / (2.0 * a) if a < 0.0 else x1
    vertex = min(max(vertex, x0), x2)
    weights = np.array([(vertex - x1) * (vertex - x2) / ((x0 - x1) * (x0 - x2)),
                        (vertex - x0) * (vertex - x2) / ((x1 - x0) * (x1 - x2)),
                        (vertex - x0) * (vertex - x1) / ((x2 - x0) * (x2 - x1))])
    return vertex, weights


def max_power_point(points: Sequence[OperatingPoint]) -> tuple[float, float, float, float]:
    """Return (power, speed, torque, air consumption) at the maximum of the power curve.

    Parameters
    ----------
    points : sequence of OperatingPoint
        Consecutive points of one curve's load grid by increasing load.

    Returns
    -------
    tuple of float
        The vertex of the parabola through the running point of highest power and its
        two neighbours (power against load torque), with the speed and air consumption
        interpolated there through the same three points; the point itself if it lacks a
        running neighbour on either side; NaN if no point runs.
    """
    best = _best_running(points)
    if best is None:
        return math.nan, math.nan, math.nan, math.nan
    if 0 < best < len(points) - 1 and all(points[i].status == RUNNING
                                          for i in (best - 1, best + 1)):
        trio = points[best - 1:best + 2]
        torque, weights = _parabola_vertex([p.torque for p in trio], [p.power for p in trio])
        speed = float(weights @ [p.speed for p in trio])
        air = float(weights @ [p.air_consumption for p in trio])
        return torque * speed, speed, torque, air
    p = points[best]
    return p.power, p.speed, p.torque, p.air_consumption


def summarize_characteristic(params: MotorParams, starting: StartingTorque,
                             free: OperatingPoint,
                             curve: Sequence[OperatingPoint]) -> Summary:
    """Return the datasheet figures of one curve.

    Parameters
    ----------
    params : MotorParams
        The parameters of the curve.
    starting : StartingTorque
        The held-rotor measurement.
    free : OperatingPoint
        The free-speed point.
    curve : sequence of OperatingPoint
        Consecutive points of the load grid by increasing load that bracket the maximum
        power (the free-speed point first if the grid's first loaded point is in it).

    Returns
    -------
    Summary
        The figures.
    """
    power, speed, torque, air = max_power_point(curve)
    return Summary(
        supply_pressure=params.supply_pressure, exhaust_pressure=params.exhaust_pressure,
        free_speed=free.speed, stall_torque=stall_torque(params, starting),
        starting_torque_min=starting.minimum, starting_torque_mean=starting.mean,
        max_power=power, speed_at_max_power=speed, torque_at_max_power=torque,
        air_at_max_power=air, air_at_free_speed=free.air_consumption,
        air_at_standstill=starting.air_consumption,
        efficiency_at_max_power=(efficiency(params, power, air) if math.isfinite(power)
                                 else math.nan))


def check_opening(params: MotorParams, opening: float) -> float:
    """Return the opening if the valves pass air at it, else raise ParameterError."""
    if not (math.isfinite(opening) and params.valve_dead_band < opening
            <= params.max_spool_displacement):
        raise ParameterError(
            '--opening', opening,
            f'must be > valve_dead_band ({params.valve_dead_band:g} m) and <= '
            f'max_spool_displacement ({params.max_spool_displacement:g} m)')
    return float(opening)


def load_fractions(points: int) -> np.ndarray:
    """Return the load grid 0, 1/(K-1), ..., 1 of K points (fractions of stall torque)."""
    if points < 3:
        raise ParameterError('--points', points, 'must be an integer >= 3')
    return np.linspace(0.0, 1.0, points)


def _runs(params: MotorParams, free: OperatingPoint, starting: StartingTorque) -> bool:
    """True if the motor has a curve: it runs free and its static torque beats friction."""
    return free.status != STALLED and stall_torque(params, starting) > 0.0


def _check(params_list: Sequence[MotorParams], opening: float, points: int,
           angles: int) -> np.ndarray:
    grid = load_fractions(points)
    if angles < 1:
        raise ParameterError('angles', angles, 'must be an integer >= 1')
    for params in params_list:
        check_opening(params, opening)
    return grid


def _best_running(curve: Sequence[OperatingPoint]) -> int | None:
    running = [i for i, p in enumerate(curve) if p.status == RUNNING]
    return max(running, key=lambda i: curve[i].power) if running else None


def rated_figures(params_list: Sequence[MotorParams], opening: float,
                  guesses: Sequence[int] | None = None, points: int = 20, angles: int = 24,
                  settling: Settling = Settling(), solver: SolverConfig = SolverConfig(),
                  workers: int | None = None) -> tuple[list[Summary], list[int]]:
    """Measure only what the datasheet figures need, for many motors in the same batches.

    The free-speed point, the held rotor, and the points of the load grid around the
    maximum power: three points centred on the guess, extended one point at a time
    until the most powerful running point has a measured neighbour on each side. The
    figures are those :func:`measure_characteristics` gives with the same grid.

    Parameters
    ----------
    params_list : sequence of MotorParams
        The motors.
    opening : float
        Spool displacement of both valves in m.
    guesses : sequence of int, optional
        Grid index of the expected maximum power per motor; default the middle.
    points, angles, settling, solver, workers
        See :func:`measure_characteristics`.

    Returns
    -------
    summaries : list of Summary
        The figures of each motor.
    best : list of int
        The grid index of each motor's most powerful point (a guess for the next call).
    """
    grid = _check(params_list, opening, points, angles)
    counter = RunCounter(None)
    bases = _free_and_held(params_list, opening, angles, settling, solver, workers, counter)
    middle = (points - 1) // 2
    guesses = [middle] * len(params_list) if guesses is None else list(guesses)
    wanted = [set(range(max(1, g - 1), min(points - 1, g + 1) + 1)) if _runs(p, *base)
              else set() for g, p, base in zip(guesses, params_list, bases)]
    measured: list[dict[int, OperatingPoint]] = [{} for _ in params_list]
    while True:
        todo = [sorted(w - set(m)) for w, m in zip(wanted, measured)]
        if not any(todo):
            break
        loaded = _loaded_points(params_list, opening, bases,
                                [[float(grid[i]) for i in t] for t in todo], settling,
                                solver, workers, counter)
        for n, (indices, results) in enumerate(zip(todo, loaded)):
            measured[n].update(zip(indices, results))
            if not measured[n]:
                continue
            low, high = min(measured[n]), max(measured[n])
            curve = [measured[n][i] for i in range(low, high + 1)]
            best = _best_running(curve)
            if best == 0 and low > 1:
                wanted[n].add(low - 1)
            elif best == len(curve) - 1 and high < points - 1:
                wanted[n].add(high + 1)
    summaries, best_indices = [], []
    for n, (params, (free, starting)) in enumerate(zip(params_list, bases)):
        if measured[n]:
            low, high = min(measured[n]), max(measured[n])
            curve = ([free] if low == 1 else []) + [measured[n][i]
                                                    for i in range(low, high + 1)]
            best = _best_running(curve)
            best_index = guesses[n] if best is None else low - (low == 1) + best
        else:
            curve, best_index = [], guesses[n]
        summaries.append(summarize_characteristic(params, starting, free, curve))
        best_indices.append(max(1, best_index))
    return summaries, best_indices


def measure_characteristics(params: MotorParams,
                            supply_pressures: Sequence[float] | None = None,
                            opening: float | None = None, points: int = 20,
                            angles: int = 24, settling: Settling = Settling(),
                            solver: SolverConfig = SolverConfig(),
                            workers: int | None = None,
                            progress: Progress | None = None) -> list[Characteristic]:
    """Measure the catalogue characteristics of a motor at each supply pressure.

    Parameters
    ----------
    params : MotorParams
        The motor.
    supply_pressures : sequence of float, optional
        Absolute supply pressures in Pa; default: ``params.supply_pressure``.
    opening : float, optional
        Spool displacement of valve A (supply) and valve B (exhaust) in m; default
        ``params.max_spool_displacement``.
    points : int
        K, points per curve from free speed (load 0) to the stall torque (load 1).
    angles : int
        Held-rotor angles over one vane pitch for the starting torque.
    settling, solver, workers, progress
        How steady state is detected (:class:`Settling`), how runs are integrated,
        worker threads, and a callback ``progress(runs done, runs planned)``.

    Returns
    -------
    list of Characteristic
        One per supply pressure, in the given order.

    Raises
    ------
    ParameterError
        For a supply pressure not above the exhaust pressure, an opening the valves pass
        no air at, fewer than 3 points.
    """
    pressures = [params.supply_pressure] if supply_pressures is None else supply_pressures
    if not pressures:
        raise ParameterError('--supply-pressure', '', 'must list at least one pressure')
    params_list = [params.replace(supply_pressure=float(p)) for p in pressures]
    opening = params.max_spool_displacement if opening is None else opening
    grid = _check(params_list, opening, points, angles)
    counter = RunCounter(progress)
    bases = _free_and_held(params_list, opening, angles, settling, solver, workers, counter)
    # A motor that does not run free, or whose static torque does not overcome its
    # friction, has no curve: its free-speed point (stalled) is all there is.
    loaded = _loaded_points(params_list, opening, bases,
                            [list(grid[1:]) if _runs(p, *base) else []
                             for p, base in zip(params_list, bases)],
                            settling, solver, workers, counter)
    out = []
    for motor, (free, starting), loaded_curve in zip(params_list, bases, loaded):
        curve = [free, *loaded_curve]
        out.append(Characteristic(motor, opening, starting, curve,
                                  summarize_characteristic(motor, starting, free, curve)))
    return out
