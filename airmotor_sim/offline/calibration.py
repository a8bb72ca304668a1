"""Calibration of the model to a motor's datasheet (docs/characteristics.md).

A datasheet file (YAML) gives a motor's figures at its rated supply pressure, each a
number with its unit::

    name: Example 8-vane motor          # optional
    supply_pressure: 6.3 bar gauge      # say gauge or absolute
    free_speed: 1650 rpm
    max_power: 420 W
    speed_at_max_power: 800 rpm         # and/or stall_torque: 9.5 N m
    air_consumption_at_max_power: 9 l/s # normal litres (ANR) or a mass flow (g/s)
    air_consumption_at_free_speed: 13 l/s   # optional
    vanes: 8                            # optional
    dimensions:                         # optional, known dimensions
      vane_length: 44.5 mm

Starting from a base params file, :func:`calibrate` sets the rated supply pressure, the
number of vanes and the known dimensions, then fits five factors (:data:`ADJUSTED`) with
:func:`scipy.optimize.least_squares` (bounded trust region) until the figures
:func:`~airmotor_sim.offline.characteristics.rated_figures` measures at full valve opening
match the datasheet's:

- size: ``vane_length`` (the displacement, so the torque; kept if the datasheet gives it)
  and the losses that grow with the motor's length (:data:`WITH_LENGTH`);
- ports: ``sonic_conductance_a`` and ``_b`` together (``port_width_a``/``_b`` with the
  paper's flow law), the motor's ports and valves at full opening, so the free speed;
- ``viscous_friction`` and ``vane_friction``: the losses that grow with speed, so the
  shape of the curve (the speed at maximum power against the free speed);
- ``internal_leakage``: the air that passes the vanes, so the consumption.

The residuals are the logarithms of model figure over datasheet figure; a small penalty
on each log factor picks, among parameter sets that reproduce the figures equally well,
one close to the base. Every given figure must be met within :data:`TOLERANCE`; figures
that contradict each other (a speed at maximum power above the free speed, more power
than stall torque times speed allows, an efficiency above the isentropic limit) or that
no parameter set within the bounds can meet are refused with one error naming them.
"""

from __future__ import annotations

import difflib
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml
from scipy.optimize import least_squares

from airmotor_sim.driver.node_config import NODE_SPECS, NodeConfig
from airmotor_sim.offline.characteristics import (
    RPM_PER_RAD_S,
    Settling,
    Summary,
    isentropic_power,
    normal_density,
    rated_figures,
)
from airmotor_sim.physics.integrators import NonFiniteStateError
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: Largest relative difference allowed between a datasheet figure and the model's.
TOLERANCE = 0.02

#: Units of each kind of quantity, as factors to SI, by their spelling with spaces, dots,
#: asterisks, carets and middle dots removed, lower case. Volume flows are normal flows
#: (ANR: 20 C, 1.01325 bar) and become mass flows with the gas's normal density.
UNITS: dict[str, dict[str, float]] = {
    'pressure': {'pa': 1.0, 'kpa': 1e3, 'mpa': 1e6, 'bar': 1e5, 'psi': 6894.757293},
    'speed': {'rpm': 1.0 / RPM_PER_RAD_S, '1/min': 1.0 / RPM_PER_RAD_S, 'min-1':
              1.0 / RPM_PER_RAD_S, 'rad/s': 1.0},
    'power': {'w': 1.0, 'kw': 1e3, 'hp': 745.69987},
    'torque': {'nm': 1.0, 'lbfft': 1.3558179, 'lbfin': 0.11298483},
    'length': {'m': 1.0, 'mm': 1e-3, 'cm': 1e-2, 'in': 0.0254},
    'mass flow': {'kg/s': 1.0, 'g/s': 1e-3, 'kg/h': 1.0 / 3600.0},
    'normal flow': {'l/s': 1e-3, 'nl/s': 1e-3, 'l/min': 1e-3 / 60.0, 'nl/min': 1e-3 / 60.0,
                    'm3/min': 1.0 / 60.0, 'nm3/min': 1.0 / 60.0, 'm3/h': 1.0 / 3600.0,
                    'nm3/h': 1.0 / 3600.0, 'cfm': 4.719474e-4, 'scfm': 4.719474e-4},
}

