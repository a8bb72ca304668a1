"""Integrators for the hybrid motor model: fixed-step RK4 and an adaptive reference.

Both integrate the same :meth:`AirMotorModel.derivatives` between events and apply the
same transitions at them:

- a vane passage: phi leaves the current sector; the sector index steps and
  :meth:`AirMotorModel.volume_jump` is applied at the crossing;
- the rotor speed reaching zero while sliding: omega is set to 0 and stiction decides
  whether the rotor sticks;
- breakaway of a stuck rotor: |drive + load torque| exceeds M_c.

:class:`FixedStepIntegrator` is what the real-time node calls every tick. It splits a
step at the first event inside it (located by regula falsi on RK4 sub-steps) and
carries on from there, so it stays fourth-order accurate across vane passages instead of
first-order. Its step is also limited by the local stiffness of the valve flow
(:func:`airmotor_sim.physics.model.pressure_stiffness_k`) so that explicit RK4 stays stable when
a chamber sits near the port pressure with a wide opening.

:class:`AdaptiveIntegrator` wraps :func:`scipy.integrate.solve_ivp` with terminal
events at the same instants; at a tight tolerance it is the accuracy reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from airmotor_sim.physics.jit import kernel
from airmotor_sim.physics.model import (
    BREAKAWAY,
    M_A,
    M_B,
    M_EXHAUSTED,
    M_SUPPLIED,
    OMEGA,
    P_A,
    P_B,
    PASSAGE_DOWN,
    PASSAGE_UP,
    PHI,
    SPOOL_A,
    SPOOL_A_RATE,
    SPOOL_B,
    SPOOL_B_RATE,
    ZERO_SPEED,
    AirMotorModel,
    Constants,
    Mode,
    MotorState,
    ValveCommand,
    Vector,
    apply_command,
    apply_command_k,
    apply_event,
    apply_event_k,
    chamber_volumes_k,
    derivatives_k,
    event_functions,
    guard,
    motion_direction_k,
    pressure_stiffness_k,
    spool_positions_k,
    valve_flows_k,
)

#: RK4's stability limit on the negative real axis is 2.785; keep a margin.
RK4_STABLE_STEP = 2.0

#: Halvings of a step searched for the negative side of a guard that starts at zero.
MAX_HALVINGS = 40
#: Events in a row at the start of a step before the step is taken regardless.
MAX_INSTANT_EVENTS = 8


class NonFiniteStateError(FloatingPointError):
    """The integration produced a non-finite or non-positive-pressure state."""


@kernel
def _axpy(x: Vector, h: float, k: Vector) -> Vector:
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
            x[4] + h * k[4], x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7],
            x[8] + h * k[8], x[9] + h * k[9], x[10] + h * k[10], x[11] + h * k[11])


@kernel
def rk4_step(c: Constants, x: Vector, sector: int, a_drives: bool, stuck: bool,
             direction: float, valve_a: float, valve_b: float, load: float,
             h: float) -> Vector:
    """Return the classical fourth-order Runge-Kutta step of size h from x.

    The direction of motion (for the sign of Coulomb friction) is held over the step.
    """
    k1 = derivatives_k(c, x, sector, a_drives, stuck, direction, valve_a, valve_b, load)
    k2 = derivatives_k(c, _axpy(x, 0.5 * h, k1), sector, a_drives, stuck, direction, valve_a,
                       valve_b, load)
    k3 = derivatives_k(c, _axpy(x, 0.5 * h, k2), sector, a_drives, stuck, direction, valve_a,
                       valve_b, load)
    k4 = derivatives_k(c, _axpy(x, h, k3), sector, a_drives, stuck, direction, valve_a,
                       valve_b, load)
    s = h / 6.0
    return (x[0] + s * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            x[1] + s * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            x[2] + s * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
            x[3] + s * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
            x[4] + s * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
            x[5] + s * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
            x[6] + s * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]),
            x[7] + s * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
            x[8] + s * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8]),
            x[9] + s * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9]),
            x[10] + s * (k1[10] + 2.0 * (k2[10] + k3[10]) + k4[10]),
            x[11] + s * (k1[11] + 2.0 * (k2[11] + k3[11]) + k4[11]))


@kernel
def _finite(x: Vector) -> bool:
    return (math.isfinite(x[PHI] + x[OMEGA] + x[P_A] + x[P_B] + x[M_A] + x[M_B] + x[M_SUPPLIED]
                          + x[M_EXHAUSTED] + x[SPOOL_A] + x[SPOOL_A_RATE] + x[SPOOL_B]
                          + x[SPOOL_B_RATE])
            and x[P_A] > 0.0 and x[P_B] > 0.0)


@kernel
def _root(c: Constants, kind: int, x0: Vector, x1: Vector, h: float, sector: int,
          a_drives: bool, stuck: bool, valve_a: float, valve_b: float, load: float,
          direction: float, tolerance: float) -> tuple[float, Vector]:
    """Illinois regula falsi on tau -> guard(RK4 step of size tau from x0), in (0, h]."""
    lo, g_lo = 0.0, guard(c, kind, x0, sector, a_drives, direction, load)
    hi, g_hi, x_hi = h, guard(c, kind, x1, sector, a_drives, direction, load), x1
    if g_lo > 0.0:
        return 0.0, x0
    if g_lo == 0.0:
        # x0 lies on the guard's surface, where the previous event left it (omega = 0
        # at breakaway). Find a point just after it on the negative side, so that the
        # crossing inside the step is bracketed rather than taken to be at 0 again.
        tau = h
        for _ in range(MAX_HALVINGS):
            tau *= 0.5
            g_tau = guard(c, kind, rk4_step(c, x0, sector, a_drives, stuck, direction,
                                            valve_a, valve_b, load, tau),
                          sector, a_drives, direction, load)
            if g_tau < 0.0:
                lo, g_lo = tau, g_tau
                break
        else:
            return 0.0, x0
    side = 0
    while hi - lo > tolerance:
        tau = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not lo < tau < hi:
            tau = 0.5 * (lo + hi)
        x_tau = rk4_step(c, x0, sector, a_drives, stuck, direction, valve_a, valve_b, load,
                         tau)
        g_tau = guard(c, kind, x_tau, sector, a_drives, direction, load)
        if g_tau > 0.0:
            hi, g_hi, x_hi = tau, g_tau, x_tau
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            lo, g_lo = tau, g_tau
            if side == -1:
                g_hi *= 0.5
            side = -1
            if g_tau == 0.0:
                return tau, x_tau
    return hi, x_hi


@kernel
def advance_k(c: Constants, x: Vector, sector: int, a_drives: bool, stuck: bool,
              valve_a: float, valve_b: float, load: float, duration: float, max_step: float,
              tolerance: float) -> tuple[bool, Vector, int, bool, bool, float]:
    """Integrate over ``duration`` with RK4, split at events; see FixedStepIntegrator.

    Returns
    -------
    tuple
        (ok, x, sector, a_drives, stuck, elapsed): ``ok`` is False if a step gave a
        non-finite state or a non-positive pressure, then x is that state and elapsed
        the time at which it happened.
    """
    x, sector, a_drives, stuck = apply_command_k(c, x, sector, a_drives, stuck, valve_a,
                                                 valve_b, load)
    done = 0.0
    instant = 0
    while done < duration:
        v_a, v_b, _ = chamber_volumes_k(c, x[PHI], sector, a_drives)
        stiffness = pressure_stiffness_k(c, x, v_a, v_b, valve_a, valve_b)
        h = min(max_step, duration - done)
        if stiffness * h > RK4_STABLE_STEP:
            h = RK4_STABLE_STEP / stiffness
        direction = motion_direction_k(c, x, sector, a_drives, load)
        x1 = rk4_step(c, x, sector, a_drives, stuck, direction, valve_a, valve_b, load, h)
        if not _finite(x1):
            return False, x1, sector, a_drives, stuck, done
        first_kind, first_tau, first_x = -1, h, x1
        for kind in (PASSAGE_UP, PASSAGE_DOWN, ZERO_SPEED, BREAKAWAY):
            if (kind == BREAKAWAY) != stuck:
                continue
            if guard(c, kind, x1, sector, a_drives, direction, load) > 0.0:
                tau, x_tau = _root(c, kind, x, x1, h, sector, a_drives, stuck, valve_a,
                                   valve_b, load, direction, tolerance)
                if first_kind < 0 or tau < first_tau:
                    first_kind, first_tau, first_x = kind, tau, x_tau
        if first_kind >= 0 and first_tau == 0.0:
            instant += 1
        else:
            instant = 0
        if first_kind < 0 or instant > MAX_INSTANT_EVENTS:
            # No event, or events that keep firing without time advancing (a state on
            # the edge of stick/slip): take the step, so that the loop always progresses.
            x = x1
            done += h
            instant = 0
        else:
            x, sector, stuck = apply_event_k(c, first_kind, first_x, sector, a_drives, load)
            done += first_tau
    return True, x, sector, a_drives, stuck, duration


#: Columns of the sample rows written by :meth:`FixedStepIntegrator.sample`.
SAMPLE_COLUMNS = ('t', 'phi', 'omega', 'p_a', 'p_b', 'v_a', 'v_b', 'torque', 'mdot_a',
                  'mdot_b', 'm_a', 'm_b', 'm_supplied', 'm_exhausted', 'x_a', 'x_b')


@kernel
def _write_sample(c: Constants, row: np.ndarray, t: float, x: Vector, sector: int,
                  a_drives: bool, valve_a: float, valve_b: float) -> None:
    v_a, v_b, slope = chamber_volumes_k(c, x[PHI], sector, a_drives)
    row[0], row[1], row[2], row[3], row[4] = t, x[PHI], x[OMEGA], x[P_A], x[P_B]
    row[5], row[6], row[7] = v_a, v_b, (x[P_A] - x[P_B]) * slope
    spool_a, spool_b = spool_positions_k(c, x, valve_a, valve_b)
    row[8], row[9] = valve_flows_k(c, x, v_a, v_b, spool_a, spool_b)
    row[10], row[11], row[12], row[13] = x[M_A], x[M_B], x[M_SUPPLIED], x[M_EXHAUSTED]
    row[14], row[15] = spool_a, spool_b


@kernel
def sample_k(c: Constants, t: float, x: Vector, sector: int, a_drives: bool, stuck: bool,
             valve_a: float, valve_b: float, load: float, interval: float, rows: np.ndarray,
             max_step: float, tolerance: float) -> tuple[bool, Vector, int, bool, bool, int]:
    """Advance ``len(rows) - 1`` intervals, writing a SAMPLE_COLUMNS row at each end.

    Returns (ok, x, sector, a_drives, stuck, rows written); on a non-finite state ``ok``
    is False and x is the offending state.
    """
    x, sector, a_drives, stuck = apply_command_k(c, x, sector, a_drives, stuck, valve_a,
                                                 valve_b, load)
    _write_sample(c, rows[0], t, x, sector, a_drives, valve_a, valve_b)
    for i in range(1, rows.shape[0]):
        ok, x, sector, a_drives, stuck, _ = advance_k(
            c, x, sector, a_drives, stuck, valve_a, valve_b, load, interval, max_step,
            tolerance)
        if not ok:
            return False, x, sector, a_drives, stuck, i
        _write_sample(c, rows[i], t + i * interval, x, sector, a_drives, valve_a, valve_b)
    return True, x, sector, a_drives, stuck, rows.shape[0]


@dataclass(frozen=True)
class FixedStepIntegrator:
    """Classical RK4 with steps of at most ``max_step``, split at events.

    Parameters
    ----------
    model : AirMotorModel
        The model to integrate.
    max_step : float
        Largest step in s (the node's ``max_step``, default 1e-4).
    event_tolerance : float
        Events are located to within this time in s.
    """

    model: AirMotorModel
    max_step: float = 1e-4
    event_tolerance: float = 1e-10

    def advance(self, state: MotorState, command: ValveCommand,
                duration: float) -> MotorState:
        """Integrate from ``state`` over ``duration`` seconds with constant inputs.

        Parameters
        ----------
        state : MotorState
            Start state.
        command : ValveCommand
            Inputs, constant over the interval.
        duration : float
            Length of the interval in s (>= 0).

        Returns
        -------
        MotorState
            The state at ``state.t + duration``.

        Raises
        ------
        NonFiniteStateError
            If a step produced a non-finite value or a non-positive pressure; the
            caller decides how to recover (the input state is never modified).
        """
        mode = state.mode
        ok, x, sector, a_drives, stuck, elapsed = advance_k(
            self.model.constants, state.x, mode.sector, mode.a_drives, mode.stuck,
            command.valve_a, command.valve_b, command.load_torque, duration, self.max_step,
            self.event_tolerance)
        return _result(ok, state, state.t + duration, state.t + elapsed, x,
                       (sector, a_drives, stuck))

    def sample(self, state: MotorState, command: ValveCommand, interval: float,
               count: int) -> tuple[np.ndarray, MotorState]:
        """Advance ``count`` intervals in one call, recording a row after each.

        Parameters
        ----------
        state : MotorState
            Start state.
        command : ValveCommand
            Inputs, constant over the run.
        interval : float
            Sample interval in s.
        count : int
            Number of intervals.

        Returns
        -------
        rows : numpy.ndarray
            Shape (count + 1, len(SAMPLE_COLUMNS)); row 0 is the start state.
        final : MotorState
            The state at ``state.t + count * interval``.

        Raises
        ------
        NonFiniteStateError
            As :meth:`advance`.
        """
        rows = np.empty((count + 1, len(SAMPLE_COLUMNS)))
        mode = state.mode
        ok, x, sector, a_drives, stuck, written = sample_k(
            self.model.constants, state.t, state.x, mode.sector, mode.a_drives, mode.stuck,
            command.valve_a, command.valve_b, command.load_torque, interval, rows,
            self.max_step, self.event_tolerance)
        t_end = state.t + count * interval
        return rows, _result(ok, state, t_end, state.t + written * interval, x,
                             (sector, a_drives, stuck))


def _result(ok: bool, start: MotorState, t: float, t_failed: float, x: Vector,
            mode: tuple[int, bool, bool]) -> MotorState:
    """Wrap a kernel's result as a MotorState, or raise NonFiniteStateError."""
    if not ok:
        raise NonFiniteStateError(
            f'non-finite or non-positive state at t = {t_failed:.6f} s: '
            f'phi={x[PHI]!r}, omega={x[OMEGA]!r}, p_a={x[P_A]!r}, p_b={x[P_B]!r}')
    old = start.mode
    new = old if mode == (old.sector, old.a_drives, old.stuck) else Mode(*mode)
    return MotorState(t, x, new)


@dataclass(frozen=True)
class AdaptiveIntegrator:
    """:func:`scipy.integrate.solve_ivp` between events, restarted after each event.

    Parameters
    ----------
    model : AirMotorModel
        The model to integrate.
    method : str
        A solve_ivp method; 'LSODA' (default) copes with the stiff laminar band.
    rtol : float
        Relative tolerance.
    """

    model: AirMotorModel
    method: str = 'LSODA'
    rtol: float = 1e-8

    def _atol(self) -> np.ndarray:
        p = self.model.params
        mass = p.supply_pressure * self.model.geometry.total_volume / (
            p.gas_constant * p.supply_temperature)
        stroke = p.max_spool_displacement
        speed = 2.0 * np.pi * max(p.valve_bandwidth, 1.0) * stroke
        scale = np.array([1.0, 100.0, p.supply_pressure, p.supply_pressure,
                          mass, mass, mass, mass, stroke, speed, stroke, speed])
        return self.rtol * scale

    def advance(self, state: MotorState, command: ValveCommand,
                duration: float) -> MotorState:
        """Integrate from ``state`` over ``duration`` seconds with constant inputs.

        Parameters
        ----------
        state : MotorState
            Start state.
        command : ValveCommand
            Inputs, constant over the interval.
        duration : float
            Length of the interval in s.

        Returns
        -------
        MotorState
            The state at ``state.t + duration``.
        """
        return self.trajectory(state, command, [state.t + duration])[-1]

    def trajectory(self, state: MotorState, command: ValveCommand,
                   times: Sequence[float]) -> list[MotorState]:
        """Integrate once over the whole horizon and return the states at ``times``.

        Parameters
        ----------
        state : MotorState
            Start state.
        command : ValveCommand
            Inputs, constant over the horizon.
        times : sequence of float
            Increasing sample times in s, each > ``state.t``; the last ends the run.

        Returns
        -------
        list of MotorState
            One state per sample time (the discrete state in force at that time).

        Raises
        ------
        NonFiniteStateError
            If solve_ivp fails.
        """
        model = self.model
        state = apply_command(model, state, command)
        t, x, mode = state.t, state.x, state.mode
        # Imported here: scipy.integrate takes most of a second to import, and a node,
        # which never runs this integrator, would pay it at every start.
        from scipy.integrate import solve_ivp

        times = np.asarray(times, dtype=float)
        t_end = float(times[-1])
        atol = self._atol()
        samples: list[MotorState] = []
        while True:
            guards = event_functions(model, x, mode, command)
            kinds = list(guards)
            events = []
            for kind in kinds:
                def event(_t: float, y: np.ndarray, g=guards[kind]) -> float:
                    return g(tuple(y))
                event.terminal = True
                event.direction = 1.0
                events.append(event)
            pending = times[times > t]
            direction = motion_direction_k(model.constants, x, mode.sector, mode.a_drives,
                                           command.load_torque)
            sol = solve_ivp(lambda _t, y, d=direction: derivatives_k(
                                model.constants, tuple(y), mode.sector, mode.a_drives,
                                mode.stuck, d, command.valve_a, command.valve_b,
                                command.load_torque),
                            (t, t_end), np.array(x), method=self.method, rtol=self.rtol,
                            atol=atol, events=events, t_eval=pending)
            if sol.status == -1:
                raise NonFiniteStateError(f'solve_ivp failed at t = {sol.t[-1]:.6f} s: '
                                          f'{sol.message}')
            samples.extend(MotorState(float(ts), tuple(float(v) for v in sol.y[:, i]), mode)
                           for i, ts in enumerate(sol.t))
            if sol.status == 0:
                return samples
            t_event, index = min((float(hits[0]), i) for i, hits in enumerate(sol.t_events)
                                 if len(hits))
            x = tuple(float(v) for v in sol.y_events[index][0])
            x, mode = apply_event(model, kinds[index], x, mode, command)
            t = t_event
