"""Integrators for the hybrid motor model: fixed-step RK4 and an adaptive reference.

Both integrate the same :meth:`AirMotorModel.derivatives` between events and apply the
same transitions at them:

- a vane passage: phi leaves the current sector; the sector index steps and
  :meth:`AirMotorModel.volume_jump` is applied at the crossing (exact volume model
  only: the Fourier model of Section V has no passages, its sector index stays 0);
- the rotor speed reaching zero while sliding: omega is set to 0 and stiction decides
  whether the rotor sticks;
- breakaway of a stuck rotor: |drive + load torque| exceeds M_c.

:class:`FixedStepIntegrator` is what the real-time node calls every tick. It splits a
step at the first event inside it (located by regula falsi on RK4 sub-steps) and
carries on from there, so it stays fourth-order accurate across vane passages instead of
first-order. Its step is also limited by the stiffness bound of the valve flow
(:meth:`AirMotorModel.pressure_stiffness`) so that explicit RK4 stays stable when a
chamber sits near the port pressure with a wide opening.

:class:`AdaptiveIntegrator` wraps :func:`scipy.integrate.solve_ivp` with terminal
events at the same instants; at a tight tolerance it is the accuracy reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from airmotor_sim.model import (OMEGA, P_A, P_B, PHI, AirMotorModel, Mode, MotorState,
                                ValveCommand, Vector, driving_chamber)

#: RK4's stability limit on the negative real axis is 2.785; keep a margin.
RK4_STABLE_STEP = 2.0

PASSAGE_UP = 'passage_up'
PASSAGE_DOWN = 'passage_down'
ZERO_SPEED = 'zero_speed'
BREAKAWAY = 'breakaway'


class NonFiniteStateError(FloatingPointError):
    """The integration produced a non-finite or non-positive-pressure state."""


def _rk4_step(model: AirMotorModel, x: Vector, mode: Mode, command: ValveCommand,
              h: float) -> Vector:
    f = model.derivatives
    k1 = f(x, mode, command)
    half = 0.5 * h
    k2 = f(tuple(a + half * b for a, b in zip(x, k1)), mode, command)
    k3 = f(tuple(a + half * b for a, b in zip(x, k2)), mode, command)
    k4 = f(tuple(a + h * b for a, b in zip(x, k3)), mode, command)
    sixth = h / 6.0
    return tuple(a + sixth * (b1 + 2.0 * (b2 + b3) + b4)
                 for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))


def motion_direction(model: AirMotorModel, x: Vector, mode: Mode,
                     command: ValveCommand) -> float:
    """Return +1 or -1, the direction the rotor moves (or starts to move) in."""
    omega = x[OMEGA]
    if omega != 0.0:
        return math.copysign(1.0, omega)
    return math.copysign(1.0, model.applied_torque(x, mode, command))


def event_functions(model: AirMotorModel, x0: Vector, mode: Mode,
                    command: ValveCommand) -> dict[str, Callable[[Vector], float]]:
    """Return the guard functions that are armed in ``mode``, by event kind.

    Each guard is negative before its event and crosses zero upwards at it.

    Parameters
    ----------
    model : AirMotorModel
        The model.
    x0 : tuple of float
        State at the start of the interval (sets the direction of motion).
    mode : Mode
        Discrete state over the interval.
    command : ValveCommand
        Inputs over the interval.

    Returns
    -------
    dict
        ``{kind: g(x)}`` for the kinds PASSAGE_UP, PASSAGE_DOWN, ZERO_SPEED (sliding)
        or BREAKAWAY (stuck). The continuous volume model (``volume_model =
        'fourier'``) has no vane passages, so no passage guards are armed.
    """
    if mode.stuck:
        stiction = model.friction.stiction
        return {BREAKAWAY: lambda x: abs(model.applied_torque(x, mode, command)) - stiction}
    direction = motion_direction(model, x0, mode, command)
    guards = {}
    if model.chambers.has_sectors:
        low, high = model.geometry.sector_bounds(mode.sector, mode.a_drives)
        guards[PASSAGE_UP] = lambda x: x[PHI] - high
        guards[PASSAGE_DOWN] = lambda x: low - x[PHI]
    guards[ZERO_SPEED] = lambda x: -direction * x[OMEGA]
    return guards


def apply_event(model: AirMotorModel, kind: str, x: Vector, mode: Mode,
                command: ValveCommand) -> tuple[Vector, Mode]:
    """Apply the transition of one event at the state where it occurs.

    Parameters
    ----------
    model : AirMotorModel
        The model.
    kind : str
        PASSAGE_UP, PASSAGE_DOWN, ZERO_SPEED or BREAKAWAY.
    x : tuple of float
        Continuous state at the event.
    mode : Mode
        Discrete state before the event.
    command : ValveCommand
        Current inputs.

    Returns
    -------
    tuple
        The continuous state and the discrete state after the event.
    """
    if kind in (PASSAGE_UP, PASSAGE_DOWN):
        step = 1 if kind == PASSAGE_UP else -1
        new = Mode(mode.sector + step, mode.a_drives, mode.stuck)
        return model.volume_jump(x, mode, new), new
    if kind == ZERO_SPEED:
        x = x[:OMEGA] + (0.0,) + x[OMEGA + 1:]
        return x, model.settle_mode(x, mode, command)
    return x, Mode(mode.sector, mode.a_drives, stuck=False)


def apply_command(model: AirMotorModel, state: MotorState,
                  command: ValveCommand) -> MotorState:
    """Bring a state's discrete part in line with new inputs.

    A change of driving chamber changes the volume functions at fixed phi (the
    isolated cells change owner), which is applied as a volume jump; the stiction mode
    is re-evaluated for the new load and drive torque.

    Parameters
    ----------
    model : AirMotorModel
        The model.
    state : MotorState
        State before the new inputs take effect.
    command : ValveCommand
        The new inputs.

    Returns
    -------
    MotorState
        The state the integration continues from.
    """
    x, mode = state.x, state.mode
    a_drives = driving_chamber(command, mode.a_drives)
    if a_drives != mode.a_drives:
        new = Mode(model.chambers.sector_of(x[PHI], a_drives), a_drives, mode.stuck)
        x, mode = model.volume_jump(x, mode, new), new
    mode = model.settle_mode(x, mode, command)
    if x is state.x and mode is state.mode:
        return state
    return MotorState(state.t, x, mode)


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
        model = self.model
        state = apply_command(model, state, command)
        x, mode = state.x, state.mode
        remaining = duration
        while remaining > 0.0:
            v_a, v_b, _ = model.chambers.volumes(x[PHI], mode.sector, mode.a_drives)
            stiffness = model.pressure_stiffness((v_a, v_b), command)
            h = min(self.max_step, remaining)
            if stiffness * h > RK4_STABLE_STEP:
                h = RK4_STABLE_STEP / stiffness
            x1 = _rk4_step(model, x, mode, command, h)
            if not (math.isfinite(x1[P_A] + x1[P_B] + x1[OMEGA] + x1[PHI])
                    and x1[P_A] > 0.0 and x1[P_B] > 0.0):
                raise NonFiniteStateError(
                    f'non-finite or non-positive state at t = {state.t + duration - remaining:.6f} s:'
                    f' phi={x1[PHI]!r}, omega={x1[OMEGA]!r}, p_a={x1[P_A]!r}, p_b={x1[P_B]!r}')
            guards = event_functions(model, x, mode, command)
            fired = [(kind, g) for kind, g in guards.items() if g(x1) > 0.0]
            if not fired:
                x = x1
                remaining -= h
                continue
            tau, x, kind = self._locate(x, mode, command, h, x1, fired)
            x, mode = apply_event(model, kind, x, mode, command)
            remaining -= tau
        if remaining < 0.0:
            remaining = 0.0
        return MotorState(state.t + duration, x, mode)

    def _locate(self, x0: Vector, mode: Mode, command: ValveCommand, h: float, x1: Vector,
                fired: list[tuple[str, Callable[[Vector], float]]]
                ) -> tuple[float, Vector, str]:
        """Find the earliest event in (0, h]: its time, the state there and its kind."""
        best = None
        for kind, g in fired:
            tau, x_tau = self._root(x0, mode, command, h, x1, g)
            if best is None or tau < best[0]:
                best = (tau, x_tau, kind)
        return best

    def _root(self, x0: Vector, mode: Mode, command: ValveCommand, h: float, x1: Vector,
              g: Callable[[Vector], float]) -> tuple[float, Vector]:
        """Illinois regula falsi on tau -> g(RK4 step of size tau from x0)."""
        lo, g_lo = 0.0, g(x0)
        hi, g_hi, x_hi = h, g(x1), x1
        if g_lo >= 0.0:
            return 0.0, x0
        side = 0
        while hi - lo > self.event_tolerance:
            tau = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
            if not lo < tau < hi:
                tau = 0.5 * (lo + hi)
            x_tau = _rk4_step(self.model, x0, mode, command, tau)
            g_tau = g(x_tau)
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
        scale = np.array([1.0, 100.0, p.supply_pressure, p.supply_pressure,
                          mass, mass, mass, mass])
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
            sol = solve_ivp(lambda _t, y: model.derivatives(tuple(y), mode, command),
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
