"""ROS plumbing shared by the nodes: parameters from specs, start-up checks, main loop.

- :func:`parameter_descriptor` turns a :class:`~airmotor_sim.physics.params.ParamSpec` into a
  ROS parameter descriptor (description with unit, rule, range);
- :func:`declare_from_spec` declares a parameter so that a bad value from the command
  line or a params file gives the spec's message, naming parameter, value and rule;
- :func:`accept_exponent_doubles` lets ``ros2 param load`` and ``ros2 param set`` give a
  double in exponent notation (``1e-07``), which they send as a string;
- :func:`run_node` is the body of a node's ``main()``: it checks the params files
  before rcl does (rcl's parse errors say less), spins, and turns SIGINT / SIGTERM into
  exit code 0 and a bad parameter into one error line and exit code 2, logged under the
  node's own logger name (:func:`remapped_name`), so that two nodes failing in one launch
  can be told apart;
- :func:`stop_on_signals` makes SIGINT and SIGTERM only ask a spin loop to stop (the
  nodes' ``main()`` and ``record``);
- :func:`time_message`: a builtin_interfaces/Time from nanoseconds;
- :func:`message_class` and :func:`resolve_topic`: a message type's Python class and a
  topic's fully qualified name, for the nodes that take topics by name (``record``,
  ``live_view``).

The nodes share these instead of importing each other (only motor_lifecycle_node
imports motor_node, whose subclass it is).
"""

from __future__ import annotations

import difflib
import gc
import importlib
import math
import re
import signal
import sys
from contextlib import contextmanager
from typing import Any, Callable, Collection, Iterator, Mapping, Sequence

import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from airmotor_sim.config_schema import ParameterError, ParamSpec, read_params_file
from airmotor_sim.interfaces import fully_qualified_name

_ROS_TYPES = {bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER,
              float: Parameter.Type.DOUBLE, str: Parameter.Type.STRING,
              list: Parameter.Type.STRING_ARRAY}
_INT64 = 2 ** 63 - 1
#: Longest time in s the executor waits before the main thread looks at signals.
SIGNAL_POLL_PERIOD = 0.1


