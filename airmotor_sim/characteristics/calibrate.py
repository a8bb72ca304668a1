"""Calibration of the model to a motor's datasheet (docs/characteristics.md).

Given a datasheet (:func:`~airmotor_sim.characteristics.datasheet.read_datasheet`) and a
base params file, :func:`calibrate` sets the rated supply pressure, the
number of vanes and the known dimensions, then fits five factors (:data:`ADJUSTED`) with
:func:`scipy.optimize.least_squares` (bounded trust region) until the figures
:func:`~airmotor_sim.characteristics.measure.rated_figures` measures at full valve opening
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

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from airmotor_sim.characteristics.datasheet import FIGURES, Datasheet, describe
from airmotor_sim.characteristics.measure import Summary, isentropic_power, rated_figures
from airmotor_sim.characteristics.steady import Settling
from airmotor_sim.physics.integrators import NonFiniteStateError
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: Largest relative difference allowed between a datasheet figure and the model's.
TOLERANCE = 0.02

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


class CalibrationError(ValueError):
    """Figures that contradict each other or that no parameter set can meet."""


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
