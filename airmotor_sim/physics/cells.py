"""The per-cell model (``volume_model: cells``): each cell between two vanes a control volume.

The paper lumps the cells open to a port into chamber A or B and keeps the two apart by
the sealing angle. Here the geometry of Section 3.1 is taken cell by cell, in the frame
of (3.4): theta is measured at the rotor centre from the widest gap (theta = 0), the
contact line of rotor and stator (x_a = B - e = r) is at theta = +-pi, and vane k is at
theta_k = phi + k 2pi/N. With F the primitive of (3.5) (geometry.py),
F'(theta) = L/2 (x_a(theta)^2 - r^2) of (3.7)/(3.20), the cell k between vanes k and
k + 1 holds V_k = F(theta_k + 2pi/N) - F(theta_k).

- The contact line seals (the paper's r = B - e: no gap there). The cell across it is
  two control volumes, the part behind the line (the exhaust side of forward running,
  F(pi) - F(theta_k)) and the part past it (F(theta_k+1) - F(pi)); one of them grows
  from zero as a vane passes the line while the other shrinks to zero.
- Port A is the stator arc from the contact line at -pi to ``port_a_end`` (default
  -alpha), port B the arc from ``port_b_start`` (default +alpha) to pi. A cell is open
  to a port while its span overlaps the port's arc. Port A's arc reproduces the paper's
  chamber A when A drives, (3.5): the cells from the contact line up to the first vane
  at psi >= -alpha; port B's mirrors it, the chamber of (3.10) when B drives.
- The passages of a port are taken to have no resistance, as the paper's chambers do:
  the cells open to a port, with the port's dead volume, are one gas volume (one
  pressure, one temperature). A cell open to both ports joins the two (blow-by: the
  supply valve feeds the exhaust valve through it); a cell open to neither is trapped
  and its gas is compressed or expanded on its own.
- The pressure equation of each such group is (3.16)/(3.17) with the group's volume,
  its volume rate and the flows into it (the valve flows of (3.13)/ISO 6358 as in the
  lumped model, the leakages), or with ``thermal_model: energy`` the lumped model's
  energy balance with the enthalpy of every flow. Each cell carries its gas mass; in a
  group the mass is shared at the group's density.
- When a cell opens to a group (a vane passes a port edge or the contact line), its gas
  mixes with the group's, conserving mass and internal energy: P = sum(P_i V_i) /
  sum(V_i), the lumped model's ``conservative`` vane transition.
- The torque is the sum over the vanes of the pressure difference across each times
  F'(theta_k), (3.20) at every vane: M = sum_k (P_behind - P_ahead) F'(theta_k). It equals
  sum_i P_i dV_i/dphi, so mechanical power is the gas power.
- Tip leakage (``tip_leakage`` g, not in the paper): a laminar flow g (P_behind -
  P_ahead) across each vane tip. ``internal_leakage`` runs from port A's group to port
  B's, ``external_leakage`` from each port's group to the exhaust, as in the lumped
  model.

The discrete state is the segment: the connectivity changes only where a vane crosses
a port edge or the contact line, at phi = c + n 2pi/N for the (up to three) angles c of
{port_a_end, port_b_start, pi} modulo 2pi/N. Segment s spans
[segment_start(s), segment_start(s + 1)); it is carried in the state (as the lumped
model's sector), so that the volumes stay smooth until the integrator applies the
crossing.

Continuous state (a numpy array): the lumped model's 12 slots PHI ... SPOOL_B_RATE
(:mod:`airmotor_sim.physics.model`), where P_A, P_B, M_A, M_B are the pressure and gas
mass at each port (of the group port A or B belongs to; both the same group during
blow-by), refreshed after every step; then the pressures of the N + 3 control volumes
and their masses: cells 0 ... N-1 (for the cell across the contact line, its part
behind it), the part past the contact line, port A's dead volume, port B's dead volume.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
import numpy as np

from airmotor_sim.physics import friction, geometry, jit
from airmotor_sim.physics.integrators import (
    RK4,
    SAMPLE_COLUMNS,
    FixedStepIntegrator,
    NonFiniteStateError,
    integrate_hybrid_k,
    model_accepted,
    model_command,
    model_direction,
    model_event,
    model_finite,
    model_guard,
    model_rhs,
    model_stiffness,
    model_write,
    sample_intervals_k,
    state_scale,
)
from airmotor_sim.physics.jit import kernel
from airmotor_sim.physics.model import (
    BREAKAWAY,
    C_CHAMBERS,
    C_FRICTION,
    C_GEOMETRY,
    C_SPOOLS,
    C_THERMO,
    CH_DEAD_A,
    CH_DEAD_B,
    CH_EXHAUST,
    CH_EXTERNAL_LEAKAGE,
    CH_INTERNAL_LEAKAGE,
    CH_LEAK_A,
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
    SP_LIMIT,
    SPOOL_A,
    SPOOL_A_RATE,
    SPOOL_A_STOP,
    SPOOL_B,
    SPOOL_B_RATE,
    STATE_SIZE,
    TH_ENERGY,
    TH_GAS_CONSTANT,
    TH_HEAT_TRANSFER,
    TH_INV_INERTIA,
    TH_K,
    TH_KRT,
    TH_SUPPLY_TEMPERATURE,
    TH_WALL_TEMPERATURE,
    ZERO_SPEED,
    AirMotorModel,
    Mode,
    MotorOutputs,
    MotorState,
    ValveCommand,
    Vector,
    air_drawn_k,
    guard,
    pressure_stiffness_k,
    spool_positions_k,
    spool_rates_k,
    valve_flows_k,
)
from airmotor_sim.physics.params import MotorParams

#: Slots of the cells' constants tuple: the vane pitch 2pi/N, the port edges, the tip
#: leakage conductance, N, the number of distinct crossing angles and the angles.
CC_PITCH, CC_A_END, CC_B_START, CC_TIP, CC_VANES, CC_COUNT, CC_CROSSINGS = range(7)
#: The segment's crossings: up (phi reaches the next segment), down (the previous one);
#: the kinds of the lumped model's vane passages, which the shared step loop
#: (integrators.integrate_hybrid_k) arms in the same modes.
SEGMENT_UP, SEGMENT_DOWN = PASSAGE_UP, PASSAGE_DOWN
#: First slot of the control volumes' pressures in the state.
CV_PRESSURES = STATE_SIZE

TWO_PI = 2.0 * math.pi


@kernel
def vane_area(g: tuple, theta: float) -> float:
    """Return F'(theta) = L/2 (x_a^2 - r^2), (3.7) at theta, in m^3/rad (the vane's
    pressed area times its mean radius, (3.20))."""
    return g[geometry.G_D0] + g[geometry.G_D2] * math.cos(2.0 * theta) \
        + g[geometry.G_D1] * math.cos(theta)


@kernel
def segment_start(cc: tuple, segment: int) -> float:
    """Return the rotor angle phi (rad) where segment ``segment`` begins."""
    count = int(cc[CC_COUNT])
    turn = segment // count
    return cc[CC_CROSSINGS + segment - turn * count] + turn * cc[CC_PITCH]


@kernel
def segment_of(cc: tuple, phi: float) -> int:
    """Return the segment that contains phi."""
    count = int(cc[CC_COUNT])
    turn = math.floor(phi / cc[CC_PITCH])
    rest = phi - turn * cc[CC_PITCH]
    index = -1
    for j in range(count):
        if cc[CC_CROSSINGS + j] <= rest:
            index = j
    if index < 0:
        turn -= 1
        index = count - 1
    return int(turn) * count + index


@kernel
def topology(cc: tuple, segment: int) -> tuple[np.ndarray, int, np.ndarray]:
    """Return the cells' turns, the cell across the contact line and the group labels.

    ``turns[k]``: the whole turns taken off theta_k = phi + k 2pi/N in the segment, so
    that theta_k - 2pi turns[k] is in [-pi, pi). Labels: 0 is port A's group, 1 port
    B's (0 as well during blow-by), 2 + k a trapped cell k.
    """
    n = int(cc[CC_VANES])
    pitch = cc[CC_PITCH]
    middle = 0.5 * (segment_start(cc, segment) + segment_start(cc, segment + 1))
    turns = np.empty(n, np.int64)
    labels = np.empty(n + 3, np.int64)
    across = 0
    merged = False
    for k in range(n):
        theta = middle + k * pitch
        turns[k] = int(math.floor((theta + math.pi) / TWO_PI))
        low = theta - TWO_PI * turns[k]
        if low + pitch > math.pi:
            across = k
            labels[k] = 1                 # its part behind the contact line, on port B
            continue
        to_a = low < cc[CC_A_END]
        to_b = low + pitch > cc[CC_B_START]
        if to_a:
            labels[k] = 0
            merged = merged or to_b
        elif to_b:
            labels[k] = 1
        else:
            labels[k] = 2 + k
    labels[n] = 0                         # the part past the contact line, on port A
    labels[n + 1] = 0
    labels[n + 2] = 1
    if merged:
        for i in range(n + 3):
            if labels[i] == 1:
                labels[i] = 0
    return turns, across, labels


@kernel
def cv_volumes(c: tuple, cc: tuple, phi: float, turns: np.ndarray,
               across: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the control volumes (m^3) and their rates dV/dphi (m^3/rad).

    F and F' are evaluated once per vane: the leading vane of cell k is the trailing
    vane of cell k + 1, and F(theta + 2pi) = F(theta) + pi L K.
    """
    g = c[C_GEOMETRY]
    n = int(cc[CC_VANES])
    pitch = cc[CC_PITCH]
    swept = g[geometry.G_TOTAL_VOLUME]                    # pi L K, F over one turn
    primitive = np.empty(n)
    area = np.empty(n)
    for k in range(n):
        theta = phi + k * pitch - TWO_PI * turns[k]
        sine, cosine = math.sin(theta), math.cos(theta)
        primitive[k] = (g[geometry.G_HALF_LK] * theta
                        + g[geometry.G_QUARTER_LE2] * 2.0 * sine * cosine
                        + g[geometry.G_LBE] * sine)
        area[k] = (g[geometry.G_D0] + g[geometry.G_D2] * (2.0 * cosine * cosine - 1.0)
                   + g[geometry.G_D1] * cosine)
    at_contact = g[geometry.G_HALF_LK] * math.pi            # F(pi)
    volume = np.empty(n + 3)
    rate = np.empty(n + 3)
    for k in range(n):
        ahead = k + 1 if k + 1 < n else 0
        # Turns between this cell's leading vane and vane k + 1 as the segment wraps it.
        turns_ahead = turns[ahead] - turns[k] + (0 if k + 1 < n else 1)
        high = primitive[ahead] + swept * turns_ahead     # F(theta_k + 2pi/N)
        if k == across:
            volume[k] = at_contact - primitive[k]
            rate[k] = -area[k]
            volume[n] = high - at_contact
            rate[n] = area[ahead]
        else:
            volume[k] = high - primitive[k]
            rate[k] = area[ahead] - area[k]
    volume[n + 1] = c[C_CHAMBERS][CH_DEAD_A]
    volume[n + 2] = c[C_CHAMBERS][CH_DEAD_B]
    rate[n + 1] = rate[n + 2] = 0.0
    return volume, rate


