"""Model parameters: one table of names, units, defaults and rules.

The same names are used by the YAML files in ``config/``, the ROS parameters of
``motor_node`` and the ``--set NAME=VALUE`` options of the command line. Defaults are
the values of Section IV of Luo, Wang et al. (WCE 2008). All values are SI (REP 103):
lengths in m, angles in rad, pressures absolute in Pa, temperatures in K.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

VANE_TRANSITIONS = ('paper', 'conservative')
VOLUME_MODELS = ('exact', 'fourier')


class ParameterError(ValueError):
    """A parameter value that breaks a rule.

    Parameters
    ----------
    name : str
        Name of the offending parameter.
    value : Any
        The value that was given.
    rule : str
        The rule it breaks, in words.
    """

    def __init__(self, name: str, value: Any, rule: str) -> None:
        self.name = name
        self.value = value
        self.rule = rule
        super().__init__(f"parameter '{name}' = {value!r}: {rule}")


@dataclass(frozen=True)
class ParamSpec:
    """Description of one parameter: type, unit, range and meaning.

    ``low``/``high`` bound the value; ``low_open``/``high_open`` make a bound strict.
    ``choices`` lists the allowed strings of a string parameter; without choices any
    non-empty string is allowed. A ``bool`` parameter takes true or false only (not 0
    or 1: YAML and ROS both spell booleans out).
    ``read_only`` marks parameters a running node cannot change.
    """

    name: str
    kind: type
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    read_only: bool = False
    optional: bool = False

    def rule(self) -> str:
        """Return the rule of this parameter in words, for error messages."""
        if self.choices:
            return 'must be one of ' + ', '.join(repr(c) for c in self.choices)
        if self.kind is str:
            return 'must be a non-empty string'
        if self.kind is bool:
            return 'must be true or false'
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        kind = 'an integer' if self.kind is int else 'a finite number'
        return f'must be {kind}' + (' ' + ' and '.join(parts) if parts else '')

    def check(self, value: Any) -> Any:
        """Check and normalise one value.

        Parameters
        ----------
        value : Any
            The value as given (YAML, ROS parameter or command line).

        Returns
        -------
        Any
            The value converted to the parameter's type.

        Raises
        ------
        ParameterError
            If the value has the wrong type or is out of range.
        """
        if value is None and self.optional:
            return None
        if self.kind is str:
            if (not isinstance(value, str) or not value
                    or (self.choices and value not in self.choices)):
                raise ParameterError(self.name, value, self.rule())
            return value
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(self.name, value, self.rule())
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(self.name, value, self.rule())
        if self.kind is int:
            if not isinstance(value, int):
                raise ParameterError(self.name, value, self.rule())
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(self.name, value, self.rule())
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            raise ParameterError(self.name, value, self.rule())
        if self.high is not None and (value > self.high or (self.high_open and value == self.high)):
            raise ParameterError(self.name, value, self.rule())
        return value


_SPECS = (
    ParamSpec('vanes', int, '1', 'number of vanes N', low=3, high=256, read_only=True),
    ParamSpec('body_radius', float, 'm', 'radius B of the motor body (stator bore)',
              low=0.0, low_open=True),
    ParamSpec('eccentricity', float, 'm', 'eccentricity e between rotor and body centres',
              low=0.0, low_open=True),
    ParamSpec('rotor_radius', float, 'm', 'rotor radius r', low=0.0, low_open=True),
    ParamSpec('vane_length', float, 'm', 'active vane length L along the axis',
              low=0.0, low_open=True),
    ParamSpec('sealing_angle', float, 'rad', 'sealing angle alpha of the isolating region',
              low=0.0, high=math.pi / 2, low_open=True, high_open=True),
    ParamSpec('inertia', float, 'kg m^2', 'rotor and load inertia J',
              low=0.0, low_open=True),
    ParamSpec('stiction_torque', float, 'N m', 'stiction torque M_c (breakaway level)',
              low=0.0),
    ParamSpec('coulomb_ratio', float, '1',
              'sliding (Coulomb) friction as a fraction of M_c, the paper\'s partial_c',
              low=0.0, high=1.0),
    ParamSpec('viscous_friction', float, 'N m s/rad', 'viscous friction coefficient M_f',
              low=0.0),
    ParamSpec('supply_pressure', float, 'Pa', 'absolute supply pressure P_s',
              low=0.0, low_open=True),
    ParamSpec('exhaust_pressure', float, 'Pa', 'absolute exhaust pressure P_e',
              low=0.0, low_open=True),
    ParamSpec('supply_temperature', float, 'K', 'supply temperature T_s',
              low=0.0, low_open=True),
    ParamSpec('heat_capacity_ratio', float, '1', 'ratio of specific heats k',
              low=1.0, high=2.0, low_open=True),
    ParamSpec('gas_constant', float, 'J/(kg K)', 'specific gas constant R',
              low=0.0, low_open=True),
    ParamSpec('discharge_coefficient', float, '1', 'valve discharge coefficient C_d',
              low=0.0, high=1.0, low_open=True),
    ParamSpec('flow_constant', float, 's K^0.5/m', 'orifice flow constant C_0',
              low=0.0, low_open=True),
    ParamSpec('critical_pressure_ratio', float, '1', 'critical pressure ratio C_r',
              low=0.0, high=1.0, low_open=True, high_open=True),
    ParamSpec('port_width_a', float, 'm', 'effective port width A_a of valve A',
              low=0.0, low_open=True),
    ParamSpec('port_width_b', float, 'm', 'effective port width A_b of valve B',
              low=0.0, low_open=True),
    ParamSpec('max_spool_displacement', float, 'm',
              'largest |X| of a valve spool; commands beyond it are clamped',
              low=0.0, low_open=True),
    ParamSpec('vane_transition', str, '',
              "pressures at a vane passage: 'paper' keeps both continuous (the paper), "
              "'conservative' moves the passing cell's gas and conserves mass and energy",
              choices=VANE_TRANSITIONS),
    ParamSpec('volume_model', str, '',
              "chamber volumes: 'exact' is the piecewise (3.5)-(3.11) with vane passages, "
              "'fourier' the continuous series (5.1)-(5.4) of Section V",
              choices=VOLUME_MODELS, read_only=True),
    ParamSpec('fourier_harmonics', int, '1',
              "number of harmonics kept in the series when volume_model is 'fourier'",
              low=1, high=1000),
    ParamSpec('initial_angle', float, 'rad', 'rotor angle phi at start and after reset'),
    ParamSpec('initial_velocity', float, 'rad/s', 'rotor speed at start and after reset'),
    ParamSpec('initial_pressure_a', float, 'Pa',
              'chamber A pressure at start (default: exhaust_pressure)',
              low=0.0, low_open=True, optional=True),
    ParamSpec('initial_pressure_b', float, 'Pa',
              'chamber B pressure at start (default: exhaust_pressure)',
              low=0.0, low_open=True, optional=True),
)

#: Specification of every model parameter, by name, in declaration order.
PARAM_SPECS: dict[str, ParamSpec] = {spec.name: spec for spec in _SPECS}


@dataclass(frozen=True)
class MotorParams:
    """Physical parameters of the air motor, valves and load (paper Section IV values).

    Construct with keywords, then call :meth:`validated` (``from_mapping`` does both).
    See :data:`PARAM_SPECS` for units and rules.
    """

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
    initial_angle: float = 0.0
    initial_velocity: float = 0.0
    initial_pressure_a: float | None = None
    initial_pressure_b: float | None = None

    @property
    def start_pressure_a(self) -> float:
        """Chamber A pressure at start in Pa (``initial_pressure_a`` or exhaust)."""
        if self.initial_pressure_a is None:
            return self.exhaust_pressure
        return self.initial_pressure_a

    @property
    def start_pressure_b(self) -> float:
        """Chamber B pressure at start in Pa (``initial_pressure_b`` or exhaust)."""
        if self.initial_pressure_b is None:
            return self.exhaust_pressure
        return self.initial_pressure_b

    def validated(self) -> MotorParams:
        """Check every value and the rules between values.

        Returns
        -------
        MotorParams
            A copy with values normalised to their types (ints to floats where needed).

        Raises
        ------
        ParameterError
            Naming the first parameter that breaks a rule, its value and the rule.
        """
        values = {name: PARAM_SPECS[name].check(getattr(self, name)) for name in PARAM_SPECS}
        checked = MotorParams(**values)
        checked._check_relations()
        return checked

    def _check_relations(self) -> None:
        if self.eccentricity >= self.body_radius:
            raise ParameterError('eccentricity', self.eccentricity,
                                 f'must be < body_radius ({self.body_radius:g} m)')
        if self.rotor_radius + self.eccentricity > self.body_radius * (1 + 1e-12):
            raise ParameterError(
                'rotor_radius', self.rotor_radius,
                f'rotor_radius + eccentricity must be <= body_radius '
                f'({self.rotor_radius:g} + {self.eccentricity:g} > {self.body_radius:g} m)')
        if self.supply_pressure <= self.exhaust_pressure:
            raise ParameterError('supply_pressure', self.supply_pressure,
                                 f'must be > exhaust_pressure ({self.exhaust_pressure:g} Pa)')
        # Imported here: geometry depends on this module for MotorParams.
        from airmotor_sim.geometry import ChamberGeometry
        v_min = ChamberGeometry(self).minimum_volume()
        if v_min <= 0.0:
            raise ParameterError(
                'sealing_angle', self.sealing_angle,
                f'with vanes = {self.vanes} this geometry gives a chamber volume of '
                f'{v_min:.3e} m^3 (must stay > 0)')
        if self.volume_model == 'fourier':
            from airmotor_sim.fourier import FourierChambers
            v_min = FourierChambers(self).minimum_volume()
            if v_min <= 0.0:
                raise ParameterError(
                    'fourier_harmonics', self.fourier_harmonics,
                    f'with this geometry the truncated series (5.1)/(5.2) dip to a chamber '
                    f'volume of {v_min:.3e} m^3 (Gibbs undershoot at the vane passages; '
                    f'must stay > 0): use fewer harmonics or volume_model = \'exact\'')

    def replace(self, **changes: Any) -> MotorParams:
        """Return a validated copy with some values changed.

        Parameters
        ----------
        **changes
            Parameter names and their new values.

        Returns
        -------
        MotorParams
            The validated new parameter set.
        """
        return MotorParams.from_mapping({**dataclasses.asdict(self), **changes})

    def as_dict(self) -> dict[str, Any]:
        """Return the parameters as a plain ``{name: value}`` dictionary."""
        return dataclasses.asdict(self)

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any],
                     allowed_extra: Iterable[str] = ()) -> MotorParams:
        """Build validated parameters from a mapping, defaults for missing names.

        Parameters
        ----------
        mapping : Mapping[str, Any]
            Parameter names and values (for example a YAML file's contents).
        allowed_extra : Iterable[str]
            Names that may appear in ``mapping`` but are not model parameters (for
            example a node's own parameters); they are ignored.

        Returns
        -------
        MotorParams
            The validated parameters.

        Raises
        ------
        ParameterError
            For an unknown name or a value that breaks a rule.
        """
        extra = set(allowed_extra)
        known = {}
        for name, value in mapping.items():
            if name in PARAM_SPECS:
                known[name] = value
            elif name not in extra:
                close = difflib.get_close_matches(str(name), list(PARAM_SPECS) + sorted(extra), 1)
                hint = f" (did you mean '{close[0]}'?)" if close else ''
                raise ParameterError(str(name), value, 'is not a known parameter' + hint)
        return cls(**known).validated()


def parse_value(text: str) -> Any:
    """Parse a command-line value with YAML rules (``8`` is int, ``0.5`` float).

    Parameters
    ----------
    text : str
        The text after ``NAME=``.

    Returns
    -------
    Any
        The parsed scalar.
    """
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def read_params_file(path: str | Path, node_name: str = 'air_motor') -> dict[str, Any]:
    """Read the parameters of one node from a YAML file.

    Two layouts are accepted: a ROS 2 params file (``/**:`` or ``<node_name>:`` holding
    ``ros__parameters:``, as ``--ros-args --params-file`` reads it; the ``/**`` section
    first, the node's own section overriding it) and a flat ``{name: value}`` mapping.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    node_name : str
        The node whose section is read in a ROS 2 params file.

    Returns
    -------
    dict[str, Any]
        Parameter names and values.

    Raises
    ------
    ParameterError
        If the file is missing, is not valid YAML or has neither layout; the message
        names the file and what is wrong.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError('params_file', str(path), f'cannot be read: {exc.strerror}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        line = f' at line {where.line + 1}' if where is not None else ''
        problem = getattr(exc, 'problem', None) or 'malformed'
        raise ParameterError('params_file', str(path),
                             f'is not valid YAML{line}: {problem}') from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParameterError('params_file', str(path), 'must hold a mapping of parameters')
    sections = [key for key in ('/**', node_name, '/' + node_name) if key in data]
    if not sections:
        if any(isinstance(v, dict) and 'ros__parameters' in v for v in data.values()):
            return {}
        return dict(data)
    merged: dict[str, Any] = {}
    for key in sections:
        section = data[key]
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
            raise ParameterError('params_file', str(path),
                                 f"section '{key}' must hold a 'ros__parameters' mapping")
        merged.update(section['ros__parameters'])
    return merged
