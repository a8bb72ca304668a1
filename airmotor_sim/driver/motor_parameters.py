"""motor_node's parameter set: the motor's table and the loop's, one namespace.

motor_node declares two tables as one ROS namespace: the model parameters
(:data:`~airmotor_sim.physics.params.PARAM_SPECS`, :class:`MotorParams`, which the
offline tools read too) and its own settings of the real-time loop
(:data:`~airmotor_sim.driver.node_config.NODE_SPECS`, :class:`NodeConfig`). Whatever
reads or writes that namespace as a whole (the node and the managed node, the command
line's params files, the runtime's change log, the launch configuration, calibration's
params files) goes through :class:`MotorNodeParameters`, so that the union of the names,
their defaults, the "did you mean" hint over all of them and the rule between the two
tables are written once.

The rule between the tables is :func:`check_integrable`: whether RK4 at the node's
``physics_rate`` can integrate this motor in real time. A :class:`MotorNodeParameters`
is valid by construction, as its two tables are: building one runs the rule.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping

from airmotor_sim.config_schema import ParameterError, ParamSpec, specs_table, unknown_name_error
from airmotor_sim.driver.node_config import NODE_SPECS, NodeConfig
from airmotor_sim.physics.integrators import RK4_STABLE_STEP
from airmotor_sim.physics.cells import motor_model
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: Parameters of motor_node that ROS itself declares, beside the package's.
ROS_PARAMETERS = ('use_sim_time',)

#: The most RK4 steps per simulated second the node takes on: at about a microsecond a
#: step (docs/performance.md) the physics then costs a fifth of a core. A motor whose
#: fastest rate needs more cannot keep real time.
MAX_STEPS_PER_SECOND = 2e5
#: Wall time of one RK4 step of a tick in s, at its peak: a tick of 343 steps took up to
#: 0.93 ms here (2 cores, loaded). Ticks whose steps take longer than the tick are late.
RK4_STEP_TIME = 2.7e-6


def check_integrable(params: MotorParams, config: NodeConfig) -> str | None:
    """Refuse a motor the node cannot integrate stably in real time; warn of one it only
    can most of the time.

    RK4 is stable for steps up to ``RK4_STABLE_STEP / rate``
    (:meth:`~airmotor_sim.physics.model.AirMotorModel.fast_rates`, the worst case of the
    estimate the node's RK4 limits its step with; the cell model's are its lumped model's). The viscous rate, the gas spring, the valve spools', the
    leakage's and the wall heat exchange's rates last as long as the motor runs: if one
    needs more than :data:`MAX_STEPS_PER_SECOND`, the physics cannot keep up with the
    clock. The valve-flow rate peaks only while a chamber settles at its port pressure
    with the valve wide open, at its smallest volume (with 6 vanes that volume is a
    thirteenth of 8 vanes' in config/motor.yaml): ticks are late then only where a
    tick's steps take longer than the tick (:data:`RK4_STEP_TIME` a step), which is what
    is warned of.

    Parameters
    ----------
    params : MotorParams
        The motor.
    config : NodeConfig
        The loop settings (``physics_rate``, for the steps per tick).

    Returns
    -------
    str or None
        A warning for the valve-flow case, else None.

    Raises
    ------
    ParameterError
        Naming the parameter that sets the fastest lasting rate (``inertia``,
        ``valve_bandwidth``, ``internal_leakage``, ``external_leakage`` or
        ``heat_transfer``), with the rate, the step it needs and
        the steps per tick at ``physics_rate``.
    """
    rates = motor_model(params).fast_rates()
    # The lasting rates, with the parameter that sets each.
    lasting = {'viscous': ('viscous_friction / inertia', 'inertia'),
               'gas_spring': ('the gas-spring frequency', 'inertia'),
               'valve_spools': ('the valve spools\' rate', 'valve_bandwidth'),
               'leakage': ('the leakage\'s rate', 'internal_leakage'
                           if 2.0 * params.internal_leakage >= params.external_leakage
                           else 'external_leakage'),
               'wall_heat': ('the wall heat exchange\'s rate', 'heat_transfer')}
    fastest = max(lasting, key=rates.__getitem__)
    rate = rates[fastest]
    if rate / RK4_STABLE_STEP > MAX_STEPS_PER_SECOND:
        what, name = lasting[fastest]
        verdict = 'too small' if name == 'inertia' else 'too large'
        raise ParameterError(
            name, getattr(params, name),
            f'{verdict} for the node: {what} is {rate:.3g} 1/s, which needs RK4 steps of '
            f'{RK4_STABLE_STEP / rate:.2g} s or shorter, '
            f'{rate / RK4_STABLE_STEP * config.physics_period:.0f} per tick at '
            f'physics_rate {config.physics_rate:g} Hz (more than {MAX_STEPS_PER_SECOND:g} '
            f'per second cannot keep real time)')
    flow = rates['valve_flow']
    steps = flow / RK4_STABLE_STEP * config.physics_period
    if steps * RK4_STEP_TIME > config.physics_period:
        return (f'while a chamber of this motor settles at its port pressure with the valve '
                f'wide open, RK4 needs steps of {RK4_STABLE_STEP / flow:.2g} s (valve flow '
                f'rate {flow:.3g} 1/s), {steps:.0f} per tick at physics_rate '
                f'{config.physics_rate:g} Hz, about {steps * RK4_STEP_TIME * 1e3:.1f} ms of '
                f'wall time for a {config.physics_period * 1e3:g} ms tick: ticks are late then')
    return None


@dataclass(frozen=True)
class MotorNodeParameters:
    """Every parameter of motor_node: the motor's and the loop's, checked together.

    Parameters
    ----------
    params : MotorParams
        The model parameters.
    config : NodeConfig
        The loop settings.

    Attributes
    ----------
    warning : str or None
        What :func:`check_integrable` says of this motor at this ``physics_rate`` (None:
        nothing).

    Raises
    ------
    ParameterError
        If the node cannot integrate the motor in real time (:func:`check_integrable`).
    """

    #: Specification of every parameter, the model's first; a name in both tables
    #: would make the import fail (:func:`~airmotor_sim.config_schema.specs_table`).
    SPECS: ClassVar[Mapping[str, ParamSpec]] = specs_table(*PARAM_SPECS.values(),
                                                           *NODE_SPECS.values())
    #: Default value of every parameter (every parameter has one), from the tables'
    #: fields: building the model's table calls kernels, which the node must not do
    #: before it watches for their compilation.
    DEFAULTS: ClassVar[Mapping[str, Any]] = {
        f.name: f.default for table in (MotorParams, NodeConfig)
        for f in dataclasses.fields(table)}

    params: MotorParams
    config: NodeConfig
    warning: str | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'warning', check_integrable(self.params, self.config))

    @classmethod
    def check_names(cls, mapping: Mapping[str, Any]) -> None:
        """Refuse a name that is neither a parameter of motor_node nor ROS's own.

        Raises
        ------
        ParameterError
            ``parameter 'NAME' = VALUE: is not a known parameter (did you mean 'X'?)``.
        """
        for name, value in mapping.items():
            if name not in cls.SPECS and name not in ROS_PARAMETERS:
                raise unknown_name_error(name, value, [*cls.SPECS, *ROS_PARAMETERS])

    @classmethod
    def model_from_mapping(cls, mapping: Mapping[str, Any]) -> MotorParams:
        """Return the model parameters of a mapping of motor_node's parameters, for the
        offline tools: the loop's values (and ROS's) are passed over unchecked.

        Raises
        ------
        ParameterError
            For an unknown name (:meth:`check_names`) or a model value that breaks a rule.
        """
        cls.check_names(mapping)
        return MotorParams(**{k: v for k, v in mapping.items() if k in PARAM_SPECS})

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any]) -> MotorNodeParameters:
        """Build both tables from one mapping, defaults for missing names.

        Parameters
        ----------
        mapping : Mapping[str, Any]
            Names and values of the node's namespace (ROS's own names are passed over).

        Returns
        -------
        MotorNodeParameters
            The parameters, the rule between the tables checked.

        Raises
        ------
        ParameterError
            For an unknown name (the hint looks at both tables), a value that breaks a
            rule (the model's are checked first) or a motor the node cannot integrate.
        """
        params = cls.model_from_mapping(mapping)
        return cls(params, NodeConfig(**{k: v for k, v in mapping.items() if k in NODE_SPECS}))

    def as_dict(self) -> dict[str, Any]:
        """Return every value as a plain ``{name: value}`` dictionary, the model's first."""
        return {**self.params.as_dict(), **self.config.as_dict()}

    def replace(self, **changes: Any) -> MotorNodeParameters:
        """Return a copy with some values changed, checked as :meth:`from_mapping` does."""
        return self.from_mapping({**self.as_dict(), **changes})

    def changes_from(self, old: MotorNodeParameters) -> list[str]:
        """Return ``name = value unit`` for each value that differs from ``old``'s, in
        declaration order (the runtime's change log)."""
        before = old.as_dict()
        return [_spec_text(name, value) for name, value in self.as_dict().items()
                if value != before[name]]

    def summary(self) -> str:
        """Return the node's start-up line: the options, pressures, rates and clock."""
        p, c = self.params, self.config
        options = ', '.join(f'{name} = {getattr(p, name)!r}' for name, spec in PARAM_SPECS.items()
                            if spec.kind is not float)
        if not c.publish_clock:
            clock = 'node clock'
        else:
            clock = (f'simulated clock on /clock, real_time_factor {c.real_time_factor_text}'
                     + (f', lockstep (timeout {c.lockstep_timeout:g} s)' if c.lockstep else ''))
        return (f'air motor ready: {options}, supply {p.supply_pressure:g} Pa, exhaust '
                f'{p.exhaust_pressure:g} Pa; physics {c.physics_rate:g} Hz, publish '
                f'{c.publish_rate:g} Hz, max_step {c.max_step:g} s, command_timeout '
                f'{c.command_timeout:g} s, joint {c.joint_name!r}; {clock}')


def _spec_text(name: str, value: Any) -> str:
    """Return ``name = value unit`` for a parameter of motor_node (no unit for ratios)."""
    unit = MotorNodeParameters.SPECS[name].unit
    return f'{name} = {value!r}' + (f' {unit}' if unit and unit != '1' else '')