#: Datasheet figures: name -> (kind of quantity, the Summary attribute it is compared with).
FIGURES: dict[str, tuple[str, str]] = {
    'free_speed': ('speed', 'free_speed'),
    'max_power': ('power', 'max_power'),
    'speed_at_max_power': ('speed', 'speed_at_max_power'),
    'stall_torque': ('torque', 'stall_torque'),
    'air_consumption_at_max_power': ('air', 'air_at_max_power'),
    'air_consumption_at_free_speed': ('air', 'air_at_free_speed'),
}
REQUIRED = ('supply_pressure', 'free_speed', 'max_power', 'air_consumption_at_max_power')
#: Dimensions a datasheet may fix (parameter names, lengths).
DIMENSIONS = ('body_radius', 'rotor_radius', 'eccentricity', 'vane_length')
FIELDS = ('name', 'supply_pressure', *FIGURES, 'vanes', 'dimensions')

#: Weight of the penalty on each change against the figures' relative errors.
PRIOR_WEIGHT = 1e-3
#: The fit stops as soon as every figure is within this relative error.
STOP_TOLERANCE = 2e-3
_STOP_LOG = math.log1p(STOP_TOLERANCE)
#: Most residual evaluations of the fit (each iteration adds a Jacobian: one batch of
#: as many motors as variables).
MAX_EVALUATIONS = 20
#: least_squares' ftol and xtol: a fit that improves its cost or moves its variables by
#: less than this in an iteration has converged (to figures it cannot meet, or it would
#: have stopped at STOP_TOLERANCE).
FIT_TOLERANCE = 1e-3
#: Wall time after which the fit stops with the best parameter set found, in s.
TIME_LIMIT = 15.0
#: How steady state is detected during the fit: as characteristics does, but a run is
#: never longer than 8 s (motors so slow are far from any datasheet's figures).
FIT_SETTLING = Settling(longest_duration=8.0)
#: Residual of a figure the motor does not have (it stalls, or its integration fails):
#: worse than any figure a motor has.
MISSING_FIGURE = -10.0
#: Step of the forward differences, in the units of the adjusted variables.
DIFFERENCE_STEP = 1e-2


class DatasheetError(ValueError):
    """A datasheet file or field that cannot be read; the message names it."""


class CalibrationError(ValueError):
    """Figures that contradict each other or that no parameter set can meet."""


@dataclass(frozen=True)
class Datasheet:
    """A motor's figures at its rated supply pressure, in SI units.

    Attributes
    ----------
    supply_pressure : float
        Rated absolute supply pressure in Pa.
    figures : dict[str, float]
        The given figures of :data:`FIGURES` (rad/s, W, N m, kg/s).
    given : dict[str, str]
        The figures and the pressure as written in the file, for messages.
    units : dict[str, tuple[str, float]]
        Per figure, its unit as written and the SI value of one such unit (for a normal
        volume flow, in kg/s), to show the model's figures in the datasheet's units.
    vanes : int or None
        Number of vanes, if given.
    dimensions : dict[str, float]
        Known dimensions in m.
    name : str
        The motor's name, if given.
    """

    supply_pressure: float
    figures: dict[str, float]
    given: dict[str, str]
    units: dict[str, tuple[str, float]]
    vanes: int | None = None
    dimensions: dict[str, float] = field(default_factory=dict)
    name: str = ''


def _unit_key(unit: str) -> str:
    return re.sub(r'[\s.*^\u00b7]', '', unit).lower()


