"""Units of catalogues: normal volumes at the ANR reference atmosphere, rpm, gauge bar.

Datasheets give air consumption as normal volume flows and speeds in rpm; the model
works in kg/s and rad/s. The conversions live here so that measuring, reading a
datasheet and reporting use one definition of each.
"""

from __future__ import annotations

import math

from airmotor_sim.physics.flow import ISO_REFERENCE_TEMPERATURE
from airmotor_sim.physics.params import MotorParams

#: Pressure of the ANR reference atmosphere of normal volumes (1.01325 bar); its
#: temperature is ISO 8778's 20 C (:data:`NORMAL_TEMPERATURE`).
NORMAL_PRESSURE = 101325.0
#: Temperature of the ANR reference atmosphere, 293.15 K.
NORMAL_TEMPERATURE = ISO_REFERENCE_TEMPERATURE

#: Revolutions per minute in one rad/s.
RPM_PER_RAD_S = 30.0 / math.pi


def normal_density(gas_constant: float) -> float:
    """Return the density of the gas at the ANR reference atmosphere in kg/m^3.

    Parameters
    ----------
    gas_constant : float
        Specific gas constant R in J/(kg K).

    Returns
    -------
    float
        NORMAL_PRESSURE / (R NORMAL_TEMPERATURE): 1.2043 kg/m^3 for air (R = 287).
    """
    return NORMAL_PRESSURE / (gas_constant * NORMAL_TEMPERATURE)


def normal_litres_per_minute(mass_flow: float, gas_constant: float) -> float:
    """Return a mass flow in kg/s as normal litres per minute (ANR, 20 C, 1.01325 bar)."""
    return mass_flow / normal_density(gas_constant) * 60e3


def gauge_bar(params: MotorParams) -> float:
    """Return the supply pressure in bar above the exhaust (ambient) pressure."""
    return (params.supply_pressure - params.exhaust_pressure) / 1e5
