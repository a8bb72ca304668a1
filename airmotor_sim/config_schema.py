"""Rules of configuration values: a specification per parameter, its error, YAML files.

Every configuration table of the package (the motor's physical parameters, the node's
run-time settings, the controller's gains and settings) is a tuple of :class:`ParamSpec`
and is built with :func:`from_mapping`, so that one rule set, one error type and one
"did you mean" hint serve them all. Imports only the standard library and PyYAML
(and, where the installed params files are looked up, ament_index_python).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Iterable, Mapping, TypeVar

import yaml

C = TypeVar('C', bound='ConfigTable')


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
    or 1: YAML and ROS both spell booleans out). A ``list`` parameter is a list of
    non-empty strings (a ROS string array), normalised to a tuple.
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

    def rule(self) -> str:
        """Return the rule of this parameter in words, for error messages."""
        if self.choices:
            return 'must be one of ' + ', '.join(repr(c) for c in self.choices)
        if self.kind is str:
            return 'must be a non-empty string'
        if self.kind is list:
            return 'must be a list of non-empty strings'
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
        if self.kind is str:
            if (not isinstance(value, str) or not value
                    or (self.choices and value not in self.choices)):
                raise ParameterError(self.name, value, self.rule())
            return value
        if self.kind is list:
            if (not isinstance(value, (list, tuple))
                    or not all(isinstance(item, str) and item.strip() for item in value)):
                raise ParameterError(self.name, value, self.rule())
            return tuple(value)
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


def shipped_config(name: str) -> Path:
    """Return an installed parameter file of the package (``share/airmotor_sim/config``).

    Raises
    ------
    LookupError
        If the package is not installed (or its install space not sourced).
    """
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('airmotor_sim')) / 'config' / name


def specs_table(*specs: ParamSpec) -> dict[str, ParamSpec]:
    """Return ``{name: spec}`` in declaration order, refusing a name given twice.

    Parameters
    ----------
    *specs : ParamSpec
        The specifications of one configuration table.

    Returns
    -------
    dict[str, ParamSpec]
        The table.
    """
    table: dict[str, ParamSpec] = {}
    for spec in specs:
        if spec.name in table:
            raise ValueError(f'parameter {spec.name!r} is specified twice')
        table[spec.name] = spec
    return table


def unknown_name_error(name: Any, value: Any, known: Iterable[str]) -> ParameterError:
    """Return the error for a name that is not a parameter, with the closest known name.

    Parameters
    ----------
    name, value : Any
        The name and the value that came with it.
    known : Iterable[str]
        The names that would have been accepted.

    Returns
    -------
    ParameterError
        ``parameter 'NAME' = VALUE: is not a known parameter (did you mean 'X'?)``.
    """
    close = difflib.get_close_matches(str(name), list(known), 1)
    hint = f" (did you mean '{close[0]}'?)" if close else ''
    return ParameterError(str(name), value, 'is not a known parameter' + hint)


class ConfigTable:
    """Behaviour shared by the package's configuration dataclasses.

    A subclass is a frozen dataclass whose fields are exactly the names of its class
    attribute ``SPECS`` (a :func:`specs_table`), each field's default the default of
    that parameter. It may override :meth:`check_relations` for rules between values.
    A table is valid by construction: building one checks every value against its spec
    and then the rules between values, so an invalid table never exists.
    :meth:`from_mapping` also refuses names that are not in ``SPECS``, with a "did you
    mean" hint.

    Raises
    ------
    ParameterError
        On construction, naming the first parameter that breaks a rule, its value and
        the rule.
    """

    SPECS: ClassVar[Mapping[str, ParamSpec]] = {}

    def __post_init__(self) -> None:
        # Values normalised to their types (ints to floats where needed); the dataclass
        # is frozen, so through object.__setattr__, as dataclasses itself does.
        for name, spec in self.SPECS.items():
            object.__setattr__(self, name, spec.check(getattr(self, name)))
        self.check_relations()

    def check_relations(self) -> None:
        """Raise :class:`ParameterError` if values break a rule between them (none here)."""

    def replace(self: C, **changes: Any) -> C:
        """Return a copy with some values changed (checked; unknown names refused)."""
        return type(self).from_mapping({**self.as_dict(), **changes})

    def as_dict(self) -> dict[str, Any]:
        """Return the values as a plain ``{name: value}`` dictionary."""
        return dataclasses.asdict(self)

    @classmethod
    def from_mapping(cls: type[C], mapping: Mapping[str, Any]) -> C:
        """Build a configuration from a mapping, defaults for missing names.

        Parameters
        ----------
        mapping : Mapping[str, Any]
            Names and values (for example a params file's section).

        Returns
        -------
        ConfigTable
            The configuration.

        Raises
        ------
        ParameterError
            For an unknown name (with the closest known one) or a value that breaks
            a rule.
        """
        for name, value in mapping.items():
            if name not in cls.SPECS:
                raise unknown_name_error(name, value, cls.SPECS)
        return cls(**mapping)