_EXAMPLES = {'pressure': '6.3 bar gauge', 'speed': '1650 rpm', 'power': '420 W',
             'torque': '9.5 N m', 'length': '44.5 mm', 'mass flow': '10 g/s',
             'normal flow': '9 l/s'}

_NUMBER = re.compile(r'^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$')


def parse_quantity(name: str, text: Any,
                   kinds: tuple[str, ...]) -> tuple[float, str, str, float]:
    """Return a datasheet quantity in SI and the kind of its unit.

    Parameters
    ----------
    name : str
        Field name, for messages.
    text : Any
        The value as read from YAML: ``'<number> <unit>'``.
    kinds : tuple of str
        Kinds of quantity (keys of :data:`UNITS`) the unit may be of.

    Returns
    -------
    value : float
        The value in SI units (> 0).
    kind : str
        The kind the unit belongs to.
    unit : str
        The unit as written.
    factor : float
        The SI value of one unit.

    Raises
    ------
    DatasheetError
        If there is no number, no unit or an unknown unit, or the value is not > 0.
    """
    examples = ', '.join(sorted({u for k in kinds for u in UNITS[k]})[:6])
    match = _NUMBER.match(text) if isinstance(text, str) else None
    if match is None or not match.group(2):
        raise DatasheetError(f"datasheet field '{name}' = {text!r}: must be a number and a "
                             f"unit, e.g. '{_EXAMPLES[kinds[0]]}'")
    value, unit = float(match.group(1)), match.group(2)
    for kind in kinds:
        factor = UNITS[kind].get(_unit_key(unit))
        if factor is not None:
            if not (math.isfinite(value) and value > 0.0):
                raise DatasheetError(f"datasheet field '{name}' = {text!r}: must be > 0")
            return value * factor, kind, unit, factor
    raise DatasheetError(f"datasheet field '{name}' = {text!r}: unknown unit {unit!r} "
                         f"(one of: {examples}, ...)")


def _supply_pressure(text: Any, exhaust_pressure: float) -> float:
    words = text.split() if isinstance(text, str) else []
    reference = words[-1].lower() if words else ''
    if reference not in ('gauge', 'absolute'):
        raise DatasheetError(f"datasheet field 'supply_pressure' = {text!r}: must say gauge "
                             f"or absolute, e.g. '6.3 bar gauge' or '7.3 bar absolute'")
    value = parse_quantity('supply_pressure', ' '.join(words[:-1]), ('pressure',))[0]
    return value + exhaust_pressure if reference == 'gauge' else value


