"""Stick/slip friction of the rotor, replacing the paper's (3.19).

(3.19) taken literally sets S = 1 at zero speed, so a rotor at rest would be pushed
backwards by M_c. The physical reading implemented here: while omega = 0 the rotor
stays stuck as long as the applied torque (drive plus load) is within the stiction
level, |M + M_load| <= M_c; once it slides, friction is
coulomb_ratio * M_c * sign(omega) + M_f * omega, the sliding branch of (3.18)/(3.19).

Two speed-dependent losses beyond the paper, both off by default:

- Stribeck effect (``stribeck_velocity`` omega_s > 0): the dry friction falls from the
  stiction level M_c at zero speed to the Coulomb level M_C = coulomb_ratio * M_c as
  the speed grows, in the exponential (Gaussian) form of Armstrong-Helouvry, Dupont and
  Canudas de Wit (Automatica 30(7), 1994, eq. 2):
  M_dry = M_C + (M_c - M_C) exp(-(omega / omega_s)^2). At breakaway it equals M_c, so
  it joins the stiction rule continuously.
- Vane friction (``vane_friction`` c_v): the vanes' centrifugal force on the stator
  grows with omega^2, and with it the sliding friction at the vane tips:
  M_vane = c_v omega^2, opposing the motion.
"""

from __future__ import annotations

import math

from airmotor_sim.physics.jit import kernel
from airmotor_sim.physics.params import MotorParams

#: Layout of the friction constants tuple.
FR_STICTION, FR_COULOMB, FR_VISCOUS, FR_STRIBECK_VELOCITY, FR_VANE = range(5)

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
    dry = c[FR_COULOMB]
    if c[FR_STRIBECK_VELOCITY] > 0.0:
        ratio = omega / c[FR_STRIBECK_VELOCITY]
        dry += (c[FR_STICTION] - dry) * math.exp(-ratio * ratio)       # Stribeck
    # M_c S + M_f omega of (3.18), with the sliding branch of (3.19), and vane friction.
    return (math.copysign(dry, direction) + c[FR_VISCOUS] * omega
            + direction * c[FR_VANE] * omega * omega)


def friction_constants(params: MotorParams) -> Constants:
    """Return the constants tuple the kernel functions take (layout FR_*).

    Parameters
    ----------
    params : MotorParams
        ``stiction_torque`` (M_c, N m), ``coulomb_ratio`` (the paper's partial_c),
        ``viscous_friction`` (M_f, N m s/rad), ``stribeck_velocity`` (rad/s, 0: none)
        and ``vane_friction`` (c_v, N m s^2).

    Returns
    -------
    tuple of float
        (M_c, coulomb_ratio * M_c, M_f, omega_s, c_v).
    """
    return (params.stiction_torque, params.coulomb_ratio * params.stiction_torque,
            params.viscous_friction, params.stribeck_velocity, params.vane_friction)
