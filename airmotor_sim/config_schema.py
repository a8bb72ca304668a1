"""Rules of configuration values: a specification per parameter, its error, YAML files.

Every configuration table of the package (the motor's physical parameters, the node's
run-time settings, the controller's gains and settings) is a tuple of :class:`ParamSpec`
and is built with :func:`from_mapping`, so that one rule set, one error type and one
"did you mean" hint serve them all. Imports only the standard library and PyYAML
(and, where the installed params files are looked up, ament_index_python).

YAML is read as ROS reads a params file (:func:`load_yaml`), not as PyYAML's YAML 1.1
rules would: ``1e-9`` is a double for motor_node, so it is one here too.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import sys
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, ClassVar, Iterable, Mapping, Sequence, TypeVar

import yaml
from yaml.composer import Composer, ComposerError
from yaml.constructor import BaseConstructor, ConstructorError
from yaml.events import AliasEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import BaseResolver
from yaml.scanner import Scanner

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


#: The spellings rcl reads as booleans (rcl_yaml_param_parser, parse.c, get_value).
_TRUE = frozenset({'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'})
_FALSE = frozenset({'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'})
#: YAML's own spellings of infinity and NaN, which rcl checks before calling strtod.
_YAML_SPECIALS = {
    **{s: math.nan for s in ('.nan', '.NaN', '.NAN')},
    **{sign + s: (-math.inf if sign == '-' else math.inf)
       for sign in ('', '+', '-') for s in ('.inf', '.Inf', '.INF')}}
#: What strtoll(text, &end, 0) reads to the end of the text (C locale; no 0b prefix:
#: the rcl of the Jazzy wheels calls the pre-C23 strtoll of glibc).
_C_INTEGER = re.compile(r'[ \t\n\v\f\r]*(?P<sign>[+-]?)'
                        r'(?:0[xX](?P<hex>[0-9a-fA-F]+)|(?P<oct>0[0-7]*)|(?P<dec>[1-9][0-9]*))')
#: What strtod(text, &end) reads to the end of the text (C locale).
_C_DOUBLE = re.compile(
    r'[ \t\n\v\f\r]*(?P<sign>[+-]?)(?:'
    r'(?P<dec>(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)'
    r'|0[xX](?P<hex>(?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+))(?:[pP](?P<exp>[+-]?[0-9]+))?'
    r'|(?P<inf>inf(?:inity)?)|(?P<nan>nan(?:\([0-9A-Za-z_]*\))?))', re.IGNORECASE)
_INT64 = 2 ** 63


def _c_integer(text: str) -> int | None:
    """Return the integer strtoll(text, &end, 0) reads, or None if it stops before the
    end of the text or reports ERANGE (outside int64)."""
    match = _C_INTEGER.fullmatch(text)
    if match is None:
        return None
    if match['hex'] is not None:
        value = int(match['hex'], 16)
    elif match['oct'] is not None:
        value = int(match['oct'], 8)
    else:
        value = int(match['dec'])
    value = -value if match['sign'] == '-' else value
    return value if -_INT64 <= value < _INT64 else None


def _c_double(text: str) -> float | None:
    """Return the double strtod(text, &end) reads, or None if it stops before the end of
    the text or reports ERANGE (glibc: an overflow, or a result below the smallest
    normal double that is not exact)."""
    match = _C_DOUBLE.fullmatch(text)
    if match is None:
        return None
    negative = match['sign'] == '-'
    if match['inf'] is not None or match['nan'] is not None:
        value = math.inf if match['inf'] is not None else math.nan
        return -value if negative else value
    if match['dec'] is not None:
        exact = Fraction(match['dec'])
        value = float(match['dec'])
    else:
        digits, _, fraction = match['hex'].partition('.')
        exponent = int(match['exp'] or 0)
        exact = Fraction(int(digits + fraction or '0', 16)) * Fraction(2) ** (
            exponent - 4 * len(fraction))
        try:
            value = float.fromhex(f"{match['hex']}p{exponent}")
        except OverflowError:
            return None
    if math.isinf(value) or (abs(value) < sys.float_info.min and Fraction(value) != exact):
        return None
    return -value if negative else value


def ros_scalar(text: str) -> bool | int | float | str:
    """Type a plain (unquoted, untagged) YAML scalar as ROS types a params file's value.

    As rcl_yaml_param_parser's ``get_value`` (ros2/rcl, Jazzy,
    ``rcl_yaml_param_parser/src/parse.c``) does, in its order: a boolean spelling
    (``true``, ``yes``, ``on``, ``y`` in three cases, and their opposites); an integer
    that ``strtoll(text, &end, 0)`` reads whole (``-3``, hex ``0x10``, octal ``010``
    = 8) within int64; a double that ``strtod`` reads whole without ERANGE (``1e-9``,
    ``.5``, ``2e+3``, ``08``, ``0x1p-3``, ``nan``, ``inf``, ``infinity``) or one of
    YAML's ``.nan``/``.inf``/``-.inf``; else the text as a string (``1e400``, which
    overflows, ``1_000``, ``null``, ``2026-01-01``). PyYAML's YAML 1.1 rules differ:
    they read ``1e-9`` as a string and ``y`` as one.

    Parameters
    ----------
    text : str
        The scalar's text.

    Returns
    -------
    bool, int, float or str
        The value motor_node would get for it.
    """
    if text in _TRUE or text in _FALSE:
        return text in _TRUE
    integer = _c_integer(text)
    if integer is not None:
        return integer
    double = _YAML_SPECIALS[text] if text in _YAML_SPECIALS else _c_double(text)
    return text if double is None else double


#: The tag PyYAML gives a plain scalar without a tag of its own here (never in a file).
_PLAIN_TAG = 'tag:airmotor_sim,2026:plain'


class _RosYamlLoader(Reader, Scanner, Parser, Composer, BaseConstructor, BaseResolver):
    """PyYAML's parser with rcl's reading of scalars: no YAML 1.1 implicit types.

    A quoted scalar or one tagged ``!!str`` is a string; any other scalar is typed by
    its text (:func:`ros_scalar`, an empty one is None), whatever other tag it has, as
    rcl ignores those; mapping keys are names (strings); aliases are refused, as rcl
    refuses them.
    """

    def __init__(self, stream: str) -> None:
        Reader.__init__(self, stream)
        Scanner.__init__(self)
        Parser.__init__(self)
        Composer.__init__(self)
        BaseConstructor.__init__(self)
        BaseResolver.__init__(self)

    def resolve(self, kind: type, value: Any, implicit: Any) -> str:
        """Mark a plain untagged scalar for :func:`ros_scalar`; the rest as PyYAML."""
        if kind is ScalarNode and implicit[0]:
            return _PLAIN_TAG
        return super().resolve(kind, value, implicit)

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        """Refuse an alias (``*name``), as rcl does ("Will not support aliasing")."""
        if self.check_event(AliasEvent):
            raise ComposerError(None, None, 'found an alias: ROS params files cannot use '
                                'them', self.peek_event().start_mark)
        return super().compose_node(parent, index)

    def construct_node(self, node: Node) -> Any:
        """Build a value: a scalar as rcl types it, a list, a dict with string keys."""
        if isinstance(node, ScalarNode):
            if node.tag == BaseResolver.DEFAULT_SCALAR_TAG or node.style in ('"', "'"):
                return node.value
            return ros_scalar(node.value) if node.value else None
        if isinstance(node, SequenceNode):
            return [self.construct_node(item) for item in node.value]
        assert isinstance(node, MappingNode)
        mapping = {}
        for key, value in node.value:
            if not isinstance(key, ScalarNode):
                raise ConstructorError(None, None, 'found a key that is not a name',
                                       key.start_mark)
            mapping[key.value] = self.construct_node(value)
        return mapping


_RosYamlLoader.add_constructor(None, _RosYamlLoader.construct_node)


def load_yaml(text: str) -> Any:
    """Parse YAML text as ROS reads a params file: scalars typed as rcl types them.

    ``1e-9`` is a double, ``'1e-9'`` a string, ``y`` true, ``010`` the integer 8,
    ``1e400`` a string (strtod overflows); see :func:`ros_scalar`. The file is the
    project's one YAML reader of parameters: ``--set``, params files, datasheets.

    Parameters
    ----------
    text : str
        The YAML document.

    Returns
    -------
    Any
        Mappings as dicts with string keys, sequences as lists, scalars typed; None
        for an empty document.

    Raises
    ------
    yaml.YAMLError
        For text that is not YAML, or uses an alias.
    """
    return yaml.load(text, Loader=_RosYamlLoader)


def parse_value(text: str) -> Any:
    """Parse a command-line value as ROS reads ``-p NAME:=VALUE`` (``1e-9`` is a double).

    Parameters
    ----------
    text : str
        The text after ``NAME=``.

    Returns
    -------
    Any
        The parsed value (:func:`load_yaml`); the text itself if it is not YAML.
    """
    try:
        return load_yaml(text)
    except yaml.YAMLError:
        return text


def read_params_file(path: str | Path, node_name: str = 'air_motor') -> dict[str, Any]:
    """Read the parameters of one node from a YAML file.

    Two layouts are accepted: a ROS 2 params file (sections such as ``/**:`` or
    ``<node_name>:`` holding ``ros__parameters:``, as ``--ros-args --params-file``
    reads it) and a flat ``{name: value}`` mapping. The values are typed as ROS types
    them (:func:`load_yaml`); of several sections for the node, a later one overrides
    an earlier one, as in rclpy (:func:`merge_params_files`).

    Parameters
    ----------
    path : str or Path
        The YAML file.
    node_name : str
        The node whose sections are read in a ROS 2 params file.

    Returns
    -------
    dict[str, Any]
        The node's parameters by name.

    Raises
    ------
    ParameterError
        As :func:`merge_params_files`, for this file.
    """
    return merge_params_files([path], node_name)


def merge_params_files(paths: Sequence[str | Path], node_name: str = 'air_motor'
                       ) -> dict[str, Any]:
    """Read the parameters of one node from several YAML files, as ROS merges them.

    As ``--ros-args --params-file A --params-file B``: rcl gathers the files into one
    table of sections, a section of B overriding the same section of A parameter by
    parameter, and rclpy applies the sections that match the node in the order they
    first appeared, each overriding the ones before
    (``_populate_node_parameters_from_rcl_params`` in ros2/rclpy, Jazzy,
    ``rclpy/src/rclpy/node.cpp``: ``/*`` matches one namespace level, ``/**`` any). So
    a later file overrides an earlier one for every parameter both give in the same
    section. A flat mapping counts as a section of its own file.

    Parameters
    ----------
    paths : sequence of str or Path
        The files, in the order given.
    node_name : str
        The node (in the root namespace) whose sections are read.

    Returns
    -------
    dict[str, Any]
        Parameter names and values.

    Raises
    ------
    ParameterError
        If a file is missing, is not valid YAML or has neither layout; the message
        names the file and what is wrong.
    """
    sections: dict[Any, dict[str, Any]] = {}
    for index, path in enumerate(paths):
        for key, values in _node_sections(Path(path), node_name):
            sections.setdefault(key if key is not None else index, {}).update(values)
    merged: dict[str, Any] = {}
    for values in sections.values():
        merged.update(values)
    return merged


def _matches_node(key: str, node_name: str) -> bool:
    r"""Whether a params-file section ``key`` applies to the node ``/node_name`` (rclpy's
    rule: a leading ``/`` added, ``/*`` read as the regular expression ``(/\w+)``)."""
    pattern = ('' if key.startswith('/') else '/') + key.replace('/*', r'(/\w+)')
    try:
        return re.fullmatch(pattern, '/' + node_name) is not None
    except re.error:
        return False


def _node_sections(path: Path, node_name: str) -> list[tuple[str | None, dict[str, Any]]]:
    """Return the sections of one file that apply to the node, in file order, as
    ``(key, parameters)``; a flat mapping is one section with the key None."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError('params_file', str(path), f'cannot be read: {exc.strerror}') from None
    try:
        data = load_yaml(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        line = f' at line {where.line + 1}' if where is not None else ''
        problem = getattr(exc, 'problem', None) or 'malformed'
        raise ParameterError('params_file', str(path),
                             f'is not valid YAML{line}: {problem}') from None
    if data is None:
        return []
    if not isinstance(data, dict):
        raise ParameterError('params_file', str(path), 'must hold a mapping of parameters')
    keys = [key for key in data if _matches_node(key, node_name)]
    if not keys:
        if any(isinstance(v, dict) and 'ros__parameters' in v for v in data.values()):
            return []
        return [(None, dict(data))]
    sections = []
    for key in keys:
        section = data[key]
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
            raise ParameterError('params_file', str(path),
                                 f"section '{key}' must hold a 'ros__parameters' mapping")
        sections.append((key, section['ros__parameters']))
    return sections


def shipped_config(name: str) -> Path:
    """Return an installed parameter file of the package (``share/airmotor_sim/config``).

    Raises
    ------
    LookupError
        If the package is not installed (or its install space not sourced).
    """
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('airmotor_sim')) / 'config' / name


def yaml_scalar(value: Any) -> str:
    """Return a scalar as YAML that both PyYAML and the ROS 2 params parser read back
    (for the params files the package writes)."""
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