def read_datasheet(path: str | Path, base: MotorParams) -> Datasheet:
    """Read and check a datasheet file.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    base : MotorParams
        The base parameters: its exhaust pressure is the ambient of gauge pressures, its
        gas constant gives the normal density of volume flows.

    Returns
    -------
    Datasheet
        The figures in SI units.

    Raises
    ------
    DatasheetError
        For a file that cannot be read, an unknown or missing field, a value without a
        valid unit or not > 0; one line naming the field.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise DatasheetError(f"datasheet '{path}': cannot be read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = f' at line {mark.line + 1}' if mark is not None else ''
        raise DatasheetError(f"datasheet '{path}': is not valid YAML{line}") from None
    if not isinstance(data, dict):
        raise DatasheetError(f"datasheet '{path}': must be a mapping of fields "
                             f"({', '.join(REQUIRED)}, ...)")
    for name in data:
        if name not in FIELDS:
            close = difflib.get_close_matches(str(name), FIELDS, 1)
            hint = f" (did you mean '{close[0]}'?)" if close else ''
            raise DatasheetError(f"datasheet field '{name}': is not a known field{hint}")
    for name in REQUIRED:
        if name not in data:
            raise DatasheetError(f"datasheet '{path}': the field '{name}' is missing")
    if 'speed_at_max_power' not in data and 'stall_torque' not in data:
        raise DatasheetError(f"datasheet '{path}': needs speed_at_max_power or stall_torque")
    supply = _supply_pressure(data['supply_pressure'], base.exhaust_pressure)
    density = normal_density(base.gas_constant)
    figures, given, units = {}, {'supply_pressure': str(data['supply_pressure'])}, {}
    for name, (kind, _) in FIGURES.items():
        if name not in data:
            continue
        kinds = ('mass flow', 'normal flow') if kind == 'air' else (kind,)
        value, unit_kind, unit, factor = parse_quantity(name, data[name], kinds)
        if unit_kind == 'normal flow':
            value, factor = value * density, factor * density
        figures[name], given[name], units[name] = value, str(data[name]), (unit, factor)
    vanes = data.get('vanes')
    if vanes is not None:
        spec = PARAM_SPECS['vanes']
        if isinstance(vanes, bool) or not isinstance(vanes, int) or not (
                spec.low <= vanes <= spec.high):
            raise DatasheetError(f"datasheet field 'vanes' = {vanes!r}: {spec.rule()}")
    dimensions = data.get('dimensions') or {}
    if not isinstance(dimensions, dict):
        raise DatasheetError(f"datasheet field 'dimensions' = {dimensions!r}: must be a "
                             f"mapping of {', '.join(DIMENSIONS)} to lengths")
    known = {}
    for name, text in dimensions.items():
        if name not in DIMENSIONS:
            raise DatasheetError(f"datasheet field 'dimensions.{name}': is not a known "
                                 f"dimension (one of {', '.join(DIMENSIONS)})")
        known[name] = parse_quantity(f'dimensions.{name}', text, ('length',))[0]
    return Datasheet(supply, figures, given, units, vanes, known, str(data.get('name') or ''))


def describe(sheet: Datasheet, name: str, value: float) -> str:
    """Return a figure's value (SI) in the unit the datasheet gives it in."""
    unit, factor = sheet.units[name]
    return f'{value / factor:.4g} {unit}'


def check_consistency(sheet: Datasheet, base: MotorParams) -> None:
    """Refuse figures that contradict each other whatever the model.

    Parameters
    ----------
    sheet : Datasheet
        The figures.
    base : MotorParams
        The base parameters (exhaust pressure, supply temperature, k, R).

    Raises
    ------
    CalibrationError
        Naming the figures: a supply pressure not above the exhaust, a speed at maximum
        power not below the free speed, more power than the stall torque times the speed
        at maximum power (or the free speed) allows, or a maximum power above the
        isentropic expansion power of the air consumed there (efficiency > 1).
    """
    f, g = sheet.figures, sheet.given
    if sheet.supply_pressure <= base.exhaust_pressure:
        raise CalibrationError(f"datasheet supply_pressure ({g['supply_pressure']}) must be "
                               f"above the exhaust pressure ({base.exhaust_pressure:g} Pa)")
    if 'speed_at_max_power' in f and f['speed_at_max_power'] >= f['free_speed']:
        raise CalibrationError(
            f"datasheet figures contradict each other: speed_at_max_power "
            f"({g['speed_at_max_power']}) must be below free_speed ({g['free_speed']})")
    if 'stall_torque' in f:
        speed_name = 'speed_at_max_power' if 'speed_at_max_power' in f else 'free_speed'
        bound = f['stall_torque'] * f[speed_name]
        if f['max_power'] >= bound:
            raise CalibrationError(
                f"datasheet figures contradict each other: max_power ({g['max_power']}) "
                f"must be below stall_torque x {speed_name} ({g['stall_torque']} x "
                f"{g[speed_name]} = {bound:.1f} W): the torque falls with speed")
    supplied = isentropic_power(base.replace(supply_pressure=sheet.supply_pressure),
                                f['air_consumption_at_max_power'])
    if f['max_power'] >= supplied:
        raise CalibrationError(
            f"datasheet figures contradict each other: max_power ({g['max_power']}) is "
            f"more than the isentropic expansion power of air_consumption_at_max_power "
            f"({g['air_consumption_at_max_power']}: {supplied:.1f} W at "
            f"{g['supply_pressure']}), an efficiency above 1")


