"""Model parameters: one table of names, units, defaults and rules.

The same names are used by the YAML files in ``config/``, the ROS parameters of
``motor_node`` and the ``--set NAME=VALUE`` options of the command line. Defaults are
the values of Section IV of Luo, Wang et al. (WCE 2008). All values are SI (REP 103):
lengths in m, angles in rad, pressures absolute in Pa, temperatures in K.

Every floating-point parameter has a finite range, so that the ROS descriptors publish
finite bounds (a GUI slider cannot span infinity). The bounds are generous limits of
what a vane air motor can be, not the paper's values: up to 1 m of bore, 100 bar
(1e7 Pa) of absolute pressure, 1000 K, 100 kg m^2 of inertia, 1e4 rad/s.
Every parameter has a value, so that a client that gets all parameters in one request
(``ros2 param dump``, rqt_reconfigure) gets them all: ``initial_pressure_a`` and
``initial_pressure_b`` use 0 for "the exhaust pressure" (:data:`EXHAUST`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable, ClassVar, Mapping

from airmotor_sim.config_schema import (
    ConfigTable,
    ParameterError,
    ParamSpec,
    specs_table,
)
from airmotor_sim.physics.fourier import FourierChambers
from airmotor_sim.physics.geometry import ChamberGeometry

VANE_TRANSITIONS = ('paper', 'conservative')
VOLUME_MODELS = ('exact', 'fourier', 'cells')
FLOW_MODELS = ('paper', 'iso6358')
THERMAL_MODELS = ('paper', 'energy')

#: ``initial_pressure_a``/``initial_pressure_b`` value meaning "start at exhaust_pressure".
EXHAUST = 0.0
#: Upper bounds shared by several parameters (see the module docstring).
MAX_LENGTH = 1.0                # m
MAX_PRESSURE = 1e7              # Pa, absolute
MAX_SPEED = 1e4                 # rad/s
MAX_ANGLE = 1e4                 # rad (unwrapped)


#: Specification of every model parameter, by name, in declaration order.
PARAM_SPECS: dict[str, ParamSpec] = specs_table(
    ParamSpec('vanes', int, '1', 'number of vanes N', low=3, high=256, read_only=True),
    ParamSpec('body_radius', float, 'm', 'radius B of the motor body (stator bore)',
              low=0.0, high=MAX_LENGTH, low_open=True),
    ParamSpec('eccentricity', float, 'm', 'eccentricity e between rotor and body centres',
              low=0.0, high=MAX_LENGTH, low_open=True),
    ParamSpec('rotor_radius', float, 'm', 'rotor radius r', low=0.0, high=MAX_LENGTH,
              low_open=True),
    ParamSpec('vane_length', float, 'm', 'active vane length L along the axis',
              low=0.0, high=MAX_LENGTH, low_open=True),
    ParamSpec('sealing_angle', float, 'rad', 'sealing angle alpha of the isolating region',
              low=0.0, high=math.pi / 2, low_open=True, high_open=True),
    ParamSpec('inertia', float, 'kg m^2', 'rotor and load inertia J',
              low=0.0, high=100.0, low_open=True),
    ParamSpec('stiction_torque', float, 'N m', 'stiction torque M_c (breakaway level)',
              low=0.0, high=1000.0),
    ParamSpec('coulomb_ratio', float, '1',
              'sliding (Coulomb) friction as a fraction of M_c, the paper\'s partial_c',
              low=0.0, high=1.0),
    ParamSpec('viscous_friction', float, 'N m s/rad', 'viscous friction coefficient M_f',
              low=0.0, high=100.0),
    ParamSpec('supply_pressure', float, 'Pa', 'absolute supply pressure P_s',
              low=0.0, high=MAX_PRESSURE, low_open=True),
    ParamSpec('exhaust_pressure', float, 'Pa', 'absolute exhaust pressure P_e',
              low=0.0, high=MAX_PRESSURE, low_open=True),
    ParamSpec('supply_temperature', float, 'K', 'supply temperature T_s',
              low=0.0, high=1000.0, low_open=True),
    ParamSpec('heat_capacity_ratio', float, '1', 'ratio of specific heats k',
              low=1.0, high=2.0, low_open=True),
    ParamSpec('gas_constant', float, 'J/(kg K)', 'specific gas constant R (hydrogen: 4124)',
              low=0.0, high=10000.0, low_open=True),
    ParamSpec('discharge_coefficient', float, '1', 'valve discharge coefficient C_d',
              low=0.0, high=1.0, low_open=True),
    ParamSpec('flow_constant', float, 's K^0.5/m', 'orifice flow constant C_0',
              low=0.0, high=1.0, low_open=True),
    ParamSpec('critical_pressure_ratio', float, '1', 'critical pressure ratio C_r',
              low=0.0, high=1.0, low_open=True, high_open=True),
    ParamSpec('port_width_a', float, 'm', 'effective port width A_a of valve A',
              low=0.0, high=MAX_LENGTH, low_open=True),
    ParamSpec('port_width_b', float, 'm', 'effective port width A_b of valve B',
              low=0.0, high=MAX_LENGTH, low_open=True),
    ParamSpec('max_spool_displacement', float, 'm',
              'largest |X| of a valve spool; commands beyond it are clamped',
              low=0.0, high=0.1, low_open=True),
    ParamSpec('vane_transition', str, '',
              "pressures at a vane passage: 'paper' keeps both continuous (the paper), "
              "'conservative' moves the passing cell's gas and conserves mass and energy",
              choices=VANE_TRANSITIONS),
    ParamSpec('volume_model', str, '',
              "chamber volumes: 'exact' is the piecewise (3.5)-(3.11) with vane passages, "
              "'fourier' the continuous series (5.1)-(5.4) of Section V, 'cells' every cell "
              "between two vanes its own control volume (docs/model.md)",
              choices=VOLUME_MODELS, read_only=True),
    ParamSpec('fourier_harmonics', int, '1',
              "number of harmonics kept in the series when volume_model is 'fourier'",
              low=1, high=1000),
    ParamSpec('port_a_end', float, 'rad',
              "volume_model 'cells': angle where port A ends, from the widest gap "
              '(port A runs from the contact line at -pi to it); 0: -sealing_angle',
              low=-math.pi, high=0.0, low_open=True),
    ParamSpec('port_b_start', float, 'rad',
              "volume_model 'cells': angle where port B starts, from the widest gap "
              '(port B runs from it to the contact line at pi); 0: +sealing_angle',
              low=0.0, high=math.pi, high_open=True),
    ParamSpec('tip_leakage', float, 'kg/(s Pa)',
              "volume_model 'cells': laminar leakage conductance across each vane tip, "
              'between the two cells it separates', low=0.0, high=1e-6),
    ParamSpec('initial_angle', float, 'rad', 'rotor angle phi at start and after reset',
              low=-MAX_ANGLE, high=MAX_ANGLE),
    ParamSpec('initial_velocity', float, 'rad/s', 'rotor speed at start and after reset',
              low=-MAX_SPEED, high=MAX_SPEED),
    ParamSpec('initial_pressure_a', float, 'Pa',
              'absolute chamber A pressure at start and after reset; 0 = exhaust_pressure',
              low=0.0, high=MAX_PRESSURE),
    ParamSpec('initial_pressure_b', float, 'Pa',
              'absolute chamber B pressure at start and after reset; 0 = exhaust_pressure',
              low=0.0, high=MAX_PRESSURE),
    # The options of a real motor beyond the paper (docs/model.md, "Beyond the paper").
    # Each one's default leaves the paper model exactly as it is.
    ParamSpec('flow_model', str, '',
              "valve flow law: 'paper' is (3.13)/(3.14) with port widths, 'iso6358' the "
              "sonic conductance and critical pressure ratio of ISO 6358",
              choices=FLOW_MODELS),
    ParamSpec('sonic_conductance_a', float, 'm^3/(s Pa)',
              "ISO 6358 sonic conductance C of valve A at full opening (flow_model "
              "'iso6358')", low=0.0, high=1e-5, low_open=True),
    ParamSpec('sonic_conductance_b', float, 'm^3/(s Pa)',
              "ISO 6358 sonic conductance C of valve B at full opening (flow_model "
              "'iso6358')", low=0.0, high=1e-5, low_open=True),
    ParamSpec('laminar_pressure_ratio', float, '1',
              'pressure ratio above which the flow falls linearly to zero at 1 (both flow '
              'laws)', low=0.9, high=1.0, high_open=True),
    ParamSpec('valve_bandwidth', float, 'Hz',
              'spool dynamics: the spool follows the command with this -3 dB bandwidth '
              '(first order) or natural frequency (second order); 0: ideal valves',
              low=0.0, high=10000.0),
    ParamSpec('valve_damping', float, '1',
              'damping ratio of the spool (0: first-order lag; > 0: second order)',
              low=0.0, high=10.0),
    ParamSpec('valve_dead_band', float, 'm',
              'spool overlap d: no flow while |X| <= d, opening |X| - d beyond it',
              low=0.0, high=0.05),
    ParamSpec('internal_leakage', float, 'kg/(s Pa)',
              'laminar leakage conductance from chamber A to B past vane tips and side '
              'plates', low=0.0, high=1e-6),
    ParamSpec('external_leakage', float, 'kg/(s Pa)',
              'laminar leakage conductance from each chamber to the exhaust',
              low=0.0, high=1e-6),
    ParamSpec('dead_volume_a', float, 'm^3',
              'volume between valve A and chamber A (port drillings, hose), added to V_a',
              low=0.0, high=1e-3),
    ParamSpec('dead_volume_b', float, 'm^3',
              'volume between valve B and chamber B (port drillings, hose), added to V_b',
              low=0.0, high=1e-3),
    ParamSpec('vane_friction', float, 'N m s^2',
              'vane-tip friction c_v omega^2 from the centrifugal force of the vanes',
              low=0.0, high=1.0),
    ParamSpec('stribeck_velocity', float, 'rad/s',
              'speed over which dry friction falls from stiction_torque to the Coulomb '
              'level (0: no Stribeck effect)', low=0.0, high=1000.0),
    ParamSpec('thermal_model', str, '',
              "chamber gas temperature: 'paper' keeps T_s in the pressure equations "
              "(3.16)/(3.17); 'energy' has each chamber's temperature from its mass and "
              'energy balance, with the enthalpy of every flow and wall heat transfer',
              choices=THERMAL_MODELS, read_only=True),
    ParamSpec('heat_transfer', float, 'W/K',
              "heat transfer coefficient times area, chamber gas to wall, each chamber "
              "(thermal_model 'energy'; 0: adiabatic)", low=0.0, high=1000.0),
    ParamSpec('wall_temperature', float, 'K',
              'temperature of the chamber walls (0: the supply temperature)',
              low=0.0, high=1000.0),
)


@dataclass(frozen=True)
class MotorParams(ConfigTable):
    """Physical parameters of the air motor, valves and load (paper Section IV values).

    Valid by construction (:class:`~airmotor_sim.config_schema.ConfigTable`).
    See :data:`PARAM_SPECS` for units and rules.
    """

    SPECS: ClassVar[Mapping[str, ParamSpec]] = PARAM_SPECS

    vanes: int = 8
    body_radius: float = 0.0365
    eccentricity: float = 0.004
    rotor_radius: float = 0.0325
    vane_length: float = 0.0445
    sealing_angle: float = math.pi / 6
    inertia: float = 8.77e-4
    stiction_torque: float = 0.5
    coulomb_ratio: float = 0.8
    viscous_friction: float = 0.09
    supply_pressure: float = 600000.0
    exhaust_pressure: float = 101325.0
    supply_temperature: float = 293.0
    heat_capacity_ratio: float = 1.4
    gas_constant: float = 287.0
    discharge_coefficient: float = 0.8
    flow_constant: float = 0.0404
    critical_pressure_ratio: float = 0.528
    port_width_a: float = 0.003
    port_width_b: float = 0.003
    max_spool_displacement: float = 0.005
    vane_transition: str = 'paper'
    volume_model: str = 'exact'
    fourier_harmonics: int = 10
    port_a_end: float = 0.0
    port_b_start: float = 0.0
    tip_leakage: float = 0.0
    initial_angle: float = 0.0
    initial_velocity: float = 0.0
    initial_pressure_a: float = EXHAUST
    initial_pressure_b: float = EXHAUST
    flow_model: str = 'paper'
    # The paper valve's choked flow at full opening: C_d C_0 A X_max / sqrt(T_s) =
    # C rho_0 sqrt(T_0 / T_s) (flow.py) gives C = 2.39e-8 m^3/(s Pa).
    sonic_conductance_a: float = 2.39e-8
    sonic_conductance_b: float = 2.39e-8
    laminar_pressure_ratio: float = 0.999
    valve_bandwidth: float = 0.0
    valve_damping: float = 0.0
    valve_dead_band: float = 0.0
    internal_leakage: float = 0.0
    external_leakage: float = 0.0
    dead_volume_a: float = 0.0
    dead_volume_b: float = 0.0
    vane_friction: float = 0.0
    stribeck_velocity: float = 0.0
    thermal_model: str = 'paper'
    heat_transfer: float = 0.0
    wall_temperature: float = 0.0

    @property
    def port_arcs(self) -> tuple[float, float]:
        """Return (end of port A, start of port B) in rad for ``volume_model: cells``.

        0 stands for the sealing angle: port A ends at -alpha and port B starts at
        +alpha, the boundaries of the paper's driving chamber ((3.5) with psi >= -alpha,
        its mirror image (3.10) with psi <= alpha).
        """
        return (self.port_a_end or -self.sealing_angle,
                self.port_b_start or self.sealing_angle)

    @property
    def start_pressure_a(self) -> float:
        """Chamber A pressure at start in Pa (``initial_pressure_a``, 0: exhaust)."""
        if self.initial_pressure_a == EXHAUST:
            return self.exhaust_pressure
        return self.initial_pressure_a

    @property
    def start_pressure_b(self) -> float:
        """Chamber B pressure at start in Pa (``initial_pressure_b``, 0: exhaust)."""
        if self.initial_pressure_b == EXHAUST:
            return self.exhaust_pressure
        return self.initial_pressure_b

    def _refuse_unless(self, holds: Callable[[Any], bool],
                       reasons: Mapping[str, str]) -> None:
        """Raise the error of a rule between parameters if ``holds(self)`` is false.

        The error leads with the parameter whose own value breaks the rule when the
        others of the rule are at their defaults (the one a user changed: with
        ``body_radius 0.03`` it is body_radius, not rotor_radius); if none does alone,
        with the first of ``reasons``.

        Parameters
        ----------
        holds : callable
            The rule, true for parameters that keep it (it reads attributes only: it is
            also asked of the defaults with one value changed, which may break other
            rules, so they are a plain namespace, not a table checked on construction).
        reasons : Mapping[str, str]
            The parameters of the rule, each with the reason to give when it leads.
        """
        if holds(self):
            return
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        lead = next((name for name in reasons
                     if not holds(SimpleNamespace(**{**defaults, name: getattr(self, name)}))),
                    next(iter(reasons)))
        raise ParameterError(lead, getattr(self, lead), reasons[lead])

    def check_relations(self) -> None:
        """Check the rules between values: the rotor fits the bore, supply above exhaust,
        chamber volumes stay positive.

        Raises
        ------
        ParameterError
            Naming the parameter, its value and the rule.
        """
        self._refuse_unless(lambda p: p.eccentricity < p.body_radius, {
            'eccentricity': f'must be < body_radius ({self.body_radius:g} m)',
            'body_radius': f'must be > eccentricity ({self.eccentricity:g} m)'})
        fit = (f'rotor_radius + eccentricity must be <= body_radius ({self.rotor_radius:g} '
               f'+ {self.eccentricity:g} > {self.body_radius:g} m)')
        self._refuse_unless(
            lambda p: p.rotor_radius + p.eccentricity <= p.body_radius * (1 + 1e-12),
            dict.fromkeys(('rotor_radius', 'eccentricity', 'body_radius'), fit))
        self._refuse_unless(lambda p: p.supply_pressure > p.exhaust_pressure, {
            'supply_pressure': f'must be > exhaust_pressure ({self.exhaust_pressure:g} Pa)',
            'exhaust_pressure': f'must be < supply_pressure ({self.supply_pressure:g} Pa)'})
        # Named for the dead band: no valid stroke breaks this rule with no dead band.
        self._refuse_unless(lambda p: p.valve_dead_band < p.max_spool_displacement, {
            'valve_dead_band': f'must be < max_spool_displacement ('
                               f'{self.max_spool_displacement:g} m): the valve would never open'})
        v_min = ChamberGeometry(self).minimum_volume()
        if v_min <= 0.0:
            raise ParameterError(
                'sealing_angle', self.sealing_angle,
                f'with vanes = {self.vanes} this geometry gives a chamber volume of '
                f'{v_min:.3e} m^3 (must stay > 0)')
        if self.volume_model == 'fourier':
            v_min = FourierChambers(self).minimum_volume()
            if v_min <= 0.0:
                raise ParameterError(
                    'fourier_harmonics', self.fourier_harmonics,
                    f'with this geometry the truncated series (5.1)/(5.2) dip to a chamber '
                    f'volume of {v_min:.3e} m^3 (Gibbs undershoot at the vane passages; '
                    f'must stay > 0): use fewer harmonics or volume_model = \'exact\'')
