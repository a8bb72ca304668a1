"""Parameters of ``motor_node`` itself: loop rates, step size, watchdog, joint name.

They live next to the model parameters (:mod:`airmotor_sim.physics.params`) in the same params
file and follow the same rules (:class:`~airmotor_sim.physics.params.ParamSpec`), but they
describe the real-time loop, not the motor, so the offline simulator ignores them. The
two tables together are :class:`~airmotor_sim.driver.motor_parameters.MotorNodeParameters`.
No rclpy here: the node declares ROS parameters from these specs.

Rules:

- ``physics_rate`` in [10, 10000] Hz: the period on whose grid inputs and changes take
  effect (with batched ticks the loop ticks once per publication and integrates the
  periods since the last in one call: :mod:`airmotor_sim.driver.loop_clock`); below
  10 Hz a tick would exceed the catch-up bound of the loop
  (:data:`airmotor_sim.driver.loop_clock.MAX_CATCH_UP`), above 10 kHz Python cannot keep
  up with a tick per period.
- ``publish_rate`` in (0, ``physics_rate``]: a state is published on a tick of the
  loop, at most one per physics period.
- ``max_step`` in (0, 1e-3] s, default 1e-3 (a physics period at the default rate): it
  bounds the RK4 step; the step is shorter where RK4's stability limit or its error estimate asks
  (:class:`~airmotor_sim.physics.integrators.FixedStepIntegrator`), which keeps every
  motor of the parameter envelope within the accuracy targets at the default
  (``test/test_accuracy.py``). Above 1 ms RK4 loses accuracy over a vane passage at
  full speed. ``max_step`` 1e-4 s, the default of earlier releases, gives their results
  bit for bit where no step is cut.
- ``command_timeout`` in [0, 3600] s, 0 disables the watchdog (on the node's clock:
  simulated seconds with ``publish_clock``); the node warns at start-up when it is off.
- ``publish_clock`` (read-only): the node keeps its own simulated clock, publishes it
  on ``/clock`` at every tick and stamps everything with it; see ``docs/sim_time.md``.
- ``real_time_factor`` in [0, 1000], 0 = as fast as possible. Anything but 1 needs
  ``publish_clock``: without it the stamps are the node clock's, which the model would
  then run ahead of or behind.
- ``lockstep`` (read-only) needs ``publish_clock``: simulated time waits for the
  controller, so it cannot be the wall clock.
- ``lockstep_timeout`` in (0, 3600] s of wall time.
- ``batch_ticks`` (default true): the loop ticks once per publication where nothing
  needs the state of every period (:mod:`airmotor_sim.driver.loop_clock`, "Batched
  ticks"); false ticks every physics period, as releases before did: shorter ticks,
  ten times as many wake-ups.
- ``physics_priority`` (read-only) in [0, 99]: 0 leaves the physics thread on normal
  scheduling; 1 to 99 asks for SCHED_FIFO at that priority, as ros2_control's
  ``thread_priority`` does (it needs CAP_SYS_NICE or an rtprio limit; refused, the
  node says so once and runs on normal scheduling). Not with ``real_time_factor`` 0: a
  real-time thread that never sleeps would starve the other programs of its core.

Each stage of the driver reads its own sub-table of these settings (``of(config)`` of
:class:`~airmotor_sim.driver.command.CommandSettings`,
:class:`~airmotor_sim.driver.plant.PlantSettings`,
:class:`~airmotor_sim.driver.sensors.SensorSettings`,
:class:`~airmotor_sim.driver.loop_clock.ClockSettings`); the table stays one, as the
node's ROS parameters are one namespace.

Sensor models (:mod:`airmotor_sim.driver.sensors`), all read-only and off by default
(then every publication is exactly the ideal one):

- ``encoder_counts_per_rev`` in [0, 2^24], 0 = ideal: the published position is
  quantised to the encoder's counts, the velocity is the difference of two quantised
  positions over the time between them.
- ``velocity_noise_std`` in [0, 100] rad/s, ``pressure_noise_std`` in [0, 1e5] Pa:
  Gaussian noise from a generator seeded with ``noise_seed`` (an integer in
  [0, 2^31 - 1]).
- ``pressure_sensor_bandwidth`` in [0, 10000] Hz, 0 = ideal: a first-order lag.
- ``sensor_delay`` and ``command_delay`` in [0, :data:`MAX_DELAY`] s: the published
  state is ``sensor_delay`` old (and stamped with its own time); a valve command acts
  ``command_delay`` after it arrived. Beyond half a second a "delay" is a fault, not
  a sensor; the node keeps one state per physics tick of the delay.

Faults (:mod:`airmotor_sim.driver.faults`): ``fault_time_constant`` in (0, 60] s,
``fault_leak_conductance`` in (0, 1e-7] kg/(s Pa) (at 1e-7 a chamber at 5 bar leaks
about 40 g/s, ten times what the motor draws at full speed; the RK4 step stays stable).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Mapping

from airmotor_sim.config_schema import (
    ConfigTable,
    ParameterError,
    ParamSpec,
    read_params_file,
    specs_table,
)

#: Upper bound of the timeouts in s (every floating-point parameter has a finite range).
MAX_TIMEOUT = 3600.0
#: Longest ``sensor_delay`` and ``command_delay`` in s.
MAX_DELAY = 0.5

#: Specification of every parameter of motor_node that is not a model parameter.
NODE_SPECS: dict[str, ParamSpec] = specs_table(
    ParamSpec('physics_rate', float, 'Hz',
              'rate of the physics periods: inputs act from the period they arrive in, and '
              'the loop integrates the time elapsed on the node clock', low=10.0,
              high=10000.0),
    ParamSpec('publish_rate', float, 'Hz',
              'rate of joint_states and chamber pressures (at most physics_rate)',
              low=0.0, high=10000.0, low_open=True),
    ParamSpec('max_step', float, 's', 'largest RK4 integration step',
              low=0.0, high=1e-3, low_open=True),
    ParamSpec('command_timeout', float, 's',
              'both valves close when no valve command came for this long (0 disables)',
              low=0.0, high=MAX_TIMEOUT),
    ParamSpec('joint_name', str, '', 'name of the rotor joint in joint_states',
              read_only=True),
    ParamSpec('publish_clock', bool, '',
              'run on a simulated clock: publish it on /clock at every physics tick and stamp '
              'every message with it', read_only=True),
    ParamSpec('real_time_factor', float, '1',
              'simulated seconds per wall-clock second (0: as fast as possible); other than 1 '
              'only with publish_clock', low=0.0, high=1000.0),
    ParamSpec('lockstep', bool, '',
              'advance one publish period only after a command on both valve topics answered '
              'the last joint_states (needs publish_clock)', read_only=True),
    ParamSpec('lockstep_timeout', float, 's',
              'wall time to wait for the answer in lockstep before carrying on with the last '
              'command', low=0.0, high=MAX_TIMEOUT, low_open=True),
    ParamSpec('physics_priority', int, '',
              'SCHED_FIFO priority of the physics thread, 1-99 (0: normal scheduling)',
              low=0, high=99, read_only=True),
    ParamSpec('batch_ticks', bool, '',
              'tick once per publication, integrating the physics periods since the last '
              'in one call (false: a tick per physics period)'),
    ParamSpec('encoder_counts_per_rev', int, '',
              'encoder counts per revolution of the published position, velocity from the '
              'quantised positions (0: ideal)', low=0, high=2**24, read_only=True),
    ParamSpec('velocity_noise_std', float, 'rad/s',
              'standard deviation of the Gaussian noise on the published velocity',
              low=0.0, high=100.0, read_only=True),
    ParamSpec('pressure_noise_std', float, 'Pa',
              'standard deviation of the Gaussian noise on the published pressures (their '
              'variance)', low=0.0, high=1e5, read_only=True),
    ParamSpec('pressure_sensor_bandwidth', float, 'Hz',
              'first-order lag of the pressure sensors (0: ideal)', low=0.0, high=10000.0,
              read_only=True),
    ParamSpec('sensor_delay', float, 's',
              'age of every published measurement, stamped with the time it describes',
              low=0.0, high=MAX_DELAY, read_only=True),
    ParamSpec('command_delay', float, 's', 'dead time before a valve command acts',
              low=0.0, high=MAX_DELAY, read_only=True),
    ParamSpec('noise_seed', int, '', 'seed of the sensor noise generator',
              low=0, high=2**31 - 1, read_only=True),
    ParamSpec('fault_time_constant', float, 's',
              'time constant of the supply pressure falling to the exhaust pressure '
              '(supply_loss fault)', low=0.0, high=60.0, low_open=True),
    ParamSpec('fault_leak_conductance', float, 'kg/(s Pa)',
              'conductance of the leak of chamber A to the exhaust (leak fault)',
              low=0.0, high=1e-7, low_open=True),
)

#: Period of /diagnostics in s (fixed, as diagnostic_updater does).
DIAGNOSTICS_PERIOD = 1.0


@dataclass(frozen=True)
class NodeConfig(ConfigTable):
    """Settings of the real-time loop and the clock of ``motor_node``.

    Valid by construction (:class:`~airmotor_sim.config_schema.ConfigTable`).
    See :data:`NODE_SPECS` for units and rules.
    """

    SPECS: ClassVar[Mapping[str, ParamSpec]] = NODE_SPECS

    physics_rate: float = 1000.0
    publish_rate: float = 100.0
    max_step: float = 1e-3
    command_timeout: float = 0.5
    joint_name: str = 'rotor_joint'
    publish_clock: bool = False
    real_time_factor: float = 1.0
    lockstep: bool = False
    lockstep_timeout: float = 1.0
    physics_priority: int = 0
    batch_ticks: bool = True
    encoder_counts_per_rev: int = 0
    velocity_noise_std: float = 0.0
    pressure_noise_std: float = 0.0
    pressure_sensor_bandwidth: float = 0.0
    sensor_delay: float = 0.0
    command_delay: float = 0.0
    noise_seed: int = 0
    fault_time_constant: float = 0.5
    fault_leak_conductance: float = 2e-9

    @property
    def sensors_on(self) -> bool:
        """True if a sensor model changes the measurements (then ground truth is published)."""
        return (self.encoder_counts_per_rev > 0 or self.velocity_noise_std > 0.0
                or self.pressure_noise_std > 0.0 or self.pressure_sensor_bandwidth > 0.0
                or self.sensor_delay > 0.0)

    @property
    def physics_period(self) -> float:
        """Nominal interval between physics ticks in s."""
        return 1.0 / self.physics_rate

    @property
    def physics_period_ns(self) -> int:
        """Nominal interval between physics ticks in integer ns (the clocks' unit)."""
        return round(self.physics_period * 1_000_000_000)

    @property
    def real_time_factor_text(self) -> str:
        """``real_time_factor`` as the node reports it (0 spelt out)."""
        return f'{self.real_time_factor:g}' if self.real_time_factor else '0 (as fast as possible)'

    @property
    def publish_period(self) -> float:
        """Nominal interval between publications in s."""
        return 1.0 / self.publish_rate

    @property
    def publish_period_ns(self) -> int:
        """Nominal interval between publications in integer ns."""
        return round(self.publish_period * 1_000_000_000)

    def check_relations(self) -> None:
        """Check the rules between the rates and the clock settings.

        Raises
        ------
        ParameterError
            Naming the parameter, its value and the rule.
        """
        if self.publish_rate > self.physics_rate:
            raise ParameterError('publish_rate', self.publish_rate,
                                 f'must be <= physics_rate ({self.physics_rate:g} Hz)')
        if self.real_time_factor != 1.0 and not self.publish_clock:
            raise ParameterError('real_time_factor', self.real_time_factor,
                                 'must be 1 unless publish_clock is true (the stamps follow the '
                                 'node clock)')
        if self.physics_priority > 0 and self.real_time_factor == 0.0:
            raise ParameterError('real_time_factor', self.real_time_factor,
                                 f'must be > 0 with physics_priority = '
                                 f'{self.physics_priority} (a SCHED_FIFO thread running '
                                 'as fast as possible would starve its core)')
        if self.lockstep and not self.publish_clock:
            raise ParameterError('lockstep', self.lockstep,
                                 'needs publish_clock true (lockstep runs on simulated time)')


def node_parameters(*params_files: str | Path) -> dict[str, Any]:
    """Return motor_node's own parameters found in params files.

    Parameters
    ----------
    *params_files : str or Path
        ROS 2 params files; a later file's value of a parameter overrides an earlier
        one's. The motor's (and any other node's) parameters are left out.

    Returns
    -------
    dict
        Parameter name to value, for :meth:`NodeConfig.from_mapping`.

    Raises
    ------
    ParameterError
        If a file cannot be read or is not a params file.
    """
    values: dict[str, Any] = {}
    for path in params_files:
        values.update((k, v) for k, v in read_params_file(path).items() if k in NODE_SPECS)
    return values