def time_message(nanoseconds: int) -> TimeMsg:
    """Return the builtin_interfaces/Time of a time in ns (a stamp, a /clock reading)."""
    return TimeMsg(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def parameter_descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the ROS parameter descriptor of a parameter spec.

    Parameters
    ----------
    spec : ParamSpec
        Name, type, unit, bounds and read-only flag.

    Returns
    -------
    ParameterDescriptor
        Description with the unit, the rule as ``additional_constraints``, and an
        integer or floating-point range when the spec has a bound (a missing bound is
        open-ended; a strict bound is enforced by the on-set validation, since ROS
        ranges include their ends).
    """
    unit = f' [{spec.unit}]' if spec.unit else ''
    descriptor = ParameterDescriptor(
        name=spec.name, type=_ROS_TYPES[spec.kind].value, description=spec.description + unit,
        additional_constraints=spec.rule(), read_only=spec.read_only)
    if spec.low is None and spec.high is None:
        return descriptor
    if spec.kind is int:
        descriptor.integer_range = [IntegerRange(
            from_value=int(spec.low) if spec.low is not None else -_INT64,
            to_value=int(spec.high) if spec.high is not None else _INT64, step=1)]
    elif spec.kind is float:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=spec.low if spec.low is not None else -math.inf,
            to_value=spec.high if spec.high is not None else math.inf, step=0.0)]
    return descriptor


def declare_from_spec(node: Node, spec: ParamSpec, default: Any) -> Any:
    """Declare one parameter; an override from the command line or a file wins.

    A value the descriptor rejects is read back without type or range and checked by
    the spec, so the error names the rule; an integer for a double is accepted.

    Parameters
    ----------
    node : Node
        The node.
    spec : ParamSpec
        The parameter's spec.
    default : Any
        Its default value.

    Returns
    -------
    Any
        The value the parameter has.

    Raises
    ------
    ParameterError
        If the given value breaks the spec's rule.
    """
    try:
        return node.declare_parameter(spec.name, default, parameter_descriptor(spec)).value
    except (InvalidParameterTypeException, InvalidParameterValueException):
        pass
    given = node.declare_parameter(spec.name, None, ParameterDescriptor(dynamic_typing=True)).value
    node.undeclare_parameter(spec.name)
    checked = spec.check(given)
    return node.declare_parameter(spec.name, checked, parameter_descriptor(spec),
                                  ignore_override=True).value


#: A number in exponent notation without a decimal point or with it (``1e-07``, ``5.0E+6``).
_EXPONENT_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*|\.\d+)[eE][-+]?\d+')


def accept_exponent_doubles(node: Node, specs: Mapping[str, ParamSpec]) -> None:
    """Take a string in exponent notation for a double parameter as that double.

    ``ros2 param load`` and ``ros2 param set`` guess a value's type with PyYAML, which
    follows YAML 1.1 and reads ``1e-07`` as a string (ros2/rclpy#1672, ros2/ros2cli#834):
    the dump of ``kd: 1.0e-07`` would not load back, and ``ros2 param set ... kd 1e-07``
    would be refused for its type. A pre-set callback (run before the type check)
    turns such a string into the double it spells, for the double parameters of
    ``specs`` only; any other string is left to be refused as usual.

    Parameters
    ----------
    node : Node
        The node whose parameters are set.
    specs : Mapping[str, ParamSpec]
        Its parameters' specs.
    """
    def convert(parameters: list[Parameter]) -> list[Parameter]:
        return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                if (p.type_ == Parameter.Type.STRING and p.name in specs
                    and specs[p.name].kind is float and _EXPONENT_NUMBER.fullmatch(p.value))
                else p for p in parameters]
    node.add_pre_set_parameters_callback(convert)


def _ros_argument_values(argv: Sequence[str], flags: Collection[str]) -> list[str]:
    """Return the value after each of ``flags`` in the ROS arguments of ``argv``, in order."""
    values, in_ros_args = [], False
    tokens = iter(argv)
    for token in tokens:
        if token == '--ros-args':
            in_ros_args = True
        elif token == '--':
            in_ros_args = False
        elif in_ros_args and token in flags:
            values.append(next(tokens, ''))
    return values


def message_class(msgtype: str, known_types: Collection[str]) -> type:
    """Import the Python class of the message type ``pkg/msg/Name``.

    Parameters
    ----------
    msgtype : str
        The type.
    known_types : collection of str
        The types the caller can handle (its rosbags type store's, for CDR).

    Raises
    ------
    ValueError
        If ``msgtype`` is not one of ``known_types`` or has no Python class.
    """
    if msgtype not in known_types:
        raise ValueError(f'type {msgtype} is not in the ROS 2 Jazzy type store')
    package, _, name = msgtype.rpartition('/')
    try:
        return getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError):
        raise ValueError(f'no Python message class for {msgtype!r}') from None


def resolve_topic(node: Node, name: str) -> str:
    """Return the fully qualified name of topic ``name`` for ``node`` (namespace, remapping).

    Raises
    ------
    ValueError
        For an invalid topic name, with rcl's reason.
    """
    try:
        return node.resolve_topic_name(name)
    except _rclpy.RCLError as exc:
        reason = str(exc).split(', at ')[0].removeprefix('failed to resolve name: ')
        raise ValueError(f'invalid topic name {name!r}: {reason}') from None


def params_files(argv: Sequence[str]) -> list[str]:
    """Return the files given with ``--params-file`` in the ROS arguments of ``argv``."""
    return _ros_argument_values(argv, ('--params-file',))


def remapped_name(argv: Sequence[str], node_name: str) -> str:
    """Return the fully qualified name a node will get from the remap rules of ``argv``.

    Reads ``-r``/``--remap`` rules ``__ns:=NS`` and ``__node:=NAME`` (or ``__name``),
    global or for this node (``NODE:__ns:=NS``), the first matching rule winning as in
    rcl; the node does not exist yet when a start-up error is logged.

    Parameters
    ----------
    argv : sequence of str
        The command line, with ROS arguments after ``--ros-args``.
    node_name : str
        The node's own name (the one node-specific rules address).

    Returns
    -------
    str
        For example ``/left/air_motor`` for ``--ros-args -r __ns:=/left``.
    """
    found: dict[str, str] = {}
    for rule in _ros_argument_values(argv, ('-r', '--remap')):
        source, separator, replacement = rule.partition(':=')
        node, _, key = source.rpartition(':')
        if separator and node in ('', node_name) and key in ('__ns', '__node', '__name'):
            found.setdefault('__ns' if key == '__ns' else '__node', replacement)
    return fully_qualified_name(found.get('__ns', '/'), found.get('__node', node_name))


def logger_name(node_fqn: str) -> str:
    """Return the logger name ROS 2 gives the node ``node_fqn`` (``left.air_motor``)."""
    return node_fqn.lstrip('/').replace('/', '.')


def misspelt_parameters(path: str, node_name: str, known: Collection[str]) -> list[str]:
    """Return a warning for each name in a params file that looks like a typo of ours.

    A ``/**`` section may hold other nodes' parameters, so unknown names are not errors;
    only names close to one of ``known`` are reported.

    Parameters
    ----------
    path : str
        The params file.
    node_name : str
        The node whose sections are read.
    known : collection of str
        The node's parameter names.

    Returns
    -------
    list of str
        One message per suspicious name.

    Raises
    ------
    ParameterError
        If the file cannot be read or is not a params file.
    """
    warnings = []
    for name in read_params_file(path, node_name):
        if name in known:
            continue
        close = difflib.get_close_matches(str(name), list(known), 1, cutoff=0.8)
        if close:
            warnings.append(f"{path}: unknown parameter '{name}' ignored "
                            f"(did you mean '{close[0]}'?)")
    return warnings


@contextmanager
def stop_on_signals() -> Iterator[list[int]]:
    """For the ``with`` block, let SIGINT and SIGTERM only record a stop request.

    The signal numbers are appended to the yielded list, which the spin loop checks;
    the previous handlers come back at the end of the block. rclpy's own handlers shut
    the context down from another thread, and an executor caught between its check of
    the context and building its wait set then raises RCLError (or a callback fails to
    publish) instead of stopping cleanly; a KeyboardInterrupt raised inside a callback
    that the EventsExecutor called from C++ comes out of ``spin_once`` as a pybind11
    RuntimeError. A Python handler runs only when the main thread leaves the executor's
    wait: bound the wait (:data:`SIGNAL_POLL_PERIOD`).

    Yields
    ------
    list of int
        The signals received so far.
    """
    requests: list[int] = []

    def request_stop(signum: int, _frame: object) -> None:
        requests.append(signum)
    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield requests
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def run_node(factory: Callable[[], Node], node_name: str, known: Collection[str],
             args: Sequence[str] | None = None,
             executor_factory: Callable[[], Executor] = SingleThreadedExecutor) -> int:
    """Start, spin and stop a node: the body of its ``main()``.

    SIGINT and SIGTERM only set a stop request (:func:`stop_on_signals`), which the
    spin loop checks after every ``spin_once``; rclpy's own handlers are not installed.
    The wait is bounded by :data:`SIGNAL_POLL_PERIOD`: a node on simulated time whose
    ``/clock`` has stopped has no timer that would wake it.

    Parameters
    ----------
    factory : callable
        Builds the node (after ``rclpy.init``); raises ParameterError for a bad
        parameter, after destroying what it built.
    node_name : str
        Name of the node (for its sections of the params files and the log).
    known : collection of str
        Names of its parameters (to point out misspelt ones in a params file).
    args : sequence of str, optional
        Command line (default ``sys.argv``), with ROS arguments after ``--ros-args``.
    executor_factory : callable, optional
        Builds the executor that spins the node (after ``rclpy.init``).

    Returns
    -------
    int
        0 after a clean stop (SIGINT or SIGTERM), 2 for an invalid parameter or params
        file (one error line).
    """
    argv = list(sys.argv if args is None else args)
    with stop_on_signals() as stop_requests:
        return _spin_node(factory, node_name, known, argv, executor_factory, stop_requests)


def _spin_node(factory: Callable[[], Node], node_name: str, known: Collection[str],
               argv: list[str], executor_factory: Callable[[], Executor],
               stop_requests: list[int]) -> int:
    logger = rclpy.logging.get_logger(logger_name(remapped_name(argv, node_name)))
    node = None
    try:
        for path in params_files(argv):
            for warning in misspelt_parameters(path, node_name, known):
                logger.warning(warning)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        node = factory()
        executor = executor_factory()
        executor.add_node(node)
        # What start-up built (rclpy, numpy, scipy, numba: some 130 000 objects) lives as
        # long as the node; frozen, a full collection no longer scans it (50-200 ms here,
        # a stall of motor_node's physics thread, which waits for the GIL).
        gc.freeze()
        while not stop_requests:
            executor.spin_once(timeout_sec=SIGNAL_POLL_PERIOD)
    except ParameterError as exc:
        logger.error(str(exc))
        return 2
    except _rclpy.RCLError as exc:           # rclpy.init rejected the arguments
        logger.error(str(exc).splitlines()[0])
        return 2
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
