"""A motor's datasheet file: its figures at the rated supply pressure, read into SI.

A datasheet file (YAML) gives a motor's figures at its rated supply pressure, each a
number with its unit::

    name: Example 8-vane motor          # optional
    supply_pressure: 6.3 bar gauge      # say gauge or absolute
    free_speed: 1650 rpm
    max_power: 420 W
    speed_at_max_power: 800 rpm         # and/or stall_torque: 9.5 N m
    air_consumption_at_max_power: 9 l/s # normal litres (ANR) or a mass flow (g/s)
    air_consumption_at_free_speed: 13 l/s   # optional
    vanes: 8                            # optional
    dimensions:                         # optional, known dimensions
      vane_length: 44.5 mm
    other_pressures:                    # optional: figures at other supply pressures
      - supply_pressure: 4 bar gauge
        free_speed: 1420 rpm
        max_power: 205 W

:func:`read_datasheet` checks every field and unit and names the first it cannot read
(:class:`DatasheetError`), so that :mod:`airmotor_sim.characteristics.calibrate` only ever
sees figures in SI.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from airmotor_sim.characteristics.units import RPM_PER_RAD_S, normal_density
from airmotor_sim.config_schema import load_yaml
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: Units of each kind of quantity, as factors to SI, by their spelling with spaces, dots,
#: asterisks, carets and middle dots removed, lower case. Volume flows are normal flows
#: (ANR: 20 C, 1.01325 bar) and become mass flows with the gas's normal density.
UNITS: dict[str, dict[str, float]] = {
    'pressure': {'pa': 1.0, 'kpa': 1e3, 'mpa': 1e6, 'bar': 1e5, 'psi': 6894.757293},
    'speed': {'rpm': 1.0 / RPM_PER_RAD_S, '1/min': 1.0 / RPM_PER_RAD_S, 'min-1':
              1.0 / RPM_PER_RAD_S, 'rad/s': 1.0},
    'power': {'w': 1.0, 'kw': 1e3, 'hp': 745.69987},
    'torque': {'nm': 1.0, 'lbfft': 1.3558179, 'lbfin': 0.11298483},
    'length': {'m': 1.0, 'mm': 1e-3, 'cm': 1e-2, 'in': 0.0254},
    'mass flow': {'kg/s': 1.0, 'g/s': 1e-3, 'kg/h': 1.0 / 3600.0},
    'normal flow': {'l/s': 1e-3, 'nl/s': 1e-3, 'l/min': 1e-3 / 60.0, 'nl/min': 1e-3 / 60.0,
                    'm3/min': 1.0 / 60.0, 'nm3/min': 1.0 / 60.0, 'm3/h': 1.0 / 3600.0,
                    'nm3/h': 1.0 / 3600.0, 'cfm': 4.719474e-4, 'scfm': 4.719474e-4},
}

#: Datasheet figures: name -> (kind of quantity, the Summary attribute it is compared with).
FIGURES: dict[str, tuple[str, str]] = {
    'free_speed': ('speed', 'free_speed'),
    'max_power': ('power', 'max_power'),
    'speed_at_max_power': ('speed', 'speed_at_max_power'),
    'stall_torque': ('torque', 'stall_torque'),
    'air_consumption_at_max_power': ('air', 'air_at_max_power'),
    'air_consumption_at_free_speed': ('air', 'air_at_free_speed'),
}
REQUIRED = ('supply_pressure', 'free_speed', 'max_power', 'air_consumption_at_max_power')
#: Dimensions a datasheet may fix (parameter names, lengths).
DIMENSIONS = ('body_radius', 'rotor_radius', 'eccentricity', 'vane_length')
FIELDS = ('name', 'supply_pressure', *FIGURES, 'vanes', 'dimensions', 'other_pressures')
#: Fields of an entry of ``other_pressures``.
PRESSURE_FIELDS = ('supply_pressure', *FIGURES)


class DatasheetError(ValueError):
    """A datasheet file or field that cannot be read; the message names it."""


@dataclass(frozen=True)
class Datasheet:
    """A motor's figures at its rated supply pressure, in SI units.

    Attributes
    ----------
    supply_pressure : float
        Rated absolute supply pressure in Pa.
    figures : dict[str, float]
        The given figures of :data:`FIGURES` (rad/s, W, N m, kg/s).
    given : dict[str, str]
        The figures and the pressure as written in the file, for messages.
    units : dict[str, tuple[str, float]]
        Per figure, its unit as written and the SI value of one such unit (for a normal
        volume flow, in kg/s), to show the model's figures in the datasheet's units.
    vanes : int or None
        Number of vanes, if given.
    dimensions : dict[str, float]
        Known dimensions in m.
    name : str
        The motor's name, if given.
    other_pressures : tuple of Datasheet
        The figures the sheet gives at other supply pressures (each with its own
        ``supply_pressure``, ``figures``, ``given`` and ``units``), in file order.
    """

    supply_pressure: float
    figures: dict[str, float]
    given: dict[str, str]
    units: dict[str, tuple[str, float]]
    vanes: int | None = None
    dimensions: dict[str, float] = field(default_factory=dict)
    name: str = ''
    other_pressures: tuple[Datasheet, ...] = ()


def _unit_key(unit: str) -> str:
    return re.sub(r'[\s.*^\u00b7]', '', unit).lower()


_EXAMPLES = {'pressure': '6.3 bar gauge', 'speed': '1650 rpm', 'power': '420 W',
             'torque': '9.5 N m', 'length': '44.5 mm', 'mass flow': '10 g/s',
             'normal flow': '9 l/s'}

_NUMBER = re.compile(r'^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$')


def parse_quantity(name: str, text: Any,
                   kinds: tuple[str, ...]) -> tuple[float, str, str, float]:
    """Return a datasheet quantity in SI and the kind of its unit.

    Parameters
    ----------
    name : str
        Field name, for messages.
    text : Any
        The value as read from YAML: ``'<number> <unit>'``.
    kinds : tuple of str
        Kinds of quantity (keys of :data:`UNITS`) the unit may be of.

    Returns
    -------
    value : float
        The value in SI units (> 0).
    kind : str
        The kind the unit belongs to.
    unit : str
        The unit as written.
    factor : float
        The SI value of one unit.

    Raises
    ------
    DatasheetError
        If there is no number, no unit or an unknown unit, or the value is not > 0.
    """
    examples = ', '.join(sorted({u for k in kinds for u in UNITS[k]})[:6])
    match = _NUMBER.match(text) if isinstance(text, str) else None
    if match is None or not match.group(2):
        raise DatasheetError(f"datasheet field '{name}' = {text!r}: must be a number and a "
                             f"unit, e.g. '{_EXAMPLES[kinds[0]]}'")
    value, unit = float(match.group(1)), match.group(2)
    for kind in kinds:
        factor = UNITS[kind].get(_unit_key(unit))
        if factor is not None:
            if not (math.isfinite(value) and value > 0.0):
                raise DatasheetError(f"datasheet field '{name}' = {text!r}: must be > 0")
            return value * factor, kind, unit, factor
    raise DatasheetError(f"datasheet field '{name}' = {text!r}: unknown unit {unit!r} "
                         f"(one of: {examples}, ...)")


def _supply_pressure(text: Any, exhaust_pressure: float, prefix: str = '') -> float:
    words = text.split() if isinstance(text, str) else []
    reference = words[-1].lower() if words else ''
    if reference not in ('gauge', 'absolute'):
        raise DatasheetError(f"datasheet field '{prefix}supply_pressure' = {text!r}: must "
                             f"say gauge or absolute, e.g. '6.3 bar gauge' or '7.3 bar "
                             f"absolute'")
    value = parse_quantity(f'{prefix}supply_pressure', ' '.join(words[:-1]),
                           ('pressure',))[0]
    return value + exhaust_pressure if reference == 'gauge' else value


def read_datasheet(path: str | Path, base: MotorParams) -> Datasheet:
    """Read and check a datasheet file.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    base : MotorParams
        The base parameters: its exhaust pressure is the ambient of gauge pressures, its
        gas constant gives the normal density of volume flows.

    Returns
    -------
    Datasheet
        The figures in SI units.

    Raises
    ------
    DatasheetError
        For a file that cannot be read, an unknown or missing field, a value without a
        valid unit or not > 0; one line naming the field.
    """
    path = Path(path)
    try:
        data = load_yaml(path.read_text())
    except OSError as exc:
        raise DatasheetError(f"datasheet '{path}': cannot be read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = f' at line {mark.line + 1}' if mark is not None else ''
        raise DatasheetError(f"datasheet '{path}': is not valid YAML{line}") from None
    if not isinstance(data, dict):
        raise DatasheetError(f"datasheet '{path}': must be a mapping of fields "
                             f"({', '.join(REQUIRED)}, ...)")
    for name in data:
        if name not in FIELDS:
            close = difflib.get_close_matches(str(name), FIELDS, 1)
            hint = f" (did you mean '{close[0]}'?)" if close else ''
            raise DatasheetError(f"datasheet field '{name}': is not a known field{hint}")
    for name in REQUIRED:
        if name not in data:
            raise DatasheetError(f"datasheet '{path}': the field '{name}' is missing")
    if 'speed_at_max_power' not in data and 'stall_torque' not in data:
        raise DatasheetError(f"datasheet '{path}': needs speed_at_max_power or stall_torque")
    supply, figures, given, units = _figures(data, base, '')
    others = _other_pressures(data.get('other_pressures'), base, supply)
    vanes = data.get('vanes')
    if vanes is not None:
        spec = PARAM_SPECS['vanes']
        if isinstance(vanes, bool) or not isinstance(vanes, int) or not (
                spec.low <= vanes <= spec.high):
            raise DatasheetError(f"datasheet field 'vanes' = {vanes!r}: {spec.rule()}")
    dimensions = data.get('dimensions') or {}
    if not isinstance(dimensions, dict):
        raise DatasheetError(f"datasheet field 'dimensions' = {dimensions!r}: must be a "
                             f"mapping of {', '.join(DIMENSIONS)} to lengths")
    known = {}
    for name, text in dimensions.items():
        if name not in DIMENSIONS:
            raise DatasheetError(f"datasheet field 'dimensions.{name}': is not a known "
                                 f"dimension (one of {', '.join(DIMENSIONS)})")
        known[name] = parse_quantity(f'dimensions.{name}', text, ('length',))[0]
    return Datasheet(supply, figures, given, units, vanes, known, str(data.get('name') or ''),
                     others)


def _figures(data: dict, base: MotorParams, prefix: str
             ) -> tuple[float, dict[str, float], dict[str, str], dict[str, tuple[str, float]]]:
    """Return the supply pressure and the figures of one pressure's fields (SI), the
    texts as given and the units; ``prefix`` names the entry in messages."""
    supply = _supply_pressure(data['supply_pressure'], base.exhaust_pressure, prefix)
    density = normal_density(base.gas_constant)
    figures, given, units = {}, {'supply_pressure': str(data['supply_pressure'])}, {}
    for name, (kind, _) in FIGURES.items():
        if name not in data:
            continue
        kinds = ('mass flow', 'normal flow') if kind == 'air' else (kind,)
        value, unit_kind, unit, factor = parse_quantity(prefix + name, data[name], kinds)
        if unit_kind == 'normal flow':
            value, factor = value * density, factor * density
        figures[name], given[name], units[name] = value, str(data[name]), (unit, factor)
    return supply, figures, given, units


def _other_pressures(entries: Any, base: MotorParams, rated: float
                     ) -> tuple[Datasheet, ...]:
    """Read the ``other_pressures`` list: each entry a supply pressure other than the
    rated and every other entry's, and at least one figure."""
    if entries is None:
        return ()
    if not isinstance(entries, list) or not entries:
        raise DatasheetError(f"datasheet field 'other_pressures' = {entries!r}: must be a "
                             f"list of mappings of supply_pressure and figures")
    out: list[Datasheet] = []
    for i, entry in enumerate(entries):
        prefix = f'other_pressures[{i}].'
        if not isinstance(entry, dict):
            raise DatasheetError(f"datasheet field '{prefix[:-1]}' = {entry!r}: must be a "
                                 f"mapping of supply_pressure and figures")
        for name in entry:
            if name not in PRESSURE_FIELDS:
                raise DatasheetError(f"datasheet field '{prefix}{name}': is not a figure "
                                     f"(one of {', '.join(PRESSURE_FIELDS)})")
        if 'supply_pressure' not in entry:
            raise DatasheetError(f"datasheet field '{prefix}supply_pressure' is missing")
        supply, figures, given, units = _figures(entry, base, prefix)
        if not figures:
            raise DatasheetError(f"datasheet field '{prefix[:-1]}': gives no figure (one "
                                 f"or more of {', '.join(FIGURES)})")
        if any(abs(supply - p) <= 1e-6 * p for p in [rated, *(o.supply_pressure
                                                              for o in out)]):
            raise DatasheetError(f"datasheet field '{prefix}supply_pressure' = "
                                 f"{entry['supply_pressure']!r}: a pressure given twice")
        out.append(Datasheet(supply, figures, given, units))
    return tuple(out)


def describe(sheet: Datasheet, name: str, value: float) -> str:
    """Return a figure's value (SI) in the unit the datasheet gives it in."""
    unit, factor = sheet.units[name]
    return f'{value / factor:.4g} {unit}'
