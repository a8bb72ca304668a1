"""Accuracy over the parameter envelope: random motors against the tight reference.

:data:`PARAMETER_RANGES` is the envelope of motors for which the offline solver's
accuracy is stated (docs/model.md, "Integration"): small to mid-size vane motors around
the paper's, from 3 to 24 vanes. :func:`random_case` draws a motor and a constant
command inside it; :func:`integrator_errors` runs it with a given integrator and with the
reference (:class:`~airmotor_sim.physics.integrators.AdaptiveIntegrator`, LSODA at a
tight tolerance, the same events) and returns the errors the accuracy targets are
stated in. Used by ``test/test_accuracy.py`` (some tens of motors, short runs) and
``bench/accuracy.py`` (hundreds).

The offline benchmarks (bench/offline.py, batch.py, realistic.py) time one run
(:data:`BENCH_COMMAND` for :data:`BENCH_DURATION`) with the package's solvers
(:data:`PACKAGE_SOLVERS`, :func:`package_run`) against the same adaptive solver at the
baseline's and the reference's tolerance (:func:`adaptive_run`) and state its errors
(:func:`run_errors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.offline.batch import Case
from airmotor_sim.offline.simulate import SolverConfig, simulate
from airmotor_sim.offline.soak import held_rotor_torque
from airmotor_sim.physics.integrators import AdaptiveIntegrator
from airmotor_sim.physics.model import (
    AirMotorModel,
    MotorState,
    ValveCommand,
    driving_chamber_k,
)
from airmotor_sim.physics.params import MotorParams

#: The envelope: (low, high) of each varied parameter, drawn uniformly unless the name
#: is in :data:`LOG_UNIFORM`. Eccentricity and vane length are fractions of the body
#: radius, the rotor radius a fraction of B - e (1: the rotor touches the bore, as in
#: the paper). The other parameters keep their defaults.
PARAMETER_RANGES: dict[str, tuple[float, float]] = {
    'vanes': (3, 24),
    'body_radius': (0.015, 0.06),
    'eccentricity': (0.05, 0.15),
    'rotor_radius': (0.97, 1.0),
    'vane_length': (0.5, 2.0),
    'sealing_angle': (0.15, 0.75),
    'inertia': (1e-4, 3e-3),
    'stiction_torque': (0.0, 1.0),
    'coulomb_ratio': (0.0, 1.0),
    'viscous_friction': (0.0, 0.2),
    'supply_pressure': (3e5, 8e5),
    'exhaust_pressure': (0.95e5, 1.05e5),
    'supply_temperature': (273.0, 323.0),
    'discharge_coefficient': (0.6, 0.9),
    'critical_pressure_ratio': (0.3, 0.528),
    'port_width_a': (0.001, 0.005),
    'port_width_b': (0.001, 0.005),
    'max_spool_displacement': (0.002, 0.008),
}
#: Parameters drawn uniformly in their logarithm.
LOG_UNIFORM = frozenset({'inertia'})
#: Fraction of the draws with the Fourier volume model, and its harmonics.
FOURIER_SHARE = 0.2
FOURIER_HARMONICS = (1, 20)
#: The load torque is drawn within this fraction of the stall torque, either sign.
LOAD_SHARE = 0.5


def random_case(rng: np.random.Generator) -> Case:
    """Draw a motor inside :data:`PARAMETER_RANGES` and a command for it.

    Both vane transitions are equally likely; openings are uniform in
    +-``max_spool_displacement`` for each valve (so every combination of supply, exhaust
    and closed-ish valves), the load uniform in +-:data:`LOAD_SHARE` of the stall torque.
    A draw that breaks a rule between parameters (a chamber volume <= 0) is drawn again.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness (seed it for a reproducible set).

    Returns
    -------
    Case
        Validated parameters and the command.
    """
    while True:
        draw = {}
        for name, (low, high) in PARAMETER_RANGES.items():
            if name in LOG_UNIFORM:
                draw[name] = float(math.exp(rng.uniform(math.log(low), math.log(high))))
            else:
                draw[name] = float(rng.uniform(low, high))
        radius = draw['body_radius']
        draw['vanes'] = int(rng.integers(PARAMETER_RANGES['vanes'][0],
                                         PARAMETER_RANGES['vanes'][1] + 1))
        draw['eccentricity'] *= radius
        draw['rotor_radius'] *= radius - draw['eccentricity']
        draw['vane_length'] *= radius
        draw['vane_transition'] = 'paper' if rng.random() < 0.5 else 'conservative'
        if rng.random() < FOURIER_SHARE:
            draw['volume_model'] = 'fourier'
            draw['fourier_harmonics'] = int(rng.integers(FOURIER_HARMONICS[0],
                                                         FOURIER_HARMONICS[1] + 1))
        try:
            params = MotorParams.from_mapping(draw)
        except ParameterError:
            continue
        spool = params.max_spool_displacement
        valve_a, valve_b = (float(v) for v in rng.uniform(-spool, spool, 2))
        load = LOAD_SHARE * held_rotor_torque(AirMotorModel(params))
        return Case(params, ValveCommand(valve_a, valve_b, float(rng.uniform(-load, load))))


class Sampler(Protocol):
    """What :func:`integrator_errors` runs: an integrator's ``sample`` (Fixed or
    ErrorControlled)."""

    def sample(self, state: MotorState, command: ValveCommand, interval: float,
               count: int) -> tuple[np.ndarray, MotorState]: ...


@dataclass(frozen=True)
class Errors:
    """Errors of a run against the reference, as the accuracy targets are stated.

    Attributes
    ----------
    mean_speed : float
        |mean omega - mean omega_ref| over the second half of the run, relative to
        max(|mean omega_ref|, 1 rad/s).
    pressure : float
        Largest |p - p_ref| of either chamber in Pa over the samples at which the run and
        the reference are in the same sector (see ``mismatched``).
    speed : float
        Largest |omega - omega_ref| over the samples, relative to max(max |omega_ref|,
        1 rad/s).
    mismatched : int
        Samples left out of ``pressure``: the run and the reference are on different
        sides of a vane passage there, so that a passage located a few microseconds
        apart shows as the whole pressure jump of the conservative transition.
    samples : int
        Samples compared.
    """

    mean_speed: float
    pressure: float
    speed: float
    mismatched: int
    samples: int


#: Relative tolerances of LSODA as the baseline (what a user would otherwise write) and
#: as the reference the errors are measured against.
BASELINE_RTOL = 1e-6
REFERENCE_RTOL = 1e-10


def _adaptive_states(params: MotorParams, command: ValveCommand, times: np.ndarray,
                     rtol: float) -> list[MotorState]:
    """Run solve_ivp (LSODA, events at vane passages) from rest; the states at ``times``."""
    model = AirMotorModel(params)
    return AdaptiveIntegrator(model, method='LSODA', rtol=rtol).trajectory(
        model.initial_state(), command, times)


def adaptive_run(params: MotorParams, command: ValveCommand, times: np.ndarray,
                 rtol: float) -> np.ndarray:
    """Run solve_ivp (LSODA, events at vane passages); rows (t, omega, p_a)."""
    return np.array([(s.t, s.omega, s.p_a)
                     for s in _adaptive_states(params, command, times, rtol)])


def reference_rows(case: Case, interval: float, count: int,
                   rtol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """Return the reference's (t, omega, p_a, p_b) rows at the sample times and sectors.

    Parameters
    ----------
    case : Case
        The motor and command.
    interval : float
        Sample interval in s.
    count : int
        Number of samples after the start.
    rtol : float
        Relative tolerance of LSODA.

    Returns
    -------
    rows : numpy.ndarray
        Shape (count, 4), the samples at interval, 2 interval, ...
    sectors : numpy.ndarray
        The sector index at each sample.
    """
    states = _adaptive_states(case.params, case.command, interval * np.arange(1, count + 1),
                              rtol)
    return (np.array([(s.t, s.omega, s.p_a, s.p_b) for s in states]),
            np.array([s.mode.sector for s in states]))


def integrator_errors(case: Case, integrator: Sampler, duration: float,
                      interval: float = 1e-3,
                      reference: tuple[np.ndarray, np.ndarray] | None = None) -> Errors:
    """Run ``integrator`` on ``case`` and return its errors against the reference.

    Parameters
    ----------
    case : Case
        The motor and command; the integrator must be built on ``AirMotorModel(case.params)``.
    integrator : Sampler
        The integrator under test.
    duration : float
        Simulated time in s, from rest.
    interval : float
        Sample interval in s.
    reference : tuple, optional
        :func:`reference_rows` of the same case and samples, if already computed.

    Returns
    -------
    Errors
        The errors of the run.
    """
    count = round(duration / interval)
    ref, ref_sectors = reference or reference_rows(case, interval, count)
    model = AirMotorModel(case.params)
    state = model.initial_state()
    rows, _ = integrator.sample(state, case.command, interval, count)
    rows = rows[1:]
    a_drives = driving_chamber_k(case.command.valve_a, case.command.valve_b,
                                 state.mode.a_drives)
    sectors = np.array([model.chambers.sector_of(phi, a_drives) for phi in rows[:, 1]])
    same = sectors == ref_sectors
    half = ref[:, 0] >= duration / 2
    mean_ref = ref[half, 1].mean()
    pressure = np.abs(np.column_stack([rows[:, 3] - ref[:, 2], rows[:, 4] - ref[:, 3]]))
    return Errors(
        mean_speed=float(abs(rows[half, 2].mean() - mean_ref) / max(abs(mean_ref), 1.0)),
        pressure=float(pressure[same].max()) if same.any() else 0.0,
        speed=float(np.max(np.abs(rows[:, 2] - ref[:, 1]))
                    / max(np.max(np.abs(ref[:, 1])), 1.0)),
        mismatched=int(np.count_nonzero(~same)), samples=count)


#: The offline benchmarks' run: 1 s from rest, valve A at +2 mm and B at -2 mm, 1 ms samples.
BENCH_COMMAND = ValveCommand(0.002, -0.002)
BENCH_DURATION = 1.0
BENCH_TIMES = np.arange(1, 1001) * 1e-3


#: The package's solvers the offline benchmarks time, by label: the offline default and
#: the node's integrator at its defaults.
PACKAGE_SOLVERS = {
    'BS3 1e-6 (offline default)': SolverConfig(),
    'RK4 node (max_step 1e-3)': SolverConfig(method='rk4', max_step=NodeConfig().max_step),
}


def package_run(params: MotorParams, solver: SolverConfig) -> np.ndarray:
    """Run the package's simulator over the benchmark run; rows (t, omega, p_a)."""
    result = simulate(params, BENCH_COMMAND, BENCH_DURATION, solver)
    return np.column_stack([result['t'], result['omega'], result['p_a']])[1:]


def run_errors(run: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Return the relative mean-speed error over the second half and max |p_a error| (Pa)."""
    half = run[:, 0] >= BENCH_DURATION / 2
    mean_ref = reference[half, 1].mean()
    return (float(abs(run[half, 1].mean() - mean_ref) / abs(mean_ref)),
            float(np.max(np.abs(run[:, 2] - reference[:, 2]))))
