"""The speed controller's settings searched against the benchmark's targets on one
motor, as the loop over DDS sees it: ``python -m airmotor_sim tune-controller``.

Why a tuner, and why this one: settings that meet the targets in one process (the
controller sampling on the physics grid, measurements and commands passed at once)
can miss them over DDS, where the controller's timer falls at some phase of the
motor's publications and every message takes time: on the realistic motor the shipped
defaults settle in 0.295 s with 6 % overshoot offline, and overshot the 0 -> 40 rad/s
step by 15-20 % over DDS (issue 29). So every setting is judged by
:func:`~airmotor_sim.evaluation.runners.run_driver_loop` (motor_node's driver core with
the motor's sensor models) in the loops of :data:`DDS_LOOPS`, with the latency the DDS
loop adds (:data:`~airmotor_sim.evaluation.runners.DDS_LATENCY`
and :data:`~airmotor_sim.evaluation.runners.DDS_LATE_LATENCY`) at each of the timer
phases of :data:`~airmotor_sim.evaluation.runners.DDS_TIMER_PHASES`, on the speed steps
of the controller benchmark (:data:`STEP_PHASES`); its score is the worst of them
(:func:`score`): a setting that meets the targets in every loop meets them whatever
phase a DDS run draws. What no setting helps, and this model leaves out, is a machine
whose cores are shared by more work than they have time for: then the nodes' timers
and ticks come late by many milliseconds (see docs/controller.md).

The search (:func:`tune`) is a compass search in the logarithms of the settings of
:data:`TUNED_NAMES` (gains, the derivative's filter, feedforward, the overlap's
compensation, the reference's rate limit: the loop's scales are ratios): from the
start, all 2n neighbours a step away are judged at once (in parallel, by a
:class:`~airmotor_sim.offline.cluster.RunPool`: local processes or a dask cluster),
the best is taken if it scores better, else the step is halved; below 2 % the search
starts again from the best with the first step, until the budget of settings is
spent. The runs are deterministic and the pool returns results in order, so the same
inputs give the same tuned file wherever it ran.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable, Sequence

from airmotor_sim.control.speed_loop import CONTROLLER_SPECS, ControllerConfig
from airmotor_sim.config_schema import yaml_scalar
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.evaluation.controller_benchmark import (
    BENCHMARK_SCENARIO,
    MAX_OVERSHOOT,
    PHASES,
    SETTLING_TIME,
    benchmark_figures,
)
from airmotor_sim.evaluation.runners import (
    DDS_LATE_LATENCY,
    DDS_LATENCY,
    DDS_TIMER_PHASES,
    LoopLatency,
    run_driver_loop,
)
from airmotor_sim.evaluation.scenario import Scenario
from airmotor_sim.offline.cluster import RunPool
from airmotor_sim.physics.params import MotorParams

#: The settings searched; the others (rate, limits, stop rules, watchdogs, the position
#: loop) keep the starting file's values.
TUNED_NAMES = ('kp', 'ki', 'kd', 'derivative_filter_time', 'feedforward_gain',
               'dead_band_compensation', 'setpoint_rate_limit')
#: Where a search starts a setting that starts at 0 (or off): a step of it is a ratio.
SMALLEST = {'kp': 1e-7, 'ki': 1e-5, 'kd': 1e-9, 'derivative_filter_time': 1e-4,
            'feedforward_gain': 1e-7,
            'dead_band_compensation': 1e-6, 'setpoint_rate_limit': 10.0}
#: The phases judged: the benchmark's speed steps with targets, 0 -> 40 and 40 -> -20
#: rad/s, in the benchmark's scenario cut after them (the stop, -20 -> 0 rad/s, met its
#: targets by a wide margin, 0.1 s and 0 %, with every setting the searches found:
#: ``benchmark-controller`` shows every phase of the tuned file).
STEP_PHASES = PHASES[:2]
STEPS_SCENARIO = Scenario(STEP_PHASES[-1].end, tuple(
    event for event in BENCHMARK_SCENARIO.events if event.time < STEP_PHASES[-1].end))
#: The loops a setting is judged in: the DDS latency, median and late, at each timer
#: phase. Not the loop in one process (``benchmark-controller`` shows it): over DDS there
#: is always latency, and with the loop in one process among them the best setting found
#: on the realistic motor settled in 0.305 s in its worst loop, 0.295 s without.
DDS_LOOPS = tuple(replace(latency, timer_phase=phase)
                  for latency in (DDS_LATENCY, DDS_LATE_LATENCY) for phase in DDS_TIMER_PHASES)
#: Settings judged by default (each in every loop of DDS_LOOPS).
DEFAULT_BUDGET = 300
#: The first step (a factor of 2) and the smallest (2 %), as logarithms.
FIRST_STEP = math.log(2.0)
SMALLEST_STEP = math.log(1.02)
#: A step that never settles counts as this many times its target (keeps scores finite).
WORST_RATIO = 10.0


@dataclass(frozen=True)
class Plant:
    """What a setting is judged on: a motor, motor_node's settings (its sensor models)
    and the loops' latencies (the k-th loop with the sensor noise of ``noise_seed`` +
    k)."""

    params: MotorParams
    node: NodeConfig
    loops: tuple[LoopLatency, ...] = DDS_LOOPS


#: The settling time (s) and overshoot (%) of each phase of STEP_PHASES in one loop.
StepFigures = tuple[tuple[float, float], ...]


def step_figures(job: tuple[Plant, ControllerConfig, LoopLatency, int]) -> StepFigures:
    """Run the benchmark with one setting in one loop; return its steps' figures.

    Parameters
    ----------
    job : tuple
        (plant, controller settings, latency, noise seed of the sensor models): what a
        pool maps.

    Returns
    -------
    tuple
        (settling time s, overshoot %) of each phase of :data:`STEP_PHASES`.
    """
    plant, config, latency, seed = job
    run = run_driver_loop(plant.params, plant.node.replace(noise_seed=seed), config,
                          STEPS_SCENARIO, latency)
    return tuple((f.settling_time, f.overshoot) for f in benchmark_figures(run, STEP_PHASES))


def ratio(settling: float, overshoot: float) -> float:
    """Return how far a step is from its targets: the larger of settling time and
    overshoot over their targets (at most 1: met), at most :data:`WORST_RATIO`."""
    return min(WORST_RATIO, max(settling / SETTLING_TIME, overshoot / MAX_OVERSHOOT))


def score(figures: Sequence[StepFigures]) -> float:
    """Return the score of a setting from its figures in every loop (lower is better):
    the worst step's :func:`ratio`, plus a hundredth of the mean ratio so that of two
    settings with the same worst step the one better elsewhere wins."""
    ratios = [ratio(*step) for loop in figures for step in loop]
    return max(ratios) + 0.01 * sum(ratios) / len(ratios)


def worst(figures: Sequence[StepFigures]) -> StepFigures:
    """Return, for each step, the largest settling time and overshoot over the loops."""
    return tuple((max(loop[i][0] for loop in figures), max(loop[i][1] for loop in figures))
                 for i in range(len(STEP_PHASES)))


@dataclass(frozen=True)
class TuningResult:
    """A search's outcome.

    Attributes
    ----------
    start, tuned : ControllerConfig
        The settings it started from and the best it found.
    start_figures, tuned_figures : tuple
        Their worst figures over the loops (:func:`worst`).
    start_score, tuned_score : float
        Their :func:`score`.
    evaluations : int
        Settings judged (each in every loop).
    """

    start: ControllerConfig
    tuned: ControllerConfig
    start_figures: StepFigures
    tuned_figures: StepFigures
    start_score: float
    tuned_score: float
    evaluations: int

    @property
    def meets_targets(self) -> bool:
        """True if the tuned setting meets the targets in every loop."""
        return all(settling <= SETTLING_TIME and overshoot <= MAX_OVERSHOOT
                   for settling, overshoot in self.tuned_figures)


def _setting(start: ControllerConfig, point: Sequence[float]) -> ControllerConfig:
    values = {}
    for name, x in zip(TUNED_NAMES, point):
        high = CONTROLLER_SPECS[name].high
        # Four digits: the file reads as a tuned setting, and a step of 2 % stays a step.
        value = float(f'{math.exp(x):.4g}')
        values[name] = min(value, high) if high is not None else value
    return start.replace(**values)


def tune(plant: Plant, start: ControllerConfig, pool: RunPool,
         budget: int = DEFAULT_BUDGET,
         progress: Callable[[int, int, float, StepFigures], None] | None = None
         ) -> TuningResult:
    """Search the settings of :data:`TUNED_NAMES` for the lowest :func:`score`.

    Parameters
    ----------
    plant : Plant
        The motor, its sensor models and the loops it is judged in.
    start : ControllerConfig
        Where the search starts; the settings not searched keep its values.
    pool : RunPool
        What runs the benchmark runs.
    budget : int
        Most settings to judge, the start included (at least 1 + 2 n).
    progress : callable, optional
        Called after each round as ``progress(judged, budget, best score, best worst
        figures)``.

    Returns
    -------
    TuningResult
        The best setting found and its figures beside the start's.

    Raises
    ------
    ValueError
        If the budget cannot pay for one round.
    """
    round_size = 2 * len(TUNED_NAMES)
    if budget < 1 + round_size:
        raise ValueError(f'budget = {budget}: must be at least {1 + round_size} settings '
                         f'(the start and one round of {round_size})')

    def judge(settings: list[ControllerConfig]) -> list[tuple[float, StepFigures]]:
        # Each loop with noise of its own: the 2 % band of -20 rad/s is 0.4 rad/s, about
        # the encoder's resolution, and a setting tuned on one draw of the noise settles
        # in 0.285 s on it and in 0.36 s on the next.
        jobs = [(plant, config, loop, plant.node.noise_seed + k) for config in settings
                for k, loop in enumerate(plant.loops)]
        figures = pool.map(step_figures, jobs)
        per_setting = len(plant.loops)
        return [(score(figures[i:i + per_setting]), worst(figures[i:i + per_setting]))
                for i in range(0, len(figures), per_setting)]

    point = [math.log(max(getattr(start, name), SMALLEST[name])) for name in TUNED_NAMES]
    (start_score, start_figures), = judge([start])
    best_score, best_figures, judged = start_score, start_figures, 1
    best = start
    step = FIRST_STEP
    while judged + round_size <= budget:
        if step < SMALLEST_STEP:
            step = FIRST_STEP     # converged with budget left: search again from the best
        points = [[x + sign * step * (i == j) for j, x in enumerate(point)]
                  for i in range(len(point)) for sign in (1.0, -1.0)]
        settings = [_setting(start, p) for p in points]
        results = judge(settings)
        judged += len(settings)
        i = min(range(len(results)), key=lambda k: results[k][0])
        if results[i][0] < best_score:
            best_score, best_figures = results[i]
            point, best = points[i], settings[i]
        else:
            step /= 2.0
        if progress is not None:
            progress(judged, budget, best_score, best_figures)
    return TuningResult(start, best, start_figures, best_figures, start_score, best_score,
                        judged)


#: Columns of :func:`figure_table`.
TABLE_COLUMNS = ('step', 'figure', 'target', 'before', 'after')


def figure_table(result: TuningResult) -> list[tuple[str, ...]]:
    """Return the targets and the worst figures before and after as table rows."""
    rows = []
    for phase, before, after in zip(STEP_PHASES, result.start_figures, result.tuned_figures):
        rows.append((phase.name, 'settling_s', f'<= {SETTLING_TIME:g}', f'{before[0]:.3f}',
                     f'{after[0]:.3f}'))
        rows.append((phase.name, 'overshoot_pct', f'<= {MAX_OVERSHOOT:g}', f'{before[1]:.1f}',
                     f'{after[1]:.1f}'))
    return rows


def params_file_text(result: TuningResult, header: Sequence[str]) -> str:
    """Return the tuned settings as a speed_controller params file, in the layout of
    ``config/speed_controller.yaml`` (every parameter, with its meaning and unit).

    Parameters
    ----------
    result : TuningResult
        The search.
    header : sequence of str
        Comment lines to put first (without the ``#``): where it came from.
    """
    lines = [f'# {line}' if line else '#' for line in header]
    widths = [max(len(row[i]) for row in [TABLE_COLUMNS, *figure_table(result)])
              for i in range(len(TABLE_COLUMNS))]
    for row in [TABLE_COLUMNS, *figure_table(result)]:
        lines.append('#   ' + '  '.join(f'{cell:<{w}s}' for cell, w in zip(row, widths)))
    lines += ['# Use: ros2 run airmotor_sim speed_controller --ros-args --params-file THIS_FILE',
              '/**:', '  ros__parameters:']
    for name, value in result.tuned.as_dict().items():
        spec = CONTROLLER_SPECS[name]
        unit = f' [{spec.unit}]' if spec.unit else ''
        tuned = ' (tuned)' if name in TUNED_NAMES else ''
        lines.append(f'    {name}: {yaml_scalar(value)}  # {spec.description}{tuned}{unit}')
    return '\n'.join(lines) + '\n'

