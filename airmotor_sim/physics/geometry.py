"""Chamber volumes of an N-vane motor, paper equations (3.1)-(3.11).

With K = B^2 - r^2 and the primitive

    F(theta) = 1/2 L K theta + 1/4 L e^2 sin(2 theta) + L B e sin(theta),

equation (3.5) is V_a = F(psi) - F(-pi) + V_n and (3.6) is V_b = pi L K - V_a, where
psi = phi - j 2pi/N is the sector-local angle. (3.7) is F'(psi). V_n (3.3) is half the
volume of the isolated cells, V_m = F(2pi/N) - F(0) being one cell ("roundoff" is the
integer part), and is zero when 2pi/N > pi/2 - alpha, as the paper says below (3.2).

Drive direction. With chamber A driving (valve A on supply), the sector boundaries are
phi = -alpha + j 2pi/N and psi is in [-alpha, -alpha + 2pi/N). With chamber B driving,
the paper's (3.9)/(3.10) keep the forward boundaries, which makes the motor 22-38 %
weaker backwards although it is symmetric about the line of centres. This module uses
the mirror image instead: boundaries at phi = alpha + j 2pi/N, psi in
(alpha - 2pi/N, alpha], V_b = F(-psi) - F(-pi) + V_n and V_a = pi L K - V_b, so that a
reverse run is the forward run reflected (phi -> -phi, A <-> B).

The sector index j is carried in the model state rather than recomputed from phi, so
that the volumes stay smooth up to the instant the integrator applies a vane passage.
"""

from __future__ import annotations

import math
from typing import Protocol

from airmotor_sim.physics.jit import kernel


class HasGeometry(Protocol):
    """What the chamber volumes depend on; :class:`~airmotor_sim.physics.params.MotorParams`
    has these fields (the geometry is below the parameter table, which validates
    parameters with it)."""

    vanes: int
    body_radius: float
    eccentricity: float
    rotor_radius: float
    vane_length: float
    sealing_angle: float


#: The parameters the chamber volumes depend on, the fields of :class:`HasGeometry`.
GEOMETRY_FIELDS = tuple(HasGeometry.__annotations__)


#: Layout of the geometry constants tuple used by the kernel functions.
(G_SECTOR_ANGLE, G_ALPHA, G_HALF_LK, G_QUARTER_LE2, G_LBE, G_D0, G_D2, G_D1,
 G_TOTAL_VOLUME, G_OFFSET) = range(10)

Constants = tuple[float, ...]


@kernel
def primitive(g: Constants, theta: float) -> float:
    """Return F(theta) = 1/2 L K theta + 1/4 L e^2 sin 2theta + L B e sin theta, in m^3."""
    return (g[G_HALF_LK] * theta + g[G_QUARTER_LE2] * math.sin(2.0 * theta)
            + g[G_LBE] * math.sin(theta))


@kernel
def sector_of(g: Constants, phi: float, a_drives: bool) -> int:
    """Return the sector index j containing phi (see :meth:`ChamberGeometry.sector_of`)."""
    if a_drives:
        return int(math.floor((phi + g[G_ALPHA]) / g[G_SECTOR_ANGLE]))
    return int(math.ceil((phi - g[G_ALPHA]) / g[G_SECTOR_ANGLE]))


@kernel
def sector_bounds(g: Constants, sector: int, a_drives: bool) -> tuple[float, float]:
    """Return the global angles (lower, upper) of the vane passages bounding a sector."""
    width = g[G_SECTOR_ANGLE]
    start = -g[G_ALPHA] if a_drives else g[G_ALPHA] - width
    low = start + sector * width
    return low, low + width


@kernel
def volumes(g: Constants, phi: float, sector: int,
            a_drives: bool) -> tuple[float, float, float]:
    """Return V_a, V_b (m^3) and dV_a/dphi (m^3/rad), (3.5)-(3.8) and their mirror image."""
    psi = phi - sector * g[G_SECTOR_ANGLE]             # the sector-local angle of (3.5)
    if not a_drives:
        psi = -psi                                      # mirror image of (3.9), see above
    # The driving chamber: V_a of (3.5) (A drives) or V_b of (3.10) (B drives, mirrored).
    driving = (g[G_HALF_LK] * psi + g[G_QUARTER_LE2] * math.sin(2.0 * psi)
               + g[G_LBE] * math.sin(psi) + g[G_OFFSET])
    slope = g[G_D0] + g[G_D2] * math.cos(2.0 * psi) + g[G_D1] * math.cos(psi)   # (3.7)
    if a_drives:
        return driving, g[G_TOTAL_VOLUME] - driving, slope      # (3.6); dV_b = -dV_a (3.8)
    return g[G_TOTAL_VOLUME] - driving, driving, slope          # (3.9); dV_b = -dV_a (3.11)


