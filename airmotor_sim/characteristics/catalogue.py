"""How catalogue vane motors change with the supply pressure: the published factors.

Manufacturers give a motor's figures at one rated pressure and a table of correction
factors for others. :data:`ATLAS_COPCO` is the public table of Atlas Copco's air motor
technical guide (docs/characteristics.md, [AC]); :func:`correction_factor` interpolates
it relative to any rated pressure in its range, and :func:`pressure_factors` gives the
same factors of a model measured at several pressures. The calibration
(:mod:`airmotor_sim.characteristics.calibrate`) fits a motor to them when its datasheet
gives one pressure only, and the tests compare the presets with them.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from airmotor_sim.characteristics.measure import Summary

#: The factors of the table, each a figure at another pressure over the figure at the
#: rated one: power and torque at maximum power, free speed, air at maximum power.
KINDS = ('power', 'speed', 'torque', 'air')
#: Summary attribute each factor is of.
SUMMARY_ATTRIBUTES = {'power': 'max_power', 'speed': 'free_speed',
                      'torque': 'torque_at_max_power', 'air': 'air_at_max_power'}
#: Rated pressure of the table, bar gauge.
ATLAS_COPCO_RATED = 6.3
#: Atlas Copco, *Air motors technical guide*, "Methods of modifying the motor
#: performance", section "Motor performance with other air pressure", table "Correction
#: factors" (inlet pressure in bar, gauge as its psi column shows: 7 bar = 101 psi):
#: bar gauge -> factors of :data:`KINDS` ("output", "speed", "torque", "air
#: consumption") relative to 6.3 bar.
ATLAS_COPCO: dict[float, tuple[float, float, float, float]] = {
    7.0: (1.13, 1.01, 1.09, 1.11),
    6.0: (0.94, 0.99, 0.95, 0.96),
    5.0: (0.71, 0.93, 0.79, 0.77),
    4.0: (0.51, 0.85, 0.63, 0.61),
    3.0: (0.33, 0.73, 0.48, 0.44),
}
#: Parker Hannifin, *Air Motors*, catalogue 0900P-E, technical information p. K5: "at
#: 4 bar supply pressure, the power is only 0,55 x power at 6 bar" (its diagram's one
#: value stated in the text): (bar gauge, rated bar gauge, power factor).
PARKER_POWER = (4.0, 6.0, 0.55)


def _table(kind: str) -> tuple[np.ndarray, np.ndarray]:
    column = KINDS.index(kind)
    pressures = sorted([*ATLAS_COPCO, ATLAS_COPCO_RATED])
    values = [1.0 if p == ATLAS_COPCO_RATED else ATLAS_COPCO[p][column] for p in pressures]
    return np.array(pressures), np.array(values)


def in_range(gauge: float) -> bool:
    """True if a gauge pressure in bar is inside the table (3 to 7 bar)."""
    return min(ATLAS_COPCO) <= gauge <= max(ATLAS_COPCO)


def correction_factor(kind: str, gauge: float, rated_gauge: float = ATLAS_COPCO_RATED
                      ) -> float:
    """Return the published factor of a figure at one pressure relative to another.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    gauge, rated_gauge : float
        Gauge pressures in bar, within 3 to 7.

    Returns
    -------
    float
        The table's factor at ``gauge`` over its factor at ``rated_gauge``, each
        interpolated linearly in the pressure.

    Raises
    ------
    ValueError
        For a pressure outside the table.
    """
    for value in (gauge, rated_gauge):
        if not in_range(value):
            raise ValueError(f'{value:g} bar gauge is outside the correction table '
                             f'({min(ATLAS_COPCO):g} to {max(ATLAS_COPCO):g} bar gauge)')
    pressures, values = _table(kind)
    return float(np.interp(gauge, pressures, values) / np.interp(rated_gauge, pressures,
                                                                  values))


def pressure_factors(rated: Summary, others: Sequence[Summary]) -> list[dict[str, float]]:
    """Return the factors of :data:`KINDS` of a model at other pressures over the rated.

    Parameters
    ----------
    rated : Summary
        The figures at the rated pressure.
    others : sequence of Summary
        The figures at other supply pressures.

    Returns
    -------
    list of dict
        Per other pressure, each kind's figure over the rated one's.
    """
    return [{kind: getattr(s, attribute) / getattr(rated, attribute)
             for kind, attribute in SUMMARY_ATTRIBUTES.items()} for s in others]