@dataclass(frozen=True)
class Adjusted:
    """A group of parameters multiplied by one factor of the fit.

    Attributes
    ----------
    label : str
        Name in messages.
    names : tuple of str
        The parameters the factor multiplies.
    low, high : float
        Bounds of the factor.
    """

    label: str
    names: tuple[str, ...]
    low: float
    high: float


#: Parameters that grow with the motor's length: the breakaway and sliding friction of
#: the vanes and seals, the leakage paths along the vanes, the port volumes. The size
#: factor multiplies them with vane_length, so that a larger or smaller motor of the
#: base's design starts from proportionate losses.
WITH_LENGTH = ('stiction_torque', 'viscous_friction', 'vane_friction', 'internal_leakage',
               'external_leakage', 'dead_volume_a', 'dead_volume_b')

#: The fit's factors (its variables are their logarithms), in order. The ports are the
#: sonic conductances with the ISO 6358 flow law, the port widths with the paper's.
ADJUSTED = (
    Adjusted('size', ('vane_length', *WITH_LENGTH), 1.0 / 20.0, 20.0),
    Adjusted('ports', ('sonic_conductance_a', 'sonic_conductance_b'), 1.0 / 20.0, 20.0),
    Adjusted('viscous_friction', ('viscous_friction',), 1e-3, 1e3),
    Adjusted('vane_friction', ('vane_friction',), 1e-3, 1e3),
    Adjusted('internal_leakage', ('internal_leakage',), 1e-3, 1e3),
)
#: Start of a loss the base has at 0, as a fraction of the datasheet motor's own scale:
#: its torque at free speed (viscous), its torque at free speed squared (vane), its
#: flow per supply pressure (leakage).
ZERO_BASE_FRACTION = 0.02


def _adjusted(params: MotorParams, sheet: Datasheet) -> list[Adjusted]:
    out = []
    for item in ADJUSTED:
        if item.label == 'size' and 'vane_length' in sheet.dimensions:
            continue                    # a known dimension is not adjusted
        if item.label == 'ports' and params.flow_model == 'paper':
            item = Adjusted(item.label, ('port_width_a', 'port_width_b'), item.low,
                            item.high)
        out.append(item)
    return out


@dataclass
class CalibrationResult:
    """The outcome of :func:`calibrate`.

    Attributes
    ----------
    params : MotorParams
        The calibrated parameters (at the rated supply pressure).
    base : MotorParams
        The base parameters with the rated pressure, vanes and known dimensions.
    summary : Summary
        The model's figures with ``params``.
    residuals : dict[str, float]
        Relative difference model / datasheet - 1 of each given figure.
    adjusted : list of Adjusted
        The parameters the fit adjusted.
    evaluations : int
        Parameter sets measured (including those of the finite differences).
    """

    params: MotorParams
    base: MotorParams
    summary: Summary
    residuals: dict[str, float]
    adjusted: list[Adjusted]
    evaluations: int


class _Stop(Exception):
    """Raised by the residuals to end least_squares: once every figure is within
    STOP_TOLERANCE (its own tolerances would go on shrinking the small penalty), or at
    the time limit."""


