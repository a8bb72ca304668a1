"""Calibration of the model to a motor's datasheet (docs/characteristics.md).

Given a datasheet (:func:`~airmotor_sim.characteristics.datasheet.read_datasheet`) and a
base params file (the design's proportions and models), :func:`calibrate` first scales a
motor to the sheet (:mod:`airmotor_sim.characteristics.scaling`: displacement from the
torque, bore and vane length at a usual L/D, valve capacity from the air consumption,
inertia, vane friction and leakage by their laws at that size), then fits the few
numbers of that design (:data:`VARIABLES`) with :func:`scipy.optimize.least_squares`
(bounded trust region) within physical bounds around it, until the figures
:func:`~airmotor_sim.characteristics.measure.rated_figures` measures at full valve opening
match the sheet's at every pressure it gives. A sheet of one pressure is also fitted,
with a smaller weight, to the published correction factors of catalogue motors at
another pressure (:mod:`airmotor_sim.characteristics.catalogue`), so that the motor is
right at every supply pressure.

The fit is bounded by a budget of parameter sets measured (:data:`BUDGET`), not by time:
the same sheet gives the same motor on any machine and under any load. Its measurements
go in independent batches through one ``map``-like callable (:data:`Mapper`; default
:func:`local_map`, worker threads), each item a motor at the fit's pressures
(:func:`evaluate`), so that a process or cluster pool can take them; no result depends on
the order they are measured in. The result is checked against what catalogue motors obey
(:func:`plausibility`) and refused with the reason if it is outside, unless the caller
allows it (then the fit's bounds are wide too). Figures that contradict each other, or
that no parameter set within the bounds meets, are refused with one error naming them,
the best values reached, and what stopped the fit.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np
from scipy.optimize import least_squares

from airmotor_sim.characteristics import catalogue
from airmotor_sim.characteristics.datasheet import FIGURES, Datasheet, describe
from airmotor_sim.characteristics.measure import Summary, isentropic_power, rated_figures
from airmotor_sim.characteristics.scaling import (
    ASPECT,
    ASPECT_RANGE,
    CAPACITY_RANGE,
    CAPACITY_RATIO,
    DRY_FRICTION_RANGE,
    DRY_FRICTION_SHARE_MAX,
    ECCENTRICITY_RANGE,
    LEAKAGE_RANGE,
    VANE_FRICTION_RANGE,
    VISCOUS_SHARE,
    VISCOUS_SHARE_MAX,
    Design,
    design_params,
    physical_estimates,
    start_design,
    valve_capacity,
)
from airmotor_sim.characteristics.steady import Settling
from airmotor_sim.characteristics.units import gauge_bar
from airmotor_sim.config_schema import ParameterError
from airmotor_sim.physics.integrators import NonFiniteStateError
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: Largest relative difference allowed between a datasheet figure and the model's.
TOLERANCE = 0.02
#: Weight of the penalty on each change against the figures' relative errors.
PRIOR_WEIGHT = 1e-3
#: The fit stops as soon as every figure is within this relative error (and the
#: catalogue factors within CATALOGUE_BAND).
STOP_TOLERANCE = 2e-3
_STOP_LOG = math.log1p(STOP_TOLERANCE)
#: Most parameter sets the fit measures (each at every pressure of the fit), including
#: those of the finite differences: the fit's budget.
BUDGET = 120
#: least_squares' ftol and xtol: a fit that improves its cost or moves its variables by
#: less than this in an iteration has converged.
FIT_TOLERANCE = 1e-3
#: How steady state is detected during the fit: as characteristics does, but a run is
#: never longer than 8 s (motors so slow are far from any datasheet's figures).
FIT_SETTLING = Settling(longest_duration=8.0)
#: Residual of a figure the motor does not have (it stalls, or its integration fails).
MISSING_FIGURE = -10.0
#: Step of the forward differences, in the units of the variables (log factors).
DIFFERENCE_STEP = 1e-2
#: The catalogue factors a one-pressure sheet is also fitted to; the band around the
#: table's factor inside which they cost nothing (the sheet's figures decide there); the
#: weight of the difference beyond it; the largest difference from the table a plausible
#: motor has. All are absolute factors (the table's are 0.33 to 1.13).
CATALOGUE_KINDS = ('power', 'speed')
CATALOGUE_BAND = 0.04
CATALOGUE_WEIGHT = 1.0
CATALOGUE_TOLERANCE = 0.1

#: The shares of the stall torque the plausibility rules limit that no bound of a variable
#: can (they depend on the model's figures): the viscous drag at free speed and the dry
#: friction. Beyond this fraction of its limit, a share counts as a residual of the fit.
SHARE_MARGIN = 0.95
SHARE_LIMITS = (VISCOUS_SHARE_MAX, DRY_FRICTION_SHARE_MAX)

#: A ``map``-like callable: ``mapper(function, items)`` returns ``[function(item) for
#: item in items]`` in order, evaluated anywhere (threads, processes, a cluster).
Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], list]
#: Progress callback: one line of text.
ProgressLine = Callable[[str], None]


class CalibrationError(ValueError):
    """Figures that contradict each other or that no parameter set can meet."""


def local_map(workers: int | None = None) -> Mapper:
    """Return a :data:`Mapper` over worker threads (the compiled kernels release the GIL).

    Parameters
    ----------
    workers : int, optional
        Threads; default the number of CPUs.
    """
    def run(function: Callable[[Any], Any], items: Sequence[Any]) -> list:
        items = list(items)
        threads = min(len(items), workers or os.cpu_count() or 1)
        if threads <= 1:
            return [function(item) for item in items]
        with ThreadPoolExecutor(max_workers=threads) as pool:
            return list(pool.map(function, items))
    return run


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
class Variable:
    """One number of the scaled :class:`~airmotor_sim.characteristics.scaling.Design`
    that the fit adjusts, as a factor on the motor scaled to the sheet.

    Attributes
    ----------
    label : str
        The Design field.
    plausible : tuple of float
        Bounds of the factor (the physical bounds around the scaled motor).
    wide : tuple of float
        Bounds with implausible results allowed.
    """

    label: str
    plausible: tuple[float, float]
    wide: tuple[float, float]


#: The fit's variables (its unknowns are their logarithms), in order.
VARIABLES = (
    Variable('displacement', (0.5, 2.0), (0.25, 4.0)),
    Variable('aspect', (ASPECT_RANGE[0] / ASPECT, ASPECT_RANGE[1] / ASPECT), (0.1, 5.0)),
    Variable('capacity', (CAPACITY_RANGE[0] / CAPACITY_RATIO,
                          CAPACITY_RANGE[1] / CAPACITY_RATIO), (0.05, 20.0)),
    Variable('viscous_friction', (0.002 / VISCOUS_SHARE, VISCOUS_SHARE_MAX / VISCOUS_SHARE),
             (1e-3, 100.0)),
    Variable('dry_friction', DRY_FRICTION_RANGE, (1e-3, 10.0)),
    Variable('vane_friction', VANE_FRICTION_RANGE, (1e-3, 1e3)),
    Variable('leakage', LEAKAGE_RANGE, (1e-3, 1e3)),
)


@dataclass(frozen=True)
class Target:
    """A figure the fit aims at: of the motor at pressure ``pressure`` (an index into the
    fit's pressures), a Summary attribute, its value in SI, the catalogue factor it is
    (0 for a figure of the sheet), and how it is shown (label, as given, the sheet whose
    units describe it, its datasheet name)."""

    pressure: int
    attribute: str
    value: float
    factor: float
    label: str
    given: str
    sheet: Datasheet
    name: str

    @property
    def from_catalogue(self) -> bool:
        """True for a catalogue factor, not a figure of the sheet."""
        return self.factor != 0.0


@dataclass(frozen=True)
class Check:
    """One rule catalogue motors obey, and the calibrated motor's value."""

    label: str
    value: float
    low: float
    high: float

    @property
    def ok(self) -> bool:
        """True if the value is within [low, high]."""
        return self.low <= self.value <= self.high

    def __str__(self) -> str:
        return (f"{self.label} {self.value:.3g} ({'' if self.ok else 'outside '}"
                f"{self.low:.3g} to {self.high:.3g})")


@dataclass(frozen=True)
class FigureRow:
    """One line of the table of figures: label, as given, the model's, residual."""

    label: str
    given: str
    model: str
    residual: float


@dataclass
class CalibrationResult:
    """The outcome of :func:`calibrate`.

    Attributes
    ----------
    params : MotorParams
        The calibrated parameters (at the rated supply pressure).
    base : MotorParams
        The base parameters with the rated pressure and vanes.
    scaled : MotorParams
        The motor scaled to the sheet, where the fit started.
    summary : Summary
        The model's figures with ``params`` at the rated pressure.
    residuals : dict[str, float]
        Relative difference model / datasheet - 1 of each figure of the sheet, by label
        (the figure's name; ``'<name> at <pressure>'`` for other pressures).
    figures : list of FigureRow
        Every target: the sheet's figures, then the catalogue factors if fitted.
    variables : dict[str, float]
        Each fitted Variable's factor on the scaled motor.
    checks : list of Check
        The plausibility rules and the motor's values.
    evaluations : int
        Parameter sets measured (including those of the finite differences).
    stopped : str
        What ended the fit: 'converged' (every target met), 'budget', or 'no progress'
        (an iteration changed the cost or the variables by less than FIT_TOLERANCE).
    """

    params: MotorParams
    base: MotorParams
    scaled: MotorParams
    summary: Summary
    residuals: dict[str, float]
    figures: list[FigureRow]
    variables: dict[str, float]
    checks: list[Check]
    evaluations: int
    stopped: str


class _Stop(Exception):
    """Raised by the residuals to end least_squares: once every figure is within
    STOP_TOLERANCE (its own tolerances would go on shrinking the small penalty), or when
    the next batch would exceed the budget."""


#: A fit's measurement: the motor at each of the fit's pressures, and the grid index of
#: the expected maximum power at each.
Item = tuple[tuple[MotorParams, ...], tuple[int, ...]]


def evaluate(item: Item) -> tuple[list[Summary], list[int]] | None:
    """Measure one parameter set of the fit at each of its pressures (a Mapper's function).

    Parameters
    ----------
    item : Item
        The motors (one per pressure) and the guesses of their maximum power's index.

    Returns
    -------
    tuple or None
        The figures and the grid index of each maximum power (the
        :func:`~airmotor_sim.characteristics.measure.rated_figures` result), or None if
        the integration fails (a non-finite state).
    """
    params, guesses = item
    try:
        return rated_figures(list(params), params[0].max_spool_displacement, list(guesses),
                             settling=FIT_SETTLING, workers=1)
    except NonFiniteStateError:
        return None


def _targets(sheet: Datasheet, base: MotorParams) -> tuple[list[float], list[Target]]:
    """Return the fit's supply pressures and targets: the sheet's figures at each of its
    pressures; for a one-pressure sheet, also the catalogue factors at another."""
    pressures, targets = [sheet.supply_pressure], []
    for i, part in enumerate((sheet, *sheet.other_pressures)):
        if i:
            pressures.append(part.supply_pressure)
        suffix = f" at {part.given['supply_pressure']}" if i else ''
        targets += [Target(i, FIGURES[n][1], v, 0.0, n + suffix, part.given[n], part, n)
                    for n, v in part.figures.items()]
    rated = gauge_bar(base)
    if not sheet.other_pressures and catalogue.in_range(rated):
        point = 4.0 if rated >= 5.0 else 7.0
        pressures.append(base.exhaust_pressure + point * 1e5)
        for kind, name in zip(CATALOGUE_KINDS, ('max_power', 'free_speed')):
            factor = catalogue.correction_factor(kind, point, rated)
            value = factor * sheet.figures[name]
            targets.append(Target(len(pressures) - 1, FIGURES[name][1], value, factor,
                                  f'{name} at {point:g} bar gauge (catalogue x{factor:.2f})',
                                  describe(sheet, name, value), sheet, name))
    return pressures, targets


class _Problem:
    """The least-squares problem: log factors -> parameters -> weighted log ratios."""

    def __init__(self, base: MotorParams, sheet: Datasheet, wide: bool, mapper: Mapper,
                 progress: ProgressLine | None) -> None:
        self.base, self.sheet, self.mapper, self.progress = base, sheet, mapper, progress
        self.known = dict(sheet.dimensions)
        self.start = start_design(sheet.figures, base)
        dropped = set()
        if {'body_radius', 'vane_length'} & set(self.known):
            dropped.add('aspect')
        if {'body_radius', 'vane_length'} <= set(self.known):
            dropped.add('displacement')
        self.variables = [v for v in VARIABLES if v.label not in dropped]
        bounds = [v.wide if wide else v.plausible for v in self.variables]
        self.low = np.log([b[0] for b in bounds])
        self.high = np.log([b[1] for b in bounds])
        self.pressures, self.targets = _targets(sheet, base)
        self.values = np.array([t.value for t in self.targets])
        self.factors = np.array([t.factor for t in self.targets])
        self.sheet_rows = self.factors == 0.0
        self.guesses = (9,) * len(self.pressures)      # the middle of the 20-point grid
        self.evaluations = 0
        self.cache: dict[bytes, tuple[np.ndarray, list[Summary] | None]] = {}
        self.indices: dict[bytes, list[int]] = {}
        self.excess: dict[bytes, np.ndarray] = {}
        self.wide = wide
        self.best = (math.inf, np.zeros(len(self.variables)))     # (cost, x)
        self.stopped = 'no progress'

    def design_at(self, x: np.ndarray) -> Design:
        """Return the design at the variables x."""
        return replace(self.start, **{
            v.label: getattr(self.start, v.label) * math.exp(value)
            for v, value in zip(self.variables, x)})

    def params_at(self, x: np.ndarray) -> MotorParams:
        """Return the parameters at the variables x (at the rated pressure; values
        clipped to the upper bounds of their rules)."""
        params = design_params(self.base, self.design_at(x), self.known)
        clipped = {name: PARAM_SPECS[name].high for name, value in params.as_dict().items()
                   if isinstance(value, float) and PARAM_SPECS[name].high is not None
                   and value > PARAM_SPECS[name].high}
        return params.replace(**clipped) if clipped else params

    def _item(self, x: np.ndarray) -> Item | None:
        try:
            params = self.params_at(x)
        except ParameterError:
            return None
        return (tuple(params.replace(supply_pressure=p) for p in self.pressures),
                self.guesses)

    def measure(self, xs: list[np.ndarray]) -> list[tuple[np.ndarray, list[Summary] | None]]:
        """Return (log ratios model / target, figures per pressure) of each x; the new
        ones are measured in one batch through the mapper."""
        todo = list({x.tobytes(): x for x in xs if x.tobytes() not in self.cache}.values())
        if todo:
            if self.evaluations + len(todo) > BUDGET:
                self.stopped = 'budget'
                raise _Stop
            items = [self._item(x) for x in todo]
            valid = [item for item in items if item is not None]
            measured = iter(self.mapper(evaluate, valid))
            self.evaluations += len(todo)
            for x, item in zip(todo, items):
                result = next(measured) if item is not None else None
                summaries = None if result is None else result[0]
                self.cache[x.tobytes()] = (self._errors(summaries), summaries)
                self.excess[x.tobytes()] = self._excess(item, summaries)
                if result is not None:
                    self.indices[x.tobytes()] = result[1]
            # The next batch's guesses: the maximum powers of the batch's first motor, the
            # fit's current point (so they do not depend on the order of measurement).
            first = self.indices.get(xs[0].tobytes())
            if first is not None:
                self.guesses = tuple(first)
            if self.progress is not None:
                worst = min((float(np.max(np.abs(e[self.sheet_rows])))
                             for e, _ in self.cache.values()), default=math.inf)
                self.progress(f'calibrate: {self.evaluations}/{BUDGET} parameter sets '
                              f'measured; worst figure, best so far: {math.expm1(worst):.1%}')
        return [self.cache[x.tobytes()] for x in xs]

    def _errors(self, summaries: list[Summary] | None) -> np.ndarray:
        if summaries is None:
            return np.full(len(self.targets), MISSING_FIGURE)
        model = np.array([getattr(summaries[t.pressure], t.attribute) for t in self.targets])
        # Log ratios: as far off at half a figure as at twice it. A figure the motor does
        # not have counts as MISSING_FIGURE.
        valid = np.isfinite(model) & (model > 0.0)
        return np.where(valid, np.log(np.where(valid, model, 1.0) / self.values),
                        MISSING_FIGURE)

    def _excess(self, item: Item | None, summaries: list[Summary] | None) -> np.ndarray:
        """Return how far (log) each share of :data:`SHARE_LIMITS` is beyond its margin
        (0 inside it, and always with implausible results allowed)."""
        if item is None or summaries is None or self.wide:
            return np.zeros(len(SHARE_LIMITS))
        shares = stall_shares(item[0][0], summaries[0])
        with np.errstate(divide='ignore', invalid='ignore'):
            beyond = np.log(shares / (SHARE_MARGIN * np.array(SHARE_LIMITS)))
        return np.where(np.isfinite(beyond), np.maximum(beyond, 0.0), 0.0)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        errors, _ = self.measure([x])[0]
        excess = self.excess[x.tobytes()]
        # A catalogue factor counts by how far it is outside the band around the table.
        beyond = np.abs(self.factors * np.expm1(errors)) - CATALOGUE_BAND
        figures = np.where(self.sheet_rows, errors, CATALOGUE_WEIGHT * np.sign(errors)
                           * np.maximum(beyond, 0.0))
        residuals = np.concatenate([figures, excess, PRIOR_WEIGHT * x])
        cost = float(residuals @ residuals)
        converged = bool(np.all(np.abs(errors[self.sheet_rows]) <= _STOP_LOG)
                         and np.all(beyond[~self.sheet_rows] <= 0.0) and not excess.any())
        if converged or cost < self.best[0]:
            self.best = (cost, x.copy())
        if converged:
            self.stopped = 'converged'
            raise _Stop
        return residuals

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Forward differences (backward at an upper bound), measured in one batch."""
        steps = np.where(x + DIFFERENCE_STEP <= self.high, DIFFERENCE_STEP, -DIFFERENCE_STEP)
        shifted = [x + step * unit for step, unit in zip(steps, np.eye(len(x)))]
        self.measure([x, *shifted])
        centre = self.residuals(x)
        return np.column_stack([(self.residuals(m) - centre) / step
                                for m, step in zip(shifted, steps)])


def stall_shares(params: MotorParams, summary: Summary) -> np.ndarray:
    """Return the viscous drag at free speed, M_f times the free speed, and the dry
    friction ``stiction_torque``, each over the stall torque (:data:`SHARE_LIMITS`)."""
    return np.array([params.viscous_friction * summary.free_speed,
                     params.stiction_torque]) / summary.stall_torque


def plausibility(params: MotorParams, summary: Summary) -> list[Check]:
    """Return the rules catalogue vane motors obey, with the motor's values.

    Parameters
    ----------
    params : MotorParams
        The motor, at its rated pressure.
    summary : Summary
        Its figures there.

    Returns
    -------
    list of Check
        L/D and e/B in their usual ranges; the viscous drag at free speed a small share
        of the stall torque (the free speed set by the air, not by drag); the valve
        capacity of the order of the air at free speed; vane friction and leakage within
        their ranges around their physical estimates
        (:func:`~airmotor_sim.characteristics.scaling.physical_estimates`).
    """
    estimates = physical_estimates(params)
    viscous, dry = stall_shares(params, summary)
    return [
        Check('L/D', params.vane_length / (2.0 * params.body_radius), *ASPECT_RANGE),
        Check('e/B', params.eccentricity / params.body_radius, *ECCENTRICITY_RANGE),
        Check('M_f x free speed / stall torque', viscous, 0.0, VISCOUS_SHARE_MAX),
        Check('valve capacity / air at free speed', valve_capacity(params)
              / summary.air_at_free_speed, *CAPACITY_RANGE),
        Check('dry friction / stall torque', dry, 0.0, DRY_FRICTION_SHARE_MAX),
        Check('vane friction / its estimate', params.vane_friction
              / estimates['vane_friction'], *VANE_FRICTION_RANGE),
        Check('internal leakage / its estimate', params.internal_leakage
              / estimates['internal_leakage'], *LEAKAGE_RANGE),
    ]


def calibrate(sheet: Datasheet, base: MotorParams, workers: int | None = None, *,
              allow_implausible: bool = False, mapper: Mapper | None = None,
              progress: ProgressLine | None = None) -> CalibrationResult:
    """Scale a motor to a datasheet, then fit it within physical bounds.

    Parameters
    ----------
    sheet : Datasheet
        The figures.
    base : MotorParams
        The design's proportions and models, and what is scaled from it.
    workers : int, optional
        Worker threads of the default mapper.
    allow_implausible : bool
        Fit within wide bounds and return a motor that breaks the rules of
        :func:`plausibility` (they are reported) instead of refusing it.
    mapper : Mapper, optional
        Where the batches of parameter sets are measured; default ``local_map(workers)``.
    progress : callable, optional
        Called with a line of text after each batch.

    Returns
    -------
    CalibrationResult
        The calibrated parameters, the model's figures, residuals and checks.

    Raises
    ------
    CalibrationError
        If the figures contradict each other; if no parameter set within the bounds
        reproduces every figure of the sheet within :data:`TOLERANCE` (naming the figures
        missed, the best values reached, and whether the budget or the bounds stopped
        the fit); or, unless ``allow_implausible``, if the motor breaks a rule of
        :func:`plausibility` or misses the catalogue factors by more than
        :data:`CATALOGUE_TOLERANCE`.
    ParameterError
        If the datasheet's vanes or dimensions make an invalid motor.
    """
    check_consistency(sheet, base)
    start = base.replace(supply_pressure=sheet.supply_pressure,
                         **({'vanes': sheet.vanes} if sheet.vanes is not None else {}))
    problem = _Problem(start, sheet, allow_implausible, mapper or local_map(workers),
                       progress)
    x0 = np.zeros(len(problem.variables))      # the scaled motor: inside every bound
    scaled = problem.params_at(x0)
    try:
        least_squares(problem.residuals, x0, jac=problem.jacobian,
                      bounds=(problem.low, problem.high), method='trf', x_scale=1.0,
                      ftol=FIT_TOLERANCE, xtol=FIT_TOLERANCE, max_nfev=BUDGET)
    except _Stop:
        pass
    x = problem.best[1]
    errors, summaries = problem.cache[x.tobytes()]
    if summaries is None:
        raise CalibrationError('no parameter set reproduces the datasheet: the model\'s '
                               'integration fails (a non-finite state) for every parameter '
                               'set the fit tried')
    rows = [FigureRow(t.label, t.given, describe(t.sheet, t.name,
                                                 getattr(summaries[t.pressure], t.attribute)),
                      math.expm1(float(e))) for t, e in zip(problem.targets, errors)]
    residuals = {row.label: row.residual for row, t in zip(rows, problem.targets)
                 if not t.from_catalogue}
    missed = [row for row, t in zip(rows, problem.targets)
              if not t.from_catalogue and not abs(row.residual) <= TOLERANCE]
    if missed:
        raise CalibrationError(
            f'no parameter set reproduces the datasheet within {TOLERANCE:.0%}: '
            + '; '.join(f'{r.label} {r.given} (best {r.model}, {r.residual:+.1%})'
                        for r in missed) + _stop_reason(problem, x, allow_implausible))
    params = problem.params_at(x)
    checks = plausibility(params, summaries[0])
    for t in problem.targets:
        if t.from_catalogue:
            factor = getattr(summaries[t.pressure], t.attribute) / t.sheet.figures[t.name]
            table = t.value / t.sheet.figures[t.name]
            point = (problem.pressures[t.pressure] - start.exhaust_pressure) / 1e5
            checks.append(Check(f'{t.name} factor at {point:g} bar gauge - catalogue',
                                factor - table, -CATALOGUE_TOLERANCE, CATALOGUE_TOLERANCE))
    failed = [c for c in checks if not c.ok]
    if failed and not allow_implausible:
        raise CalibrationError(
            'the fitted motor is not plausible: ' + '; '.join(str(c) for c in failed)
            + ' (--allow-implausible keeps it)')
    return CalibrationResult(params, start, scaled, summaries[0], residuals, rows,
                             {v.label: math.exp(float(value))
                              for v, value in zip(problem.variables, x)},
                             checks, problem.evaluations, problem.stopped)


def _stop_reason(problem: _Problem, x: np.ndarray, wide: bool) -> str:
    """Return what stopped a fit that missed a figure: the budget, the bounds, or
    neither (then the model cannot have the figures together)."""
    at_bounds = [f"{v.label} ({'lower' if value <= lo + 1e-6 else 'upper'})"
                 for v, value, lo, hi in zip(problem.variables, x, problem.low, problem.high)
                 if value <= lo + 1e-6 or value >= hi - 1e-6]
    if problem.stopped == 'budget':
        text = f'; the fit used its budget of {BUDGET} parameter sets'
        return text + (f", at the bound of {', '.join(at_bounds)}" if at_bounds else '')
    if at_bounds:
        kind = 'wide bound' if wide else 'physical bound'
        return (f"; the fit ended at the {kind} of {', '.join(at_bounds)}"
                + ('' if wide else ' (--allow-implausible widens them)'))
    return ('; with every variable inside its bounds: the model of this design cannot '
            'have these figures together')