@kernel
def behind_of(k: int, n: int, across: int) -> int:
    """Return the control volume behind vane k (on its -theta side)."""
    behind = k - 1 if k > 0 else n - 1
    return n if behind == across else behind


@kernel
def cell_torque(c: tuple, cc: tuple, x: np.ndarray, turns: np.ndarray, across: int) -> float:
    """Return the drive torque sum_k (P_behind - P_ahead) F'(theta_k) in N m, (3.20) at
    every vane."""
    g = c[C_GEOMETRY]
    n = int(cc[CC_VANES])
    total = 0.0
    for k in range(n):
        theta = x[PHI] + k * cc[CC_PITCH]
        total += (x[CV_PRESSURES + behind_of(k, n, across)] - x[CV_PRESSURES + k]) \
            * vane_area(g, theta)
    return total


@kernel
def group_sums(x: np.ndarray, labels: np.ndarray, volume: np.ndarray,
               count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return each group's volume, sum of P V and gas mass."""
    masses = CV_PRESSURES + count
    g_volume = np.zeros(count)
    g_energy = np.zeros(count)
    g_mass = np.zeros(count)
    for i in range(count):
        label = labels[i]
        g_volume[label] += volume[i]
        g_energy[label] += x[CV_PRESSURES + i] * volume[i]
        g_mass[label] += x[masses + i]
    return g_volume, g_energy, g_mass


@kernel
def groups(c: tuple, cc: tuple, x: np.ndarray, segment: int
           ) -> tuple[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                      np.ndarray, np.ndarray]:
    """Return the segment's topology (turns, cell across the contact line, labels), the
    control volumes and their rates, and each group's volume, sum of P V and mass."""
    turns, across, labels = topology(cc, segment)
    volume, rate = cv_volumes(c, cc, x[PHI], turns, across)
    g_volume, g_energy, g_mass = group_sums(x, labels, volume, int(cc[CC_VANES]) + 3)
    return turns, across, labels, volume, rate, g_volume, g_energy, g_mass


@kernel
def port_view(x: np.ndarray, p_a: float, p_b: float, m_a: float, m_b: float) -> Vector:
    """Return the lumped model's 12-slot state with the ports' pressures and masses, for
    the lumped kernels of the valves and spools."""
    return (x[PHI], x[OMEGA], p_a, p_b, m_a, m_b, x[M_SUPPLIED], x[M_EXHAUSTED], x[SPOOL_A],
            x[SPOOL_A_RATE], x[SPOOL_B], x[SPOOL_B_RATE])


@kernel
def _upstream(flow_rate: float, from_temperature: float, to_temperature: float) -> float:
    """Return T w of a flow w from one group to another at its upstream temperature."""
    return flow_rate * (from_temperature if flow_rate > 0.0 else to_temperature)


@kernel
def cell_derivatives_k(c: tuple, cc: tuple, x: np.ndarray, segment: int, stuck: bool,
                       direction: float, valve_a: float, valve_b: float,
                       load: float) -> np.ndarray:
    """Return dx/dt of the cell model (module docstring; the port slots' rates are 0)."""
    th, chambers = c[C_THERMO], c[C_CHAMBERS]
    n = int(cc[CC_VANES])
    count = n + 3
    masses = CV_PRESSURES + count
    turns, across, labels, volume, rate, g_volume, g_energy, g_mass = groups(c, cc, x,
                                                                             segment)
    group_b = labels[n + 2]
    p_a, p_b = g_energy[0] / g_volume[0], g_energy[group_b] / g_volume[group_b]
    ports = port_view(x, p_a, p_b, g_mass[0], g_mass[group_b])
    rate_a, accel_a, rate_b, accel_b = spool_rates_k(c, ports, valve_a, valve_b)
    spool_a, spool_b = spool_positions_k(c, ports, valve_a, valve_b)
    w_a, w_b = valve_flows_k(c, ports, g_volume[0], g_volume[group_b], spool_a, spool_b)
    omega = x[OMEGA]
    dx = np.zeros(masses + count)
    if not stuck:
        # (3.20) summed over the vanes, as sum_i P_i dV_i/dphi (cell_torque).
        applied = load
        for i in range(count):
            applied += x[CV_PRESSURES + i] * rate[i]
        dx[PHI] = omega
        dx[OMEGA] = (applied - friction.sliding_torque(c[C_FRICTION], omega, direction)) \
            * th[TH_INV_INERTIA]
    energy = th[TH_ENERGY] != 0.0
    r_gas, t_s = th[TH_GAS_CONSTANT], th[TH_SUPPLY_TEMPERATURE]
    temperature = np.full(count, t_s)
    if energy:
        for j in range(count):
            if g_mass[j] > 0.0:
                temperature[j] = g_energy[j] / (g_mass[j] * r_gas)
    inflow = np.zeros(count)                  # mass flow into each group, kg/s
    enthalpy = np.zeros(count)                # T w of it, K kg/s
    inflow[0] += w_a
    enthalpy[0] += w_a * (t_s if w_a > 0.0 else temperature[0])
    inflow[group_b] += w_b
    enthalpy[group_b] += w_b * (t_s if w_b > 0.0 else temperature[group_b])
    exhaust = chambers[CH_EXHAUST]
    leak_a = (chambers[CH_EXTERNAL_LEAKAGE] + chambers[CH_LEAK_A]) * (p_a - exhaust)
    leak_b = chambers[CH_EXTERNAL_LEAKAGE] * (p_b - exhaust)
    inflow[0] -= leak_a
    enthalpy[0] -= _upstream(leak_a, temperature[0], t_s)
    inflow[group_b] -= leak_b
    enthalpy[group_b] -= _upstream(leak_b, temperature[group_b], t_s)
    if group_b != 0:
        leak_ab = chambers[CH_INTERNAL_LEAKAGE] * (p_a - p_b)
        inflow[0] -= leak_ab
        inflow[group_b] += leak_ab
        h_ab = _upstream(leak_ab, temperature[0], temperature[group_b])
        enthalpy[0] -= h_ab
        enthalpy[group_b] += h_ab
    if cc[CC_TIP] > 0.0:
        for k in range(n):
            behind = behind_of(k, n, across)
            a, b = labels[behind], labels[k]
            if a != b:
                tip = cc[CC_TIP] * (x[CV_PRESSURES + behind] - x[CV_PRESSURES + k])
                inflow[a] -= tip
                inflow[b] += tip
                h_tip = _upstream(tip, temperature[a], temperature[b])
                enthalpy[a] -= h_tip
                enthalpy[b] += h_tip
    dphi = dx[PHI]
    k_ratio = th[TH_K]
    # Wall heat of a group in proportion to its volume: heat_transfer is each lumped
    # chamber's, of half the swept volume on average.
    heat_share = th[TH_HEAT_TRANSFER] * (k_ratio - 1.0) * 2.0 / c[C_GEOMETRY][
        geometry.G_TOTAL_VOLUME]
    dp = np.zeros(count)
    g_rate = np.zeros(count)
    for i in range(count):
        g_rate[labels[i]] += rate[i] * dphi
    for j in range(count):
        if g_volume[j] > 0.0:
            pressure = g_energy[j] / g_volume[j]
            if energy:
                heat = heat_share * g_volume[j] * (th[TH_WALL_TEMPERATURE] - temperature[j])
                dp[j] = (k_ratio * r_gas * enthalpy[j] + heat
                         - k_ratio * pressure * g_rate[j]) / g_volume[j]
            else:
                dp[j] = (th[TH_KRT] * inflow[j] - k_ratio * pressure * g_rate[j]) \
                    / g_volume[j]                                   # (3.16)/(3.17)
    for i in range(count):
        j = labels[i]
        dx[CV_PRESSURES + i] = dp[j]
        if g_volume[j] > 0.0:
            density = g_mass[j] / g_volume[j]
            dx[masses + i] = density * rate[i] * dphi + volume[i] / g_volume[j] * (
                inflow[j] - density * g_rate[j])
    supplied, exhausted = air_drawn_k(spool_a, spool_b, w_a, w_b)
    dx[M_SUPPLIED] = supplied
    dx[M_EXHAUSTED] = exhausted + leak_a + leak_b
    dx[SPOOL_A], dx[SPOOL_A_RATE], dx[SPOOL_B], dx[SPOOL_B_RATE] = \
        rate_a, accel_a, rate_b, accel_b
    return dx


@kernel
def mix_groups(c: tuple, cc: tuple, x: np.ndarray, segment: int) -> None:
    """Mix the gas of each group (P = sum P_i V_i / sum V_i, mass at one density) and
    refresh the port slots, in place."""
    n = int(cc[CC_VANES])
    count = n + 3
    masses = CV_PRESSURES + count
    _, _, labels, volume, _, g_volume, g_energy, g_mass = groups(c, cc, x, segment)
    for i in range(count):
        j = labels[i]
        if g_volume[j] > 0.0:
            x[CV_PRESSURES + i] = g_energy[j] / g_volume[j]
            x[masses + i] = g_mass[j] * volume[i] / g_volume[j]
    group_b = labels[n + 2]
    x[P_A], x[P_B] = x[CV_PRESSURES + n + 1], x[CV_PRESSURES + n + 2]
    x[M_A], x[M_B] = g_mass[0], g_mass[group_b]


@kernel
def refresh_ports(cc: tuple, x: np.ndarray, segment: int) -> None:
    """Set the port slots P_A, P_B, M_A, M_B from the control volumes, in place."""
    n = int(cc[CC_VANES])
    count = n + 3
    _, _, labels = topology(cc, segment)
    m_a = m_b = 0.0
    for i in range(count):
        if labels[i] == 0:
            m_a += x[CV_PRESSURES + count + i]
        if labels[i] == labels[n + 2]:
            m_b += x[CV_PRESSURES + count + i]
    x[P_A], x[P_B] = x[CV_PRESSURES + n + 1], x[CV_PRESSURES + n + 2]
    x[M_A], x[M_B] = m_a, m_b


@kernel
def crossing_k(c: tuple, cc: tuple, x: np.ndarray, old: int, new: int) -> np.ndarray:
    """Return the state after phi passes from segment ``old`` to ``new``.

    When a vane passes the contact line, the part of the cell that has shrunk to zero
    goes (its remaining mass, round-off, to its port's dead volume), the part that
    grows from zero is created on the other port at that port's pressure, and the cell
    whose part survives is whole again. Then every group is mixed (:func:`mix_groups`).
    """
    x = x.copy()
    n = int(cc[CC_VANES])
    count = n + 3
    masses = CV_PRESSURES + count
    _, old_across, _ = topology(cc, old)
    _, new_across, _ = topology(cc, new)
    if new_across != old_across:
        past = n
        if new_across == (old_across - 1) % n:
            # Forward: vane old_across has reached pi; its cell's part behind the line
            # is gone and the part past the line is the whole cell now.
            x[masses + n + 2] += x[masses + old_across]
            x[CV_PRESSURES + old_across] = x[CV_PRESSURES + past]
            x[masses + old_across] = x[masses + past]
            x[CV_PRESSURES + past] = x[CV_PRESSURES + n + 1]
            x[masses + past] = 0.0
        else:
            # Backward: vane new_across has gone back past -pi; the cell's part past the
            # line (the old one's) is gone, the new cell's is all of it.
            x[masses + n + 1] += x[masses + past]
            x[CV_PRESSURES + past] = x[CV_PRESSURES + new_across]
            x[masses + past] = x[masses + new_across]
            x[CV_PRESSURES + new_across] = x[CV_PRESSURES + n + 2]
            x[masses + new_across] = 0.0
    mix_groups(c, cc, x, new)
    return x


@kernel
def applied_torque_cells_k(c: tuple, cc: tuple, x: np.ndarray, segment: int,
                           load: float) -> float:
    """Return drive torque plus load torque in N m."""
    turns, across, _ = topology(cc, segment)
    return cell_torque(c, cc, x, turns, across) + load


@kernel
def direction_k(c: tuple, cc: tuple, x: np.ndarray, segment: int, load: float) -> float:
    """Return +1 or -1, the direction the rotor moves (or, at rest, starts to move) in."""
    if x[OMEGA] != 0.0:
        return math.copysign(1.0, x[OMEGA])
    return math.copysign(1.0, applied_torque_cells_k(c, cc, x, segment, load))


@kernel
def stuck_cells_k(c: tuple, cc: tuple, x: np.ndarray, segment: int, load: float) -> bool:
    """Return True if the rotor is at rest and stiction holds it."""
    return x[OMEGA] == 0.0 and friction.holds(
        c[C_FRICTION], applied_torque_cells_k(c, cc, x, segment, load))


@kernel
def cell_guard(c: tuple, cc: tuple, kind: int, x: np.ndarray, segment: int,
               direction: float, load: float) -> float:
    """Return the guard of an event: negative before it, crossing zero upwards at it."""
    if kind == SEGMENT_UP:
        return x[PHI] - segment_start(cc, segment + 1)
    if kind == SEGMENT_DOWN:
        return segment_start(cc, segment) - x[PHI]
    if kind == BREAKAWAY:
        return (abs(applied_torque_cells_k(c, cc, x, segment, load))
                - c[C_FRICTION][friction.FR_STICTION])
    return guard(c, kind, port_view(x, x[P_A], x[P_B], x[M_A], x[M_B]), 0, True, direction,
                 load)


@kernel
def cell_event_k(c: tuple, cc: tuple, kind: int, x: np.ndarray, segment: int,
                 load: float) -> tuple[np.ndarray, int, bool]:
    """Return (x, segment, stuck) after the transition of an event at state x."""
    if kind == SEGMENT_UP or kind == SEGMENT_DOWN:
        new = segment + 1 if kind == SEGMENT_UP else segment - 1
        return crossing_k(c, cc, x, segment, new), new, False
    x = x.copy()
    if kind == ZERO_SPEED:
        x[OMEGA] = 0.0
        return x, segment, stuck_cells_k(c, cc, x, segment, load)
    if kind == BREAKAWAY:
        return x, segment, False
    limit = c[C_SPOOLS][SP_LIMIT]
    slot = SPOOL_A if kind == SPOOL_A_STOP else SPOOL_B
    x[slot] = math.copysign(limit, x[slot])
    x[slot + 1] = 0.0
    return x, segment, stuck_cells_k(c, cc, x, segment, load)


@kernel
def cell_command_k(c: tuple, cc: tuple, x: np.ndarray, segment: int, valve_a: float,
                   valve_b: float, load: float) -> tuple[np.ndarray, bool]:
    """Return (x, stuck) with new inputs: ideal valves take the command at once."""
    x = x.copy()
    if c[C_SPOOLS][0] == 0.0:
        x[SPOOL_A], x[SPOOL_A_RATE], x[SPOOL_B], x[SPOOL_B_RATE] = valve_a, 0.0, valve_b, 0.0
    return x, stuck_cells_k(c, cc, x, segment, load)


#: Columns of the samples of :meth:`CellIntegrator.sample` after SAMPLE_COLUMNS: one
#: pressure per cell (``p_cell_0`` ... ``p_cell_{N-1}``, :func:`cell_pressures_k`).
def cell_columns(vanes: int) -> tuple[str, ...]:
    """Return the names of the cell pressure columns of an N-vane motor."""
    return tuple(f'p_cell_{k}' for k in range(vanes))


@kernel
def cell_pressures_k(c: tuple, cc: tuple, x: np.ndarray, segment: int) -> np.ndarray:
    """Return the pressure of each cell k in Pa: of its control volume, and for the cell
    across the contact line the volume-weighted mean of its two parts (the pressure its
    gas would have mixed)."""
    n = int(cc[CC_VANES])
    turns, across, _ = topology(cc, segment)
    volume, _ = cv_volumes(c, cc, x[PHI], turns, across)
    pressures = x[CV_PRESSURES:CV_PRESSURES + n].copy()
    total = volume[across] + volume[n]
    if total > 0.0:
        pressures[across] = (x[CV_PRESSURES + across] * volume[across]
                             + x[CV_PRESSURES + n] * volume[n]) / total
    return pressures


@kernel
def cell_outputs_k(c: tuple, cc: tuple, x: np.ndarray, segment: int, valve_a: float,
                   valve_b: float) -> tuple[float, float, float, float, float, float, float,
                                            float, float]:
    """Return the ports' group volumes, the torque, the spools, the valve flows and the
    ports' temperatures (:meth:`CellMotorModel.outputs`)."""
    n = int(cc[CC_VANES])
    turns, across, labels, _, _, g_volume, g_energy, g_mass = groups(c, cc, x, segment)
    group_b = labels[n + 2]
    ports = port_view(x, x[P_A], x[P_B], g_mass[0], g_mass[group_b])
    spool_a, spool_b = spool_positions_k(c, ports, valve_a, valve_b)
    mdot_a, mdot_b = valve_flows_k(c, ports, g_volume[0], g_volume[group_b], spool_a,
                                   spool_b)
    r_gas = c[C_THERMO][TH_GAS_CONSTANT]
    return (g_volume[0], g_volume[group_b], cell_torque(c, cc, x, turns, across), spool_a,
            spool_b, mdot_a, mdot_b, g_energy[0] / (g_mass[0] * r_gas),
            g_energy[group_b] / (g_mass[group_b] * r_gas))


@kernel
def _write_row(c: tuple, cc: tuple, row: np.ndarray, t: float, x: np.ndarray, segment: int,
               valve_a: float, valve_b: float) -> None:
    v_a, v_b, torque, spool_a, spool_b, mdot_a, mdot_b, _, _ = cell_outputs_k(
        c, cc, x, segment, valve_a, valve_b)
    row[0], row[1], row[2], row[3], row[4] = t, x[PHI], x[OMEGA], x[P_A], x[P_B]
    row[5], row[6], row[7], row[8], row[9] = v_a, v_b, torque, mdot_a, mdot_b
    row[10], row[11], row[12], row[13] = x[M_A], x[M_B], x[M_SUPPLIED], x[M_EXHAUSTED]
    row[14], row[15] = spool_a, spool_b
    row[16:] = cell_pressures_k(c, cc, x, segment)


# The cell model's operations of the integrators' shared step loop
# (integrators.integrate_hybrid_k, model_*): its kernels on m = (c, cc), the array state
# and mode = (segment, True, stuck).


@model_command.register(True)
@kernel
def _cell_command(m: tuple, x: np.ndarray, mode: tuple, valve_a: float, valve_b: float,
                  load: float) -> tuple:
    x, stuck = cell_command_k(m[0], m[1], x, mode[0], valve_a, valve_b, load)
    return x, (mode[0], True, stuck)


@model_direction.register(True)
@kernel
def _cell_direction(m: tuple, x: np.ndarray, mode: tuple, load: float) -> float:
    return direction_k(m[0], m[1], x, mode[0], load)


@model_rhs.register(True)
@kernel
def _cell_rhs(m: tuple, x: np.ndarray, mode: tuple, direction: float, valve_a: float,
              valve_b: float, load: float) -> np.ndarray:
    return cell_derivatives_k(m[0], m[1], x, mode[0], mode[2], direction, valve_a, valve_b,
                              load)


@model_stiffness.register(True)
@kernel
def _cell_stiffness(m: tuple, x: np.ndarray, mode: tuple, valve_a: float,
                    valve_b: float) -> float:
    """Return the lumped model's pressure stiffness of the ports' groups."""
    _, _, labels, _, _, g_volume, _, _ = groups(m[0], m[1], x, mode[0])
    return pressure_stiffness_k(m[0], port_view(x, x[P_A], x[P_B], x[M_A], x[M_B]),
                                g_volume[0], g_volume[labels[int(m[1][CC_VANES]) + 2]],
                                valve_a, valve_b)


@model_finite.register(True)
@kernel
def _cell_finite(m: tuple, x: np.ndarray) -> bool:
    """Return True if every state is finite and every pressure positive."""
    count = int(m[1][CC_VANES]) + 3
    if not np.all(np.isfinite(x)):
        return False
    for i in range(count):
        if x[CV_PRESSURES + i] <= 0.0:
            return False
    return True


@model_guard.register(True)
@kernel
def _cell_guard(m: tuple, kind: int, x: np.ndarray, mode: tuple, direction: float,
                load: float) -> float:
    return cell_guard(m[0], m[1], kind, x, mode[0], direction, load)


@model_event.register(True)
@kernel
def _cell_event(m: tuple, kind: int, x: np.ndarray, mode: tuple, load: float) -> tuple:
    x, segment, stuck = cell_event_k(m[0], m[1], kind, x, mode[0], load)
    return x, (segment, True, stuck)


@model_accepted.register(True)
@kernel
def _cell_accepted(m: tuple, x: np.ndarray, mode: tuple) -> np.ndarray:
    """Return x with its port slots refreshed (their rates are 0 inside a step)."""
    x = x.copy()
    refresh_ports(m[1], x, mode[0])
    return x


@model_write.register(True)
@kernel
def _cell_write(m: tuple, row: np.ndarray, t: float, x: np.ndarray, mode: tuple,
                valve_a: float, valve_b: float) -> None:
    """Write a row of a state, inside a step too (its port slots refreshed first)."""
    _write_row(m[0], m[1], row, t, _cell_accepted(m, x, mode), mode[0], valve_a, valve_b)


@kernel
def integrate_cells_k(c: tuple, cc: tuple, method: int, x: np.ndarray, segment: int,
                      stuck: bool, valve_a: float, valve_b: float, load: float,
                      duration: float, h: float, max_step: float, rtol: float,
                      atol: np.ndarray,
                      tolerance: float) -> tuple[bool, np.ndarray, int, bool, float, float]:
    """Integrate over ``duration``: :func:`~airmotor_sim.physics.integrators.integrate_hybrid_k`,
    the lumped model's step loop, on the cell model's state.

    Returns
    -------
    tuple
        (ok, x, segment, stuck, elapsed, h): ``h`` the step proposed for what follows.
    """
    ok, x, mode, elapsed, h, _ = integrate_hybrid_k(
        (c, cc), method, 0.0, x, (segment, True, stuck), valve_a, valve_b, load, duration,
        h, max_step, rtol, atol, tolerance, np.empty((0, 0)), math.inf)
    return ok, x, mode[0], mode[2], elapsed, h


@kernel
def sample_cells_k(c: tuple, cc: tuple, method: int, t: float, x: np.ndarray, segment: int,
                   stuck: bool, valve_a: float, valve_b: float, load: float,
                   interval: float, rows: np.ndarray, max_step: float, rtol: float,
                   atol: np.ndarray,
                   tolerance: float) -> tuple[bool, np.ndarray, int, bool, int]:
    """Advance ``len(rows) - 1`` intervals, a row (SAMPLE_COLUMNS, then the cell
    pressures) at each end, as the lumped integrators sample: RK4 interval by interval
    as the node's ticks, BS3 in one call with the rows interpolated; (ok, x, segment,
    stuck, rows written)."""
    mode = (segment, True, stuck)
    if method == RK4:
        ok, x, mode, written = sample_intervals_k(
            (c, cc), t, x, mode, valve_a, valve_b, load, interval, rows,
            max_step, rtol, atol, tolerance)
    else:
        ok, x, mode, _, _, written = integrate_hybrid_k(
            (c, cc), method, t, x, mode, valve_a, valve_b, load,
            (rows.shape[0] - 1) * interval, 0.0, max_step, rtol, atol, tolerance, rows,
            interval)
    return ok, x, mode[0], mode[2], written


@dataclass(frozen=True)
class CellState(MotorState):
    """State of the cell model at time ``t``: a
    :class:`~airmotor_sim.physics.model.MotorState` with a longer ``x``.

    ``x`` holds the lumped model's 12 slots (P_A, P_B, M_A, M_B those of the ports: ``p_a``
    and ``p_b`` are the pressures at the ports), then the N + 3 control volumes'
    pressures and masses (module docstring). ``mode.sector`` is the segment;
    ``mode.a_drives`` is unused (True).
    """

    def __post_init__(self) -> None:
        if len(self.x) < STATE_SIZE + 2 * 6 or (len(self.x) - STATE_SIZE) % 2:
            raise ValueError(f'a cell state has {STATE_SIZE} + 2 (N + 3) continuous values, '
                             f'not {len(self.x)}')

    def is_finite(self) -> bool:
        """Return True if every continuous state is finite and every pressure positive."""
        count = (len(self.x) - STATE_SIZE) // 2
        return (all(math.isfinite(v) for v in self.x)
                and all(p > 0.0 for p in self.x[STATE_SIZE:STATE_SIZE + count]))


class CellMotorModel:
    """The motor with every cell its own control volume (module docstring).

    Offers what motor_node's plant and the offline simulator use of
    :class:`~airmotor_sim.physics.model.AirMotorModel`; the valves, friction,
    leakage and thermodynamic constants are that model's (:attr:`lumped`).

    Parameters
    ----------
    params : MotorParams
        A validated parameter set (``volume_model`` may be anything; the cells are used).
    """

    def __init__(self, params: MotorParams) -> None:
        self.params = params
        #: The lumped exact model of the same motor: its constants drive the valves,
        #: friction, leakage and thermodynamics of the cells too.
        self.lumped = AirMotorModel(params.replace(volume_model='exact'))
        self.geometry = self.lumped.geometry
        self.constants = self.lumped.constants
        pitch = 2.0 * math.pi / params.vanes
        a_end, b_start = params.port_arcs
        crossings = sorted({round(angle % pitch, 12) % pitch
                            for angle in (a_end, b_start, math.pi)})
        #: The cells' constants (slots CC_*), always three crossing slots (the unused
        #: ones repeat the last), so that the kernels' types depend on nothing but N.
        self.cell_constants = (pitch, a_end, b_start, params.tip_leakage,
                               float(params.vanes), float(len(crossings)),
                               *(crossings + crossings[-1:] * (3 - len(crossings))))
        self.vanes = params.vanes
        self.size = STATE_SIZE + 2 * (params.vanes + 3)
        self._rt = params.gas_constant * params.supply_temperature

    def segment_of(self, phi: float) -> int:
        """Return the segment (connectivity interval) of the rotor angle phi."""
        return segment_of(self.cell_constants, phi)

    def topology(self, phi: float) -> tuple[np.ndarray, int, np.ndarray]:
        """Return (turns, cell across the contact line, group labels) at phi."""
        return topology(self.cell_constants, self.segment_of(phi))

    def control_volumes(self, phi: float) -> tuple[np.ndarray, np.ndarray]:
        """Return the N + 3 control volumes (m^3) and dV/dphi (m^3/rad) at phi."""
        turns, across, _ = self.topology(phi)
        return cv_volumes(self.constants, self.cell_constants, phi, turns, across)

    def blow_by(self, phi: float) -> bool:
        """Return True if a cell connects port A and port B at the rotor angle phi."""
        return bool(self.topology(phi)[2][self.vanes + 2] == 0)

    def initial_state(self, t: float = 0.0) -> CellState:
        """Return the state at start or after a reset, valves closed.

        Port A's gas at ``initial_pressure_a``, port B's at ``initial_pressure_b``,
        trapped cells at the exhaust pressure, mixed where a cell joins the ports;
        masses P V / (R T_s).
        """
        p = self.params
        segment = self.segment_of(p.initial_angle)
        turns, across, labels = topology(self.cell_constants, segment)
        volume, _ = cv_volumes(self.constants, self.cell_constants, p.initial_angle, turns,
                               across)
        count = self.vanes + 3
        start = {0: p.start_pressure_a, 1: p.start_pressure_b}
        pressures = np.array([start.get(int(label), p.exhaust_pressure)
                              for label in labels])
        if labels[self.vanes + 2] == 0:
            pressures[self.vanes + 2] = p.start_pressure_b
        x = np.zeros(self.size)
        x[PHI], x[OMEGA] = p.initial_angle, p.initial_velocity
        x[CV_PRESSURES:CV_PRESSURES + count] = pressures
        x[CV_PRESSURES + count:] = pressures * volume / self._rt
        mix_groups(self.constants, self.cell_constants, x, segment)
        stuck = stuck_cells_k(self.constants, self.cell_constants, x, segment, 0.0)
        return CellState(t, tuple(x.tolist()), Mode(segment, True, stuck))

    def cell_pressures(self, state: CellState) -> np.ndarray:
        """Return the N cell pressures in Pa (:func:`cell_pressures_k`)."""
        return cell_pressures_k(self.constants, self.cell_constants, np.array(state.x),
                                state.mode.sector)

    def applied_torque(self, state: CellState, command: ValveCommand) -> float:
        """Return drive torque plus load torque in N m (friction not included)."""
        return applied_torque_cells_k(self.constants, self.cell_constants,
                                      np.array(state.x), state.mode.sector,
                                      command.load_torque)

    def outputs(self, state: CellState, command: ValveCommand) -> MotorOutputs:
        """Return volumes (of the ports' gas), torque and mass flows of a state.

        ``dva_dphi`` is NaN: no single vane bounds the ports' gas (the torque is summed
        over the vanes).
        """
        v_a, v_b, torque, spool_a, spool_b, mdot_a, mdot_b, t_a, t_b = cell_outputs_k(
            self.constants, self.cell_constants, np.array(state.x), state.mode.sector,
            command.valve_a, command.valve_b)
        return MotorOutputs(v_a=v_a, v_b=v_b, dva_dphi=math.nan, torque=torque,
                            mdot_a=mdot_a, mdot_b=mdot_b, temperature_a=t_a,
                            temperature_b=t_b, spool_a=spool_a, spool_b=spool_b)

    def gas_energy(self, state: CellState) -> float:
        """Return the internal energy sum(P_i V_i) / (k - 1) of the gas in J."""
        count = self.vanes + 3
        volume, _ = self.control_volumes_of(state)
        pressures = np.array(state.x[CV_PRESSURES:CV_PRESSURES + count])
        return float(pressures @ volume) / (self.params.heat_capacity_ratio - 1.0)

    def gas_mass(self, state: CellState) -> float:
        """Return the gas mass in the motor and its dead volumes in kg."""
        count = self.vanes + 3
        return float(sum(state.x[CV_PRESSURES + count:]))

    def control_volumes_of(self, state: CellState) -> tuple[np.ndarray, np.ndarray]:
        """Return the control volumes and dV/dphi of a state (its own segment)."""
        turns, across, _ = topology(self.cell_constants, state.mode.sector)
        return cv_volumes(self.constants, self.cell_constants, state.phi, turns, across)

    def disturbed_constants(self, supply_pressure: float, leak_a: float) -> tuple:
        """Return the constants under motor_node's plant faults
        (:meth:`AirMotorModel.disturbed_constants`)."""
        return self.lumped.disturbed_constants(supply_pressure, leak_a)

    def fast_rates(self, samples: int = 512) -> dict[str, float]:
        """Return the lumped model's fast rates (:meth:`AirMotorModel.fast_rates`)."""
        return self.lumped.fast_rates(samples)

    def spool_position(self, state: CellState, valve: str) -> float:
        """Return the spool displacement of valve ``valve`` ('a' or 'b') in m."""
        return state.x[SPOOL_A if valve == 'a' else SPOOL_B]

    def hold_spool(self, state: CellState, valve: str) -> CellState:
        """Return ``state`` with the spool of valve ``valve`` stopped (velocity 0)."""
        rate = SPOOL_A_RATE if valve == 'a' else SPOOL_B_RATE
        x = state.x
        return CellState(state.t, x[:rate] + (0.0,) + x[rate + 1:], state.mode)

    def rebase(self, state: CellState, command: ValveCommand) -> CellState:
        """Carry a state over to this model's parameters (N unchanged): the segment is
        recomputed and the groups mixed; stiction re-evaluated."""
        x = np.array(state.x)
        segment = self.segment_of(state.phi)
        mix_groups(self.constants, self.cell_constants, x, segment)
        stuck = stuck_cells_k(self.constants, self.cell_constants, x, segment,
                              command.load_torque)
        return CellState(state.t, tuple(x.tolist()), Mode(segment, True, stuck))


def cell_state_scale(model: CellMotorModel) -> np.ndarray:
    """Return the scale of each state for the absolute tolerances (as
    :func:`~airmotor_sim.physics.integrators.state_scale`): the cells' pressures at the
    supply pressure, their masses at the gas of both chambers at supply pressure."""
    lumped = state_scale(model.lumped)
    count = model.vanes + 3
    return np.concatenate([lumped, np.full(count, lumped[P_A]), np.full(count, lumped[M_A])])


@dataclass(frozen=True)
class CellIntegrator:
    """The integrators of :mod:`airmotor_sim.physics.integrators` for the cell model.

    Parameters
    ----------
    model : CellMotorModel
        The model.
    max_step : float
        RK4's step, or BS3's largest step, in s.
    method : int
        ``RK4`` (motor_node's fixed step, the default) or ``BS3`` (offline).
    rtol, atol, event_tolerance : float
        As :class:`~airmotor_sim.physics.integrators.FixedStepIntegrator`'s.
    """

    model: CellMotorModel
    max_step: float = 1e-4
    method: int = RK4
    rtol: float = field(default=1e-6, kw_only=True)
    atol: float = field(default=1e-6, kw_only=True)
    event_tolerance: float = field(default=1e-10, kw_only=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, '_atol', self.atol * cell_state_scale(self.model))
        # The kernel compiled for these argument types, called without numba's dispatch
        # (as the lumped integrators do): the node calls advance at every tick.
        state, command = self.model.initial_state(), ValveCommand()
        object.__setattr__(self, '_kernel', jit.specialised(
            integrate_cells_k, self.model.constants, self.model.cell_constants, self.method,
            np.array(state.x), state.mode.sector, state.mode.stuck, command.valve_a,
            command.valve_b, command.load_torque, 0.0, 0.0, self.max_step, self.rtol,
            self._atol, self.event_tolerance))

    def _result(self, start: CellState, duration: float, ok: bool, x: np.ndarray,
                segment: int, stuck: bool, elapsed: float) -> CellState:
        if not ok:
            raise NonFiniteStateError(
                f'non-finite or non-positive state of the cell model at '
                f't = {start.t + elapsed:.6f} s, from phi={x[PHI]!r}, omega={x[OMEGA]!r}')
        return CellState(start.t + duration, tuple(x.tolist()), Mode(segment, True, stuck))

    def advance(self, state: CellState, command: ValveCommand, duration: float,
                constants: tuple | None = None) -> CellState:
        """Integrate from ``state`` over ``duration`` s with constant inputs.

        ``constants``: disturbed constants (:meth:`CellMotorModel.disturbed_constants`).

        Raises
        ------
        NonFiniteStateError
            As :meth:`FixedStepIntegrator.advance`.
        """
        mode = state.mode
        ok, x, segment, stuck, elapsed, _ = self._kernel(
            self.model.constants if constants is None else constants,
            self.model.cell_constants, self.method, np.array(state.x), mode.sector,
            mode.stuck, command.valve_a, command.valve_b, command.load_torque, duration, 0.0,
            self.max_step, self.rtol, self._atol, self.event_tolerance)
        return self._result(state, duration, ok, x, segment, stuck, elapsed)

    def sample(self, state: CellState, command: ValveCommand, interval: float,
               count: int) -> tuple[np.ndarray, CellState]:
        """Advance ``count`` intervals, recording a row after each.

        Returns
        -------
        rows : numpy.ndarray
            Shape (count + 1, len(SAMPLE_COLUMNS) + N): SAMPLE_COLUMNS, then the cell
            pressures (:func:`cell_columns`).
        final : CellState
            The state at ``state.t + count * interval``.
        """
        rows = np.empty((count + 1, len(SAMPLE_COLUMNS) + self.model.vanes))
        mode = state.mode
        ok, x, segment, stuck, written = sample_cells_k(
            self.model.constants, self.model.cell_constants, self.method, state.t,
            np.array(state.x), mode.sector, mode.stuck, command.valve_a, command.valve_b,
            command.load_torque, interval, rows, self.max_step, self.rtol, self._atol,
            self.event_tolerance)
        return rows, self._result(state, count * interval, ok, x, segment, stuck,
                                  (written - 1) * interval)




def motor_model(params: MotorParams) -> AirMotorModel | CellMotorModel:
    """Return the model ``params.volume_model`` selects: the cells or the lumped model."""
    return CellMotorModel(params) if params.volume_model == 'cells' else AirMotorModel(params)


def node_integrator(model: AirMotorModel | CellMotorModel,
                    max_step: float) -> FixedStepIntegrator | CellIntegrator:
    """Return motor_node's integrator (RK4 at ``max_step``) for either model."""
    if isinstance(model, CellMotorModel):
        return CellIntegrator(model, max_step)
    return FixedStepIntegrator(model, max_step)