class _Problem:
    """The least-squares problem: log factors -> parameters -> log figure ratios."""

    def __init__(self, start: MotorParams, sheet: Datasheet, adjusted: list[Adjusted],
                 workers: int | None) -> None:
        self.start, self.sheet, self.adjusted, self.workers = start, sheet, adjusted, workers
        f = sheet.figures
        torque = f.get('stall_torque') or 2.0 * f['max_power'] / f.get(
            'speed_at_max_power', 0.5 * f['free_speed'])
        zero_base = {'viscous_friction': torque / f['free_speed'],
                     'vane_friction': torque / f['free_speed'] ** 2,
                     'internal_leakage': f['air_consumption_at_max_power']
                     / sheet.supply_pressure}
        # What each factor multiplies: the base value, or a start for a loss it lacks.
        self.references = {
            name: getattr(start, name) or ZERO_BASE_FRACTION * zero_base.get(name, 0.0)
            for item in adjusted for name in item.names}
        self.names = list(f)
        self.targets = np.array([f[n] for n in self.names])
        self.guess = None
        self.evaluations = 0
        self.cache: dict[bytes, tuple[np.ndarray, Summary]] = {}
        self.best = (math.inf, np.zeros(len(adjusted)))     # (sum of squares, x)
        self.deadline = time.monotonic() + TIME_LIMIT

    def first_guess(self) -> np.ndarray:
        """Return the start of the fit: the size scaled to the datasheet's torque and the
        ports to its free speed, the other factors 1."""
        x = np.zeros(len(self.adjusted))
        _, summary = self.measure([x])[0]
        f = self.sheet.figures
        if summary is None:
            return x
        if 'stall_torque' in f:
            torque_ratio = f['stall_torque'] / summary.stall_torque
        else:
            torque_ratio = (f['max_power'] / f['speed_at_max_power']) / (
                summary.max_power / summary.speed_at_max_power)
        if not (math.isfinite(torque_ratio) and torque_ratio > 0.0):
            return x
        labels = [item.label for item in self.adjusted]
        size = torque_ratio if 'size' in labels else 1.0
        ports = size * f['free_speed'] / summary.free_speed
        for j, label in enumerate(labels):
            if label == 'size':
                x[j] = math.log(size)
            elif label == 'ports' and math.isfinite(ports) and ports > 0.0:
                x[j] = math.log(ports)
        return x

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the bounds of the variables (log factors)."""
        return (np.log([item.low for item in self.adjusted]),
                np.log([item.high for item in self.adjusted]))

    def params_at(self, x: np.ndarray) -> MotorParams:
        """Return the parameters at the variables x (values clipped to their rules)."""
        values = dict(self.references)
        for item, value in zip(self.adjusted, x):
            for name in item.names:
                values[name] *= math.exp(value)
        for name, value in values.items():
            high = PARAM_SPECS[name].high
            if high is not None:
                values[name] = min(value, high)
        return self.start.replace(**values)

    def measure(self, xs: list[np.ndarray]) -> list[tuple[np.ndarray, Summary | None]]:
        """Return (log ratios model / datasheet, figures) of each x, measured in one batch.

        A parameter set whose integration fails (a non-finite state) has no figures and
        counts as missing every figure.
        """
        todo = [x for x in xs if x.tobytes() not in self.cache]
        if todo:
            try:
                summaries = self._figures(todo)
            except NonFiniteStateError:
                summaries = []
                for x in todo:                   # find the one that fails
                    try:
                        summaries.extend(self._figures([x]))
                    except NonFiniteStateError:
                        summaries.append(None)
            self.evaluations += len(todo)
            for x, summary in zip(todo, summaries):
                self.cache[x.tobytes()] = (self._errors(summary), summary)
        return [self.cache[x.tobytes()] for x in xs]

    def _figures(self, xs: list[np.ndarray]) -> list[Summary]:
        summaries, best = rated_figures(
            [self.params_at(x) for x in xs], self.start.max_spool_displacement,
            None if self.guess is None else [self.guess] * len(xs),
            settling=FIT_SETTLING, workers=self.workers)
        self.guess = best[0]
        return summaries

    def _errors(self, summary: Summary | None) -> np.ndarray:
        if summary is None:
            return np.full(len(self.names), MISSING_FIGURE)
        model = np.array([getattr(summary, FIGURES[n][1]) for n in self.names])
        # Log ratios: as far off at half a figure as at twice it (relative errors would
        # make any figure that is too small look cheaper than one too large). A figure
        # the motor does not have counts as MISSING_FIGURE.
        valid = np.isfinite(model) & (model > 0.0)
        return np.where(valid, np.log(np.where(valid, model, 1.0) / self.targets),
                        MISSING_FIGURE)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        errors, _ = self.measure([x])[0]
        residuals = np.concatenate([errors, PRIOR_WEIGHT * x])
        cost = float(residuals @ residuals)
        converged = bool(np.all(np.abs(errors) <= _STOP_LOG))
        if converged or cost < self.best[0]:
            self.best = (cost, x.copy())
        if converged or time.monotonic() > self.deadline:
            raise _Stop
        return residuals

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Forward differences (backward at an upper bound), measured in one batch."""
        _, high = self.bounds()
        steps = np.where(x + DIFFERENCE_STEP <= high, DIFFERENCE_STEP, -DIFFERENCE_STEP)
        shifted = [x + step * unit for step, unit in zip(steps, np.eye(len(x)))]
        self.measure([x, *shifted])
        centre = self.residuals(x)
        return np.column_stack([(self.residuals(m) - centre) / step
                                for m, step in zip(shifted, steps)])


