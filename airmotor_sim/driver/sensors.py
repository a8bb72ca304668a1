"""What a real driver measures: the sensor models, without ROS.

:class:`SensorChain` turns the true state of each publication into the measurement a
real driver would publish, in this order (each model off by default, and with every
model off the measurement IS the true sample, bit for bit):

1. pressure sensor lag (``pressure_sensor_bandwidth`` f > 0): a first-order lag
   dy/dt = 2 pi f (P - y) of each chamber pressure, advanced at every physics tick with
   its exact discretisation y += (1 - exp(-2 pi f dt)) (P - y), P held over the tick;
2. delay (``sensor_delay`` d > 0): the published state is the one of the newest
   physics tick at least d old, stamped with that tick's time (as a driver stamps its
   samples with their acquisition time); the chain keeps one state per tick of d;
3. encoder (``encoder_counts_per_rev`` n > 0): the position is the count
   floor(phi n / 2 pi) times 2 pi / n, and the velocity the difference of the last two
   published quantised positions over the time between their stamps (the M method of
   a driver without a tachometer: a resolution of 2 pi / (n T) rad/s at a publish
   period T; 0 at the first publication and after a reset);
4. noise (``velocity_noise_std``, ``pressure_noise_std``): Gaussian, from numpy's
   PCG64 generator seeded with ``noise_seed``; per publication one draw for the
   velocity, then one for each pressure, of the models that are on. The same seed and
   the same sequence of states give the same measurements.

The effort (drive torque) and the temperatures go through the delay only. The chain is
the first half of the measurement stage (:mod:`airmotor_sim.driver.measurement`); the
valve commands' dead time is the command stage's
(:class:`~airmotor_sim.driver.command.CommandDeadTime`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from airmotor_sim.driver.node_config import NodeConfig

_NS = 1_000_000_000


@dataclass(frozen=True)
class Sample:
    """The published outputs of one state.

    Attributes
    ----------
    stamp_ns : int
        Node-clock time of the state in ns.
    position : float
        Rotor angle phi in rad, unwrapped.
    velocity : float
        Rotor speed omega in rad/s.
    effort : float
        Drive torque (P_a - P_b) dV_a/dphi in N m (friction and load not included).
    pressure_a, pressure_b : float
        Absolute chamber pressures in Pa.
    temperature_a, temperature_b : float
        Chamber gas temperatures in K (published with ``thermal_model: energy``).
    """

    stamp_ns: int
    position: float
    velocity: float
    effort: float
    pressure_a: float
    pressure_b: float
    temperature_a: float
    temperature_b: float


@dataclass(frozen=True)
class SensorSettings:
    """What the sensor models read of the node's settings (``NODE_SPECS``, all read-only).

    Attributes
    ----------
    encoder_counts_per_rev : int
        Encoder counts per revolution (0: ideal).
    velocity_noise_std, pressure_noise_std : float
        Standard deviations of the noise, rad/s and Pa.
    pressure_sensor_bandwidth : float
        Bandwidth of the pressure sensors' lag, Hz (0: ideal).
    sensor_delay : float
        Age of the published state, s.
    noise_seed : int
        Seed of the noise generator.
    on : bool
        True if a model changes the measurements (then ground truth is published).
    """

    encoder_counts_per_rev: int
    velocity_noise_std: float
    pressure_noise_std: float
    pressure_sensor_bandwidth: float
    sensor_delay: float
    noise_seed: int
    on: bool

    @classmethod
    def of(cls, config: NodeConfig) -> SensorSettings:
        """Return the sensor settings of the node settings."""
        return cls(config.encoder_counts_per_rev, config.velocity_noise_std,
                   config.pressure_noise_std, config.pressure_sensor_bandwidth,
                   config.sensor_delay, config.noise_seed, config.sensors_on)


def quantised_angle(phi: float, counts_per_rev: int) -> float:
    """Return the angle an encoder of ``counts_per_rev`` counts reads at ``phi`` (rad)."""
    step = 2.0 * math.pi / counts_per_rev
    return math.floor(phi / step) * step


class SensorChain:
    """The sensor models of one motor: true samples in, measurements out.

    Parameters
    ----------
    settings : SensorSettings
        The models' settings (read-only: one chain per node).
    """

    def __init__(self, settings: SensorSettings) -> None:
        self.settings = settings
        self._lag_rate = 2.0 * math.pi * settings.pressure_sensor_bandwidth
        self._delay_ns = round(settings.sensor_delay * _NS)
        #: The models 1-2 need every physics tick's state, not only the published ones.
        self.observes_ticks = self._lag_rate > 0.0 or self._delay_ns > 0
        self._rng = np.random.Generator(np.random.PCG64(settings.noise_seed))
        self._history: deque[Sample] = deque()
        self._lagged: tuple[float, float] | None = None
        self._last_tick_ns: int | None = None
        self._last_count: tuple[int, float] | None = None

    def restart(self) -> None:
        """Forget the past states (after a reset, or a jump of the clock)."""
        self._history.clear()
        self._lagged = None
        self._last_tick_ns = None
        self._last_count = None

    def observe(self, truth: Sample) -> None:
        """Take the true state of a physics tick (only when :attr:`observes_ticks`).

        Parameters
        ----------
        truth : Sample
            The state at the tick, stamped with the tick's time.
        """
        if self._lag_rate > 0.0:
            if self._lagged is None:
                self._lagged = (truth.pressure_a, truth.pressure_b)
            else:
                gain = -math.expm1(-self._lag_rate * (truth.stamp_ns - self._last_tick_ns) / _NS)
                lag_a, lag_b = self._lagged
                self._lagged = (lag_a + gain * (truth.pressure_a - lag_a),
                                lag_b + gain * (truth.pressure_b - lag_b))
            self._last_tick_ns = truth.stamp_ns
            truth = replace(truth, pressure_a=self._lagged[0], pressure_b=self._lagged[1])
        history = self._history
        history.append(truth)
        # Keep the newest state at least the delay old (with no delay: the last one).
        horizon = truth.stamp_ns - self._delay_ns
        while len(history) > 1 and history[1].stamp_ns <= horizon:
            history.popleft()

    def measure(self, truth: Sample) -> Sample | None:
        """Return the measurement published at the time of ``truth`` (the state now).

        Parameters
        ----------
        truth : Sample
            The true state now (already given to :meth:`observe` when
            :attr:`observes_ticks`).

        Returns
        -------
        Sample or None
            What the driver publishes; ``truth`` itself when every model is off. None
            during the first ``sensor_delay`` after a start or :meth:`restart`: there is
            no state that old yet.
        """
        settings = self.settings
        sample = truth
        if self.observes_ticks:
            sample = self._history[0]
            if truth.stamp_ns - sample.stamp_ns < self._delay_ns:
                return None
        counts = settings.encoder_counts_per_rev
        if counts > 0:
            position = quantised_angle(sample.position, counts)
            previous, self._last_count = self._last_count, (sample.stamp_ns, position)
            elapsed = 0 if previous is None else sample.stamp_ns - previous[0]
            velocity = (position - previous[1]) * _NS / elapsed if elapsed > 0 else 0.0
            sample = replace(sample, position=position, velocity=velocity)
        if settings.velocity_noise_std > 0.0:
            sample = replace(sample, velocity=sample.velocity
                             + settings.velocity_noise_std * self._rng.standard_normal())
        if settings.pressure_noise_std > 0.0:
            noise_a, noise_b = settings.pressure_noise_std * self._rng.standard_normal(2)
            sample = replace(sample, pressure_a=sample.pressure_a + float(noise_a),
                             pressure_b=sample.pressure_b + float(noise_b))
        return sample

    @property
    def pressure_variance(self) -> float:
        """Variance of the published pressures in Pa^2 (the FluidPressure field)."""
        return self.settings.pressure_noise_std ** 2