@kernel
def minimum_volume(g: Constants, samples: int) -> float:
    """Return min(V_a, V_b) over ``samples + 1`` angles across sector 0 (A driving)."""
    low = sector_bounds(g, 0, True)[0]
    smallest = math.inf
    for i in range(samples + 1):
        v_a, v_b, _ = volumes(g, low + g[G_SECTOR_ANGLE] * i / samples, 0, True)
        smallest = min(smallest, v_a, v_b)
    return smallest


class ChamberGeometry:
    """Volumes V_a, V_b and dV_a/dphi of the two chambers for one parameter set.

    Parameters
    ----------
    params : HasGeometry
        Geometry is taken from ``vanes``, ``body_radius``, ``eccentricity``,
        ``rotor_radius``, ``vane_length`` and ``sealing_angle`` (a MotorParams, or any
        object with these attributes).
    """

    #: Vane passages exist: the volumes jump at the sector boundaries.
    has_sectors = True

    def __init__(self, params: HasGeometry) -> None:
        self.vanes = params.vanes
        self.sector_angle = 2.0 * math.pi / params.vanes
        self.alpha = params.sealing_angle
        length, radius_b, ecc = params.vane_length, params.body_radius, params.eccentricity
        k_area = radius_b**2 - params.rotor_radius**2
        #: Total volume pi L K of both chambers; V_a + V_b equals it at every angle:
        #: V_a(0) of (3.1) plus V_b(0) of (3.2).
        self.total_volume = math.pi * length * k_area
        # Coefficients of F (3.5) and of dF/dtheta = d0 + d2 cos 2theta + d1 cos theta (3.7).
        shape = (self.sector_angle, self.alpha, 0.5 * length * k_area, 0.25 * length * ecc**2,
                 length * radius_b * ecc, 0.5 * length * k_area, 0.5 * length * ecc**2,
                 length * radius_b * ecc, self.total_volume, 0.0)
        #: Volume V_m of one cell between two vanes at the balance position (3.3).
        self.cell_volume = primitive(shape, self.sector_angle) - primitive(shape, 0.0)
        self.isolated_cells = math.floor((math.pi - 2.0 * self.alpha) / self.sector_angle)
        if self.sector_angle > math.pi / 2 - self.alpha:
            self.isolated_volume = 0.0      # the clause below (3.2)
        else:
            self.isolated_volume = 0.5 * self.cell_volume * self.isolated_cells   # (3.3)
        #: The constants tuple the kernel functions take.
        self.constants: Constants = shape[:G_OFFSET] + (
            self.isolated_volume - primitive(shape, -math.pi),)

    def primitive(self, theta: float) -> float:
        """Return F(theta), the swept volume primitive behind (3.5).

        Parameters
        ----------
        theta : float
            Angle in rad.

        Returns
        -------
        float
            F(theta) in m^3.
        """
        return primitive(self.constants, theta)

    def sector_of(self, phi: float, a_drives: bool) -> int:
        """Return the sector index j that contains the angle phi.

        Parameters
        ----------
        phi : float
            Rotor angle in rad.
        a_drives : bool
            True when chamber A is the driving chamber.

        Returns
        -------
        int
            j with psi = phi - j 2pi/N in [-alpha, -alpha + 2pi/N) (A drives) or in
            (alpha - 2pi/N, alpha] (B drives).
        """
        return sector_of(self.constants, phi, a_drives)

    def sector_bounds(self, sector: int, a_drives: bool) -> tuple[float, float]:
        """Return the angles (lower, upper) in rad where sector ``sector`` ends.

        Parameters
        ----------
        sector : int
            Sector index j.
        a_drives : bool
            True when chamber A is the driving chamber.

        Returns
        -------
        tuple[float, float]
            The global angles of the two vane passages that bound the sector.
        """
        return sector_bounds(self.constants, sector, a_drives)

    def volumes(self, phi: float, sector: int, a_drives: bool) -> tuple[float, float, float]:
        """Return V_a, V_b and dV_a/dphi, equations (3.5)-(3.8) and their mirror image.

        Parameters
        ----------
        phi : float
            Rotor angle in rad.
        sector : int
            Sector index j the volumes belong to (see :meth:`sector_of`).
        a_drives : bool
            True when chamber A is the driving chamber.

        Returns
        -------
        tuple[float, float, float]
            V_a and V_b in m^3, dV_a/dphi in m^3/rad (dV_b/dphi = -dV_a/dphi, (3.8)).
        """
        return volumes(self.constants, phi, sector, a_drives)

    def minimum_volume(self, samples: int = 512) -> float:
        """Return the smallest chamber volume over one sector (either chamber).

        Parameters
        ----------
        samples : int
            Number of angles sampled across the sector.

        Returns
        -------
        float
            min(V_a, V_b) in m^3; by symmetry the same for both drive directions.
        """
        return minimum_volume(self.constants, samples)