def calibrate(sheet: Datasheet, base: MotorParams, workers: int | None = None
              ) -> CalibrationResult:
    """Fit the adjusted parameters so that the model reproduces a datasheet.

    Parameters
    ----------
    sheet : Datasheet
        The figures.
    base : MotorParams
        The parameters the fit starts from and keeps where it does not adjust.
    workers : int, optional
        Worker threads of the batches.

    Returns
    -------
    CalibrationResult
        The calibrated parameters, the model's figures and the residuals.

    Raises
    ------
    CalibrationError
        If the figures contradict each other, or no parameter set within the bounds
        reproduces every figure within :data:`TOLERANCE` (naming the figures missed,
        the best values reached and the variables at a bound).
    ParameterError
        If the datasheet's vanes or dimensions make an invalid motor.
    """
    changes: dict[str, Any] = {'supply_pressure': sheet.supply_pressure, **sheet.dimensions}
    if sheet.vanes is not None:
        changes['vanes'] = sheet.vanes
    check_consistency(sheet, base)
    start = base.replace(**changes)
    problem = _Problem(start, sheet, _adjusted(start, sheet), workers)
    low, high = problem.bounds()
    x0 = np.clip(problem.first_guess(), low + 1e-9, high - 1e-9)
    try:
        x = least_squares(problem.residuals, x0, jac=problem.jacobian, bounds=(low, high),
                          method='trf', x_scale=1.0, ftol=FIT_TOLERANCE, xtol=FIT_TOLERANCE,
                          max_nfev=MAX_EVALUATIONS).x
    except _Stop:
        x = problem.best[1]
    errors, summary = problem.measure([x])[0]
    if summary is None:
        raise CalibrationError('no parameter set reproduces the datasheet: the model\'s '
                               'integration fails (a non-finite state) for every parameter '
                               'set the fit tried')
    residuals = dict(zip(problem.names, (math.expm1(float(e)) for e in errors)))
    missed = [n for n, e in residuals.items() if not abs(e) <= TOLERANCE]
    if missed:
        at_bounds = [f"{item.label} ({'lower' if value <= lo + 1e-6 else 'upper'})"
                     for item, value, lo, hi in zip(problem.adjusted, x, low, high)
                     if value <= lo + 1e-6 or value >= hi - 1e-6]
        details = '; '.join(
            f'{n} {sheet.given[n]} (best {describe(sheet, n, getattr(summary, FIGURES[n][1]))}, '
            f'{residuals[n]:+.1%})' for n in missed)
        bound_text = (f"; the fit ended at the bound of {', '.join(at_bounds)}" if at_bounds
                      else '; with every adjusted parameter inside its bounds: the model, '
                           "with the base's other parameters, cannot have these figures "
                           'together')
        raise CalibrationError(
            f'no parameter set reproduces the datasheet within {TOLERANCE:.0%}: {details}'
            f'{bound_text}')
    return CalibrationResult(problem.params_at(x), start, summary, residuals,
                             problem.adjusted, problem.evaluations)


