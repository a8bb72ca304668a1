"""Stick/slip friction of the rotor, replacing the paper's (3.19).

(3.19) taken literally sets S = 1 at zero speed, so a rotor at rest would be pushed
backwards by M_c. The physical reading implemented here: while omega = 0 the rotor
stays stuck as long as the applied torque (drive plus load) is within the stiction
level, |M + M_load| <= M_c; once it slides, friction is
coulomb_ratio * M_c * sign(omega) + M_f * omega, the sliding branch of (3.18)/(3.19).
"""

from __future__ import annotations

import math

from airmotor_sim.physics.jit import kernel
from airmotor_sim.physics.params import MotorParams

#: Layout of the friction constants tuple.
FR_STICTION, FR_COULOMB, FR_VISCOUS = range(3)

Constants = tuple[float, ...]


@kernel
def holds(c: Constants, applied_torque: float) -> bool:
    """Return True if a resting rotor stays stuck: |drive + load torque| <= M_c."""
    return abs(applied_torque) <= c[FR_STICTION]      # (3.19) at rest, read physically


@kernel
def sliding_torque(c: Constants, omega: float, direction: float) -> float:
    """Return the friction torque of a sliding rotor in N m, opposing the motion.

    ``direction`` (+1 or -1) is the direction of motion, held over an integration step:
    the Coulomb part must not flip sign inside a step as omega passes zero (the
    integrators stop at omega = 0 and let stiction decide), and at the instant of
    breakaway (omega = 0) it is the direction of the applied torque.
    """
    # M_c S + M_f omega of (3.18), with the sliding branch of (3.19).
    return math.copysign(c[FR_COULOMB], direction) + c[FR_VISCOUS] * omega


def friction_constants(params: MotorParams) -> Constants:
    """Return the constants tuple the kernel functions take (layout FR_*).

    Parameters
    ----------
    params : MotorParams
        ``stiction_torque`` (M_c, N m), ``coulomb_ratio`` (the paper's partial_c) and
        ``viscous_friction`` (M_f, N m s/rad).

    Returns
    -------
    tuple of float
        (M_c, coulomb_ratio * M_c, M_f).
    """
    return (params.stiction_torque, params.coulomb_ratio * params.stiction_torque,
            params.viscous_friction)
