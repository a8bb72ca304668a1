"""A vane motor scaled to a datasheet: the start and the bounds of the calibration.

A datasheet gives a motor's torque, speed, power and air consumption, not its size. A
fit that only stretches the base's vanes (the paper's 73 mm bore with a 19 mm vane for a
0.5 kW motor) reproduces the figures with the wrong physics: valves far too large, losses
far from their own laws, a free speed set by viscous drag, and so the wrong behaviour at
any other supply pressure. So the motor is first *scaled* to the sheet with the laws
below (docs/characteristics.md, "Scaling laws"), and the calibration
(:mod:`airmotor_sim.characteristics.calibrate`) then fits a few factors within physical
bounds around it. The base params file gives the design's proportions (vanes,
e/B, r/(B - e), sealing angle), its valve and thermal models, and the quantities that
are scaled from it.

A :class:`Design` is what the fit varies; :func:`design_params` turns it into
parameters, :func:`start_design` is the motor scaled to a sheet, and
:func:`physical_estimates` gives the losses a motor of given dimensions has by their laws
(the plausibility check compares a result with them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from airmotor_sim.characteristics.measure import zero_speed_friction
from airmotor_sim.physics.flow import Valve, mass_flow
from airmotor_sim.physics.geometry import ChamberGeometry
from airmotor_sim.physics.params import MotorParams

#: Rotor length over bore diameter L / (2 B) of the scaled motor, and its usual range
#: (the paper's motor 0.61; industrial vane motors up to about 2 for slim fast rotors).
ASPECT = 1.0
ASPECT_RANGE = (0.4, 2.0)
#: Eccentricity over bore radius e / B: its usual range (the paper's motor 0.11).
ECCENTRICITY_RANGE = (0.05, 0.15)

#: Vanes: height and thickness as fractions of the bore radius (the paper's motor: about
#: 15 mm by 3.5 mm at B = 36.5 mm), density of carbon or phenolic resin vanes (kg/m^3),
#: friction coefficient of their tips on the stator (lubricated carbon on steel).
VANE_HEIGHT = 0.4
VANE_THICKNESS = 0.1
VANE_DENSITY = 1800.0
VANE_TIP_FRICTION = 0.15
#: Plausible range of the vane friction over its estimate: tip friction coefficients of
#: 0.05 to 0.45, or vanes a third to three times as heavy.
VANE_FRICTION_RANGE = (1.0 / 3.0, 3.0)
#: Vane-tip and side clearance of the leakage paths (m), and the range that a factor on
#: the estimate stands for (h^3: 10 um to 25 um is 0.30 to 4.6 times the estimate at 15).
CLEARANCE = 15e-6
CLEARANCE_RANGE = (10e-6, 25e-6)
LEAKAGE_RANGE = ((CLEARANCE_RANGE[0] / CLEARANCE) ** 3, (CLEARANCE_RANGE[1] / CLEARANCE) ** 3)
#: Dynamic viscosity of air at room temperature, Pa s.
AIR_VISCOSITY = 1.8e-5
#: External leakage (shaft, end plates) as a fraction of the internal.
EXTERNAL_LEAKAGE_SHARE = 1.0 / 12.0

#: Valve capacity (choked flow at the rated supply pressure into the exhaust pressure)
#: over the air consumption at free speed of the scaled motor: the ports and valves pass
#: the free-speed flow with the pressure drop that limits the free speed.
CAPACITY_RATIO = 1.6
#: Air consumption at free speed over that at maximum power, when the sheet does not
#: give it (the model's port-limited motors: 1.5 to 1.7; Atlas Copco: highest at free
#: speed).
FREE_AIR_RATIO = 1.65
#: Plausible range of the valve capacity over the model's air consumption at free speed
#: ("of the order of the consumption": a valve cannot pass less than the motor uses).
CAPACITY_RANGE = (1.0, 4.0)
#: Viscous drag of the bearings and seals at the free speed over the stall torque:
#: the scaled motor's, and the largest a plausible motor has (its free speed is set by
#: the air it gets, not by drag).
VISCOUS_SHARE = 0.03
VISCOUS_SHARE_MAX = 0.15
#: Range of the dry friction (breakaway of vanes and seals, vane springs) around the
#: base's scaled with the torque (the realistic profile: 6.7 % of the stall torque), and
#: the largest share of the stall torque a plausible motor has (Hydraulics & Pneumatics:
#: the starting torque is about 75 % of the stall torque).
DRY_FRICTION_RANGE = (1.0 / 3.0, 3.0)
DRY_FRICTION_SHARE_MAX = 0.25
#: Stall torque over the torque at maximum power when the sheet gives no stall torque
#: (Atlas Copco, Hydraulics & Pneumatics: about 2).
STALL_OVER_MAX_POWER_TORQUE = 2.0


@dataclass(frozen=True)
class Design:
    """The few numbers a scaled motor is made from.

    Attributes
    ----------
    displacement : float
        Mean dV_a/dphi over a vane pitch in m^3/rad: the static torque per unit of
        pressure difference across the vanes.
    aspect : float
        L / (2 B).
    capacity : float
        Choked mass flow of each valve at full opening, rated supply pressure, kg/s.
    viscous_friction : float
        M_f in N m s/rad.
    dry_friction : float
        Stiction (and with it the Coulomb friction) as a multiple of the base's scaled
        with the displacement.
    vane_friction : float
        c_v as a multiple of its physical estimate.
    leakage : float
        Leakage conductances as a multiple of their physical estimate.
    """

    displacement: float
    aspect: float
    capacity: float
    viscous_friction: float
    dry_friction: float = 1.0
    vane_friction: float = 1.0
    leakage: float = 1.0


def _unit_displacement(params: MotorParams) -> float:
    """Return the mean dV_a/dphi over one pitch of the params' proportions at B = 1 m,
    L = 1 m (dV/dphi scales as L B^2 when every radial dimension scales with B)."""
    b = params.body_radius
    unit = SimpleNamespace(vanes=params.vanes, body_radius=1.0,
                           eccentricity=params.eccentricity / b,
                           rotor_radius=params.rotor_radius / b, vane_length=1.0,
                           sealing_angle=params.sealing_angle)
    geometry = ChamberGeometry(unit)
    low = geometry.sector_bounds(0, True)[0]
    pitch = 2.0 * math.pi / params.vanes
    angles = low + pitch * (np.arange(64) + 0.5) / 64
    return float(np.mean([geometry.volumes(float(a), geometry.sector_of(float(a), True),
                                           True)[2] for a in angles]))


def mean_displacement(params: MotorParams) -> float:
    """Return the mean dV_a/dphi over a vane pitch in m^3/rad."""
    return _unit_displacement(params) * params.vane_length * params.body_radius ** 2


def valve_capacity(params: MotorParams) -> float:
    """Return the choked flow of valve A fully open from the supply into a chamber at the
    exhaust pressure, kg/s: what the valve and port can pass at most."""
    valve = Valve(params, 'a')
    return mass_flow(valve.constants, params.max_spool_displacement,
                     params.exhaust_pressure)


def physical_estimates(params: MotorParams) -> dict[str, float]:
    """Return the losses a motor of these dimensions has by their laws.

    Parameters
    ----------
    params : MotorParams
        The vanes, dimensions, supply and exhaust pressures, R and T_s.

    Returns
    -------
    dict
        ``vane_friction`` (N m s^2): the vanes' centrifugal force m_v omega^2 r_c on the
        stator, times the tip friction coefficient and the bore radius,
        c_v = N mu m_v r_c B with m_v = rho_v L h t (h, t: :data:`VANE_HEIGHT`,
        :data:`VANE_THICKNESS` of B; r_c = B - h/2).
        ``internal_leakage`` (kg/(s Pa)): plane Poiseuille flow through the clearance h_c
        along the vane tip and the two side gaps of a vane, c = rho h_c^3 w / (12 mu l)
        with w = L + 2 h, l = t, rho the density at the mean of supply and exhaust
        pressure. ``external_leakage``: :data:`EXTERNAL_LEAKAGE_SHARE` of it.
    """
    b, length = params.body_radius, params.vane_length
    height, thickness = VANE_HEIGHT * b, VANE_THICKNESS * b
    vane_mass = VANE_DENSITY * length * height * thickness
    vane_friction = params.vanes * VANE_TIP_FRICTION * vane_mass * (b - 0.5 * height) * b
    density = 0.5 * (params.supply_pressure + params.exhaust_pressure) / (
        params.gas_constant * params.supply_temperature)
    leakage = density * CLEARANCE ** 3 * (length + 2.0 * height) / (
        12.0 * AIR_VISCOSITY * thickness)
    return {'vane_friction': vane_friction, 'internal_leakage': leakage,
            'external_leakage': EXTERNAL_LEAKAGE_SHARE * leakage}


def design_params(base: MotorParams, design: Design,
                  known: dict[str, float] | None = None) -> MotorParams:
    """Return the parameters of a design in the base's proportions.

    Parameters
    ----------
    base : MotorParams
        The design's proportions and models, at the rated supply pressure.
    design : Design
        Displacement, aspect, valve capacity and losses.
    known : dict, optional
        Dimensions the datasheet gives (``body_radius``, ``rotor_radius``,
        ``eccentricity``, ``vane_length``, m): they are kept, and the displacement sets
        the others (the aspect only if neither B nor L is known).

    Returns
    -------
    MotorParams
        Geometry: B from displacement = k L B^2 (k of the base's proportions) with
        L = 2 aspect B; e and r in the base's ratios to B. Scaled from the base: the
        inertia as r^4 L (a solid rotor, J = rho pi r^4 L / 2), the dry friction as the
        displacement (the torque), the dead volumes as the displacement, the wall heat
        transfer as the wall area B L, the Stribeck velocity as 1/B (a sliding speed at
        the vane tips). By their laws (:func:`physical_estimates`) times the design's
        factors: vane friction and leakage. The valve conductances give the capacity.
    """
    known = known or {}
    k = _unit_displacement(base)
    if 'body_radius' in known and 'vane_length' in known:
        b, length = known['body_radius'], known['vane_length']
    elif 'body_radius' in known:
        b = known['body_radius']
        length = design.displacement / (k * b * b)
    elif 'vane_length' in known:
        length = known['vane_length']
        b = math.sqrt(design.displacement / (k * length))
    else:
        b = (design.displacement / (2.0 * design.aspect * k)) ** (1.0 / 3.0)
        length = 2.0 * design.aspect * b
    ratio = b / base.body_radius
    e = known.get('eccentricity', base.eccentricity * ratio)
    r = known.get('rotor_radius', b - e - (base.body_radius - base.eccentricity
                                           - base.rotor_radius) * ratio)
    torque_ratio = design.displacement / mean_displacement(base)
    params = base.replace(
        body_radius=b, eccentricity=e, rotor_radius=r, vane_length=length,
        inertia=base.inertia * (r / base.rotor_radius) ** 4 * length / base.vane_length,
        stiction_torque=base.stiction_torque * torque_ratio * design.dry_friction,
        dead_volume_a=base.dead_volume_a * torque_ratio,
        dead_volume_b=base.dead_volume_b * torque_ratio,
        heat_transfer=base.heat_transfer * ratio * length / base.vane_length,
        stribeck_velocity=base.stribeck_velocity / ratio,
        viscous_friction=design.viscous_friction)
    estimates = physical_estimates(params)
    params = params.replace(
        vane_friction=design.vane_friction * estimates['vane_friction'],
        internal_leakage=design.leakage * estimates['internal_leakage'],
        external_leakage=design.leakage * estimates['external_leakage'])
    return with_capacity(params, design.capacity)


def with_capacity(params: MotorParams, capacity: float) -> MotorParams:
    """Return the parameters with both valves' conductances set to pass ``capacity``
    (kg/s, choked at full opening): sonic conductances (ISO 6358) or port widths."""
    scale = capacity / valve_capacity(params)
    if params.flow_model == 'iso6358':
        return params.replace(sonic_conductance_a=params.sonic_conductance_a * scale,
                              sonic_conductance_b=params.sonic_conductance_a * scale)
    return params.replace(port_width_a=params.port_width_a * scale,
                          port_width_b=params.port_width_a * scale)


def stall_torque_target(figures: dict[str, float]) -> float:
    """Return the stall torque of datasheet figures (SI): given, or twice the torque at
    maximum power (at half the free speed if the speed there is not given)."""
    if 'stall_torque' in figures:
        return figures['stall_torque']
    speed = figures.get('speed_at_max_power', 0.5 * figures['free_speed'])
    return STALL_OVER_MAX_POWER_TORQUE * figures['max_power'] / speed


def start_design(figures: dict[str, float], base: MotorParams) -> Design:
    """Return the motor scaled to datasheet figures at the base's supply pressure.

    Parameters
    ----------
    figures : dict
        Datasheet figures in SI (:data:`~airmotor_sim.characteristics.datasheet.FIGURES`).
    base : MotorParams
        The proportions, at the rated supply pressure.

    Returns
    -------
    Design
        Displacement from the stall torque plus the zero-speed dry friction (scaled with
        the displacement) over the pressure difference; :data:`ASPECT`; the valve
        capacity :data:`CAPACITY_RATIO` times the air at free speed (given, or
        :data:`FREE_AIR_RATIO` times that at maximum power); M_f with
        :data:`VISCOUS_SHARE` of the stall torque at the free speed; the losses at their
        estimates.
    """
    stall = stall_torque_target(figures)
    # T = dp D - f0 D / D0, the dry friction in proportion to the displacement D.
    friction_per_displacement = zero_speed_friction(base) / mean_displacement(base)
    displacement = stall / (base.supply_pressure - base.exhaust_pressure
                            - friction_per_displacement)
    free_air = figures.get('air_consumption_at_free_speed',
                           FREE_AIR_RATIO * figures['air_consumption_at_max_power'])
    return Design(displacement=displacement, aspect=ASPECT,
                  capacity=CAPACITY_RATIO * free_air,
                  viscous_friction=VISCOUS_SHARE * stall / figures['free_speed'])