def _yaml_value(value: Any) -> str:
    """Return a scalar as YAML that both PyYAML and the ROS 2 params parser read back."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return '"' + value.replace('\\', '\\\\').replace('"', '\\"') + '"'
    if isinstance(value, float):
        text = repr(value)
        mantissa, e, exponent = text.partition('e')
        if e and '.' not in mantissa:
            text = f'{mantissa}.0e{exponent}'     # PyYAML reads 1e-09 as a string
        return text
    return str(value)


def format_residuals(result: CalibrationResult, sheet: Datasheet) -> list[str]:
    """Return the table of datasheet figures against the model's, one line each."""
    rows = [(name, sheet.given[name],
             describe(sheet, name, getattr(result.summary, FIGURES[name][1])),
             f'{error:+.2%}') for name, error in result.residuals.items()]
    rows.insert(0, ('figure', 'datasheet', 'model', 'residual'))
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    return [f'{a:<{widths[0]}s}  {b:>{widths[1]}s}  {c:>{widths[2]}s}  {d:>{widths[3]}s}'
            for a, b, c, d in rows]


def format_changes(result: CalibrationResult) -> list[str]:
    """Return one line per adjusted parameter: base value and calibrated value."""
    names = dict.fromkeys(name for item in result.adjusted for name in item.names)
    return [f'{name:<22s}{getattr(result.base, name):>12.4g} -> '
            f'{getattr(result.params, name):<12.4g} {PARAM_SPECS[name].unit}'
            for name in names]


def write_params_file(result: CalibrationResult, sheet: Datasheet, path: str | Path,
                      sources: tuple[str, str], node_values: Mapping[str, Any]) -> Path:
    """Write a complete motor_node params file of the calibrated motor.

    Parameters
    ----------
    result : CalibrationResult
        The calibration.
    sheet : Datasheet
        Its datasheet (for the header).
    path : str or Path
        The file to write; its directory is created if needed.
    sources : tuple of str
        The datasheet and base file names, for the header.
    node_values : mapping
        motor_node's own parameters of the base file; the others take their defaults.

    Returns
    -------
    Path
        The file written.
    """
    title = f' ({sheet.name})' if sheet.name else ''
    lines = [f'# A motor calibrated to the datasheet {sources[0]}{title} by',
             f'# python -m airmotor_sim calibrate, from the base {sources[1]}.',
             (f"# The model's figures at {sheet.given['supply_pressure']}, valves at full "
              f'opening (docs/characteristics.md):'),
             *(f'#   {line}' for line in format_residuals(result, sheet)),
             '# Adjusted from the base:',
             *(f'#   {line}' for line in format_changes(result)),
             '# Use: ros2 run airmotor_sim motor_node --ros-args --params-file THIS_FILE',
             '#      python -m airmotor_sim characteristics --params THIS_FILE --output DIR',
             '/**:', '  ros__parameters:']
    for name, value in result.params.as_dict().items():
        if value is None:
            continue
        spec = PARAM_SPECS[name]
        unit = f' [{spec.unit}]' if spec.unit and spec.unit != '1' else ''
        lines.append(f'    {name}: {_yaml_value(value)}  # {spec.description}{unit}')
    lines.append("    # motor_node's own parameters (the offline simulator ignores them):")
    node = {**NodeConfig().as_dict(), **{k: v for k, v in node_values.items()
                                         if k in NODE_SPECS}}
    for name, value in node.items():
        spec = NODE_SPECS[name]
        unit = f' [{spec.unit}]' if spec.unit and spec.unit != '1' else ''
        lines.append(f'    {name}: {_yaml_value(value)}  # {spec.description}{unit}')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines) + '\n')
    return path
