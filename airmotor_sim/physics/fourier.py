"""Continuous Fourier approximation of the chamber volumes, paper Section V and Appendix.

V_a, V_b and their in-sector derivatives are 2pi/N-periodic and jump at every vane
passage. Section V replaces them by Fourier series in N phi,

    V_a = a_a0/2 + sum_n a_an cos(N n phi) + b_an sin(N n phi)          (5.1)
    V_b = a_b0/2 + sum_n a_bn cos(N n phi) + b_bn sin(N n phi)          (5.2)
    dV_a/dphi = ã_a0/2 + sum_n ã_an cos(N n phi) + b̃_an sin(N n phi)    (5.3)
    dV_b/dphi = -dV_a/dphi                                              (5.4)

truncated after ``fourier_harmonics`` terms. Since V_a + V_b = pi L K at every angle,
a_b0 = 2 pi L K - a_a0, a_bn = -a_an and b_bn = -b_an. (5.3) is the series of the
in-sector derivative (3.7), not the derivative of (5.1): that would be the derivative
of a saw-tooth, whose mean is zero (the jumps, a Dirac train, carry the rest), while
(3.7) has the mean (jump of V_a at a passage) / (2pi/N) > 0. The two series are kept
separate, as the paper does.

The coefficients are computed from the same V_a(psi) and (3.7) the exact model uses
(:class:`~airmotor_sim.physics.geometry.ChamberGeometry`), by Gauss-Legendre quadrature over one
sector, on which both functions are analytic: the result is exact to round-off for any
N, geometry and drive direction (chamber B driving is the mirror image of A driving).

The closed forms of the Appendix integrate (3.5) with j = 0 over
[pi/2 - alpha - 2pi/N, pi/2 - alpha], which is the sector of (3.5) only for N = 4.
:func:`appendix_series` implements them as printed and as corrected; see
docs/fourier.md for the list of printed terms that are wrong.

The truncated series of V_a overshoots at the jumps (Gibbs): its largest error stays
about half the jump for any number of harmonics, and for a geometry whose smallest
chamber is small the series can dip to V <= 0. :meth:`FourierChambers.minimum_volume`
finds its minimum and parameter validation rejects such a parameter set.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Callable, Protocol

import numpy as np
from numpy.typing import ArrayLike

from airmotor_sim.physics.geometry import GEOMETRY_FIELDS, ChamberGeometry, HasGeometry
from airmotor_sim.physics.jit import kernel


class HasSeriesParameters(HasGeometry, Protocol):
    """What the series depend on: the geometry and the truncation (MotorParams has both)."""

    fourier_harmonics: int


@dataclass(frozen=True)
class FourierSeries:
    """f(phi) = a0/2 + sum_{n=1}^{H} a_n cos(N n phi) + b_n sin(N n phi).

    Attributes
    ----------
    vanes : int
        N; the series has period 2pi/N.
    a0 : float
        Twice the mean value (the paper's a_0 convention).
    a, b : tuple of float
        a_1 ... a_H and b_1 ... b_H.
    """

    vanes: int
    a0: float
    a: tuple[float, ...]
    b: tuple[float, ...]

    @property
    def harmonics(self) -> int:
        """Number H of harmonics kept."""
        return len(self.a)

    def __call__(self, phi: ArrayLike) -> np.ndarray:
        """Evaluate the series at the angles ``phi`` (rad, any array shape)."""
        phi = np.asarray(phi, dtype=float)
        theta = self.vanes * np.multiply.outer(phi, np.arange(1, self.harmonics + 1))
        return 0.5 * self.a0 + np.cos(theta) @ np.array(self.a) + np.sin(theta) @ np.array(self.b)

    def on_grid(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate the series at ``samples`` equally spaced angles over one period.

        Uses an inverse real FFT, so any number of harmonics is cheap.

        Parameters
        ----------
        samples : int
            Number of angles, > 2 H.

        Returns
        -------
        tuple of numpy.ndarray
            The angles phi_k = k (2pi/N) / samples in rad and the values there.
        """
        if samples <= 2 * self.harmonics:
            raise ValueError(f'samples = {samples}: must be > 2 * harmonics')
        spectrum = np.zeros(samples // 2 + 1, dtype=complex)
        spectrum[0] = 0.5 * samples * self.a0
        spectrum[1:self.harmonics + 1] = 0.5 * samples * (np.array(self.a) - 1j * np.array(self.b))
        phi = np.arange(samples) * (2.0 * math.pi / self.vanes / samples)
        return phi, np.fft.irfft(spectrum, samples)

    def __neg__(self) -> FourierSeries:
        return FourierSeries(self.vanes, -self.a0, tuple(-v for v in self.a),
                             tuple(-v for v in self.b))


@dataclass(frozen=True)
class ChamberSeries:
    """The series (5.1)-(5.4) of one drive direction.

    Attributes
    ----------
    volume_a : FourierSeries
        V_a, (5.1), m^3.
    volume_b : FourierSeries
        V_b, (5.2), m^3.
    slope_a : FourierSeries
        dV_a/dphi, (5.3), m^3/rad.
    """

    volume_a: FourierSeries
    volume_b: FourierSeries
    slope_a: FourierSeries

    @property
    def slope_b(self) -> FourierSeries:
        """dV_b/dphi = -dV_a/dphi, (5.4)."""
        return -self.slope_a


def quadrature_series(function: Callable[[float], float], start: float, vanes: int,
                      harmonics: int) -> FourierSeries:
    """Return the Fourier series of the 2pi/N-periodic extension of ``function``.

    The coefficients a_n = (N/pi) int f(phi) cos(N n phi) dphi (and b_n with sin) over
    [start, start + 2pi/N) are computed by Gauss-Legendre quadrature, which is exact to
    round-off when ``function`` is analytic on that interval (the nodes are interior, so
    a jump at the ends does not matter). The integrand oscillates at most H + 1 times
    over the interval; 3 H + 40 nodes resolve that with a wide margin.

    Parameters
    ----------
    function : callable
        f(phi), phi in rad.
    start : float
        Start of the period in rad.
    vanes : int
        N.
    harmonics : int
        Number H of harmonics (>= 1).

    Returns
    -------
    FourierSeries
        The truncated series.
    """
    period = 2.0 * math.pi / vanes
    nodes, weights = _gauss_legendre(3 * harmonics + 40)
    phi = start + 0.5 * period * (nodes + 1.0)
    values = np.array([function(float(p)) for p in phi])
    weighted = weights * values * (0.5 * period * vanes / math.pi)
    theta = vanes * np.outer(np.arange(1, harmonics + 1), phi)
    return FourierSeries(vanes, float(np.sum(weighted)),
                         tuple(float(v) for v in np.cos(theta) @ weighted),
                         tuple(float(v) for v in np.sin(theta) @ weighted))


@functools.lru_cache(maxsize=16)
def _gauss_legendre(count: int) -> tuple[np.ndarray, np.ndarray]:
    # Shared by every series of that size; the arrays are only read. scipy.special is
    # imported here, by the Fourier volume model only: it takes a large part of a second.
    from scipy.special import roots_legendre

    return roots_legendre(count)


def chamber_series(params: HasSeriesParameters, harmonics: int | None = None,
                   a_drives: bool = True) -> ChamberSeries:
    """Return the series (5.1)-(5.4) of the exact model's volumes, cached per geometry.

    Parameters
    ----------
    params : HasSeriesParameters
        Validated parameters; only the geometry (``GEOMETRY_FIELDS``) matters.
    harmonics : int, optional
        Number of harmonics (default ``params.fourier_harmonics``).
    a_drives : bool
        True for chamber A driving (forward), False for B driving (the mirror image).

    Returns
    -------
    ChamberSeries
        Coefficients computed by :func:`quadrature_series` over sector 0 of
        :class:`~airmotor_sim.physics.geometry.ChamberGeometry`.
    """
    if harmonics is None:
        harmonics = params.fourier_harmonics
    key = tuple(getattr(params, name) for name in GEOMETRY_FIELDS)
    return _chamber_series(key, harmonics, a_drives)


@functools.lru_cache(maxsize=256)
def _chamber_series(key: tuple, harmonics: int, a_drives: bool) -> ChamberSeries:
    geometry = ChamberGeometry(SimpleNamespace(**dict(zip(GEOMETRY_FIELDS, key))))
    start, _ = geometry.sector_bounds(0, a_drives)
    volume_a = quadrature_series(lambda phi: geometry.volumes(phi, 0, a_drives)[0],
                                 start, geometry.vanes, harmonics)
    slope_a = quadrature_series(lambda phi: geometry.volumes(phi, 0, a_drives)[2],
                                start, geometry.vanes, harmonics)
    neg = -volume_a
    volume_b = FourierSeries(geometry.vanes, 2.0 * geometry.total_volume + neg.a0,
                             neg.a, neg.b)
    return ChamberSeries(volume_a, volume_b, slope_a)


@kernel
def series_volumes(coefficients: np.ndarray, vanes: float, total_volume: float, phi: float,
                   a_drives: bool) -> tuple[float, float, float]:
    """Return V_a, V_b and dV_a/dphi from (5.1)-(5.3).

    Parameters
    ----------
    coefficients : numpy.ndarray
        Shape (2, 4, H + 1), :attr:`FourierChambers.coefficients`: for each direction
        (0: A drives, 1: B drives) the rows a_n, b_n of (5.1) and of (5.3), with the
        mean value (a_0 / 2) in column 0 of the two a rows.
    vanes : float
        N.
    total_volume : float
        pi L K; V_b = pi L K - V_a, which is (5.2) with its coefficients.
    phi : float
        Rotor angle in rad.
    a_drives : bool
        True when chamber A is the driving chamber.

    Returns
    -------
    tuple of float
        V_a, V_b in m^3 and dV_a/dphi in m^3/rad (dV_b/dphi = -dV_a/dphi, (5.4)).
    """
    row = coefficients[0] if a_drives else coefficients[1]
    theta = vanes * phi
    cos_1, sin_1 = math.cos(theta), math.sin(theta)
    cos_n, sin_n = 1.0, 0.0
    volume, slope = row[0, 0], row[2, 0]
    for n in range(1, row.shape[1]):
        cos_n, sin_n = cos_n * cos_1 - sin_n * sin_1, sin_n * cos_1 + cos_n * sin_1
        volume += row[0, n] * cos_n + row[1, n] * sin_n      # (5.1)
        slope += row[2, n] * cos_n + row[3, n] * sin_n       # (5.3)
    # V_b is (5.2) with its coefficients; dV_b/dphi = -slope is (5.4).
    return volume, total_volume - volume, slope


class FourierChambers:
    """The continuous volume model of Section V: V_a, V_b, dV_a/dphi from (5.1)-(5.4).

    Has the volume interface of :class:`~airmotor_sim.physics.geometry.ChamberGeometry`, but no
    sectors: the sector index is ignored, so the model has no vane passages and no
    volume jumps. When the driving chamber changes (a valve input changes sign), the
    series of the other direction apply: the isolated cells change owner, as in the
    exact model (Section III's assumption), which is a jump at that input change.

    Parameters
    ----------
    params : HasSeriesParameters
        Validated parameters (``fourier_harmonics`` sets the truncation).
    harmonics : int, optional
        Overrides ``params.fourier_harmonics`` (to look at other truncations).
    """

    #: No vane passages: the integrators arm no passage events.
    has_sectors = False

    def __init__(self, params: HasSeriesParameters, harmonics: int | None = None) -> None:
        self.vanes = params.vanes
        self.harmonics = params.fourier_harmonics if harmonics is None else harmonics
        self.series = {a_drives: chamber_series(params, self.harmonics, a_drives)
                       for a_drives in (True, False)}
        self.total_volume = ChamberGeometry(params).total_volume
        #: Coefficients in the layout :func:`series_volumes` takes.
        self.coefficients = np.zeros((2, 4, self.harmonics + 1))
        for index, a_drives in enumerate((True, False)):
            s = self.series[a_drives]
            for first, part in ((0, s.volume_a), (2, s.slope_a)):
                self.coefficients[index, first] = (0.5 * part.a0, *part.a)
                self.coefficients[index, first + 1, 1:] = part.b

    def sector_of(self, phi: float, a_drives: bool) -> int:
        """Return 0: the continuous model has a single sector, the whole circle."""
        return 0

    def volumes(self, phi: float, sector: int, a_drives: bool) -> tuple[float, float, float]:
        """Return V_a, V_b and dV_a/dphi from (5.1)-(5.3); ``sector`` is ignored.

        Parameters
        ----------
        phi : float
            Rotor angle in rad.
        sector : int
            Ignored (kept for the interface of ChamberGeometry.volumes).
        a_drives : bool
            True when chamber A is the driving chamber.

        Returns
        -------
        tuple[float, float, float]
            V_a and V_b in m^3 (V_b = pi L K - V_a, which is (5.2) with its
            coefficients), dV_a/dphi in m^3/rad (dV_b/dphi = -dV_a/dphi, (5.4)).
        """
        return series_volumes(self.coefficients, float(self.vanes), self.total_volume, phi,
                              a_drives)

    def minimum_volume(self) -> float:
        """Return the smallest value of the truncated V_a and V_b series, in m^3.

        Sampled at 64 points per harmonic over one period, which finds the minimum of
        the trigonometric polynomial to far better than its Gibbs undershoot. Reverse
        drive is the mirror image, with the same extremes.
        """
        _, v_a = self.series[True].volume_a.on_grid(64 * (self.harmonics + 1))
        return float(min(v_a.min(), self.total_volume - v_a.max()))


def appendix_series(params: HasGeometry, harmonics: int, corrected: bool = True
                    ) -> ChamberSeries:
    """Return the Appendix's closed-form coefficients, as printed or as corrected.

    The closed forms are the series of (3.5) with j = 0 (and of (3.7)) over
    [u0, u1] = [pi/2 - alpha - 2pi/N, pi/2 - alpha], the sector of (3.5) only for N = 4.
    The bracket times roundoff term is V_n of (3.3), taken with the clause (V_n = 0
    when 2pi/N > pi/2 - alpha, so always for N = 4). "(alpha pi + 2pi)/N" in a_a0 and
    ã_a0 is read as (alpha N + 2pi)/N = alpha + 2pi/N in both variants (the derivation
    gives that). The printed variant keeps the three errors that change values:

    - ã_a0: N/pi multiplies only LBe cos(alpha), not the - LBe cos(alpha + 2pi/N) term;
    - a_an, second term: the last cos has the wrong sign (it must be
      - (Nn u0 sin(Nn u0) + cos(Nn u0)));
    - b_an, second term: the first sin has the wrong sign (it must be
      - (Nn u1 cos(Nn u1) - sin(Nn u1))).

    Parameters
    ----------
    params : HasGeometry
        Validated parameters.
    harmonics : int
        Number of harmonics H.
    corrected : bool
        False for the printed formulas, True for the corrected ones.

    Returns
    -------
    ChamberSeries
        a_a0, a_an, b_an (5.1); a_b0 = the printed pi L K - (...), a_bn, b_bn (5.2);
        ã_a0, ã_an, b̃_an (5.3).
    """
    geometry = ChamberGeometry(params)
    n_vanes, alpha, v_n = params.vanes, params.sealing_angle, geometry.isolated_volume
    length, radius_b, ecc = params.vane_length, params.body_radius, params.eccentricity
    lk = length * (radius_b**2 - params.rotor_radius**2)
    le2, lbe = length * ecc**2, length * radius_b * ecc
    c = n_vanes / math.pi
    fix = 1.0 if corrected else -1.0
    u1 = math.pi / 2 - alpha
    u0 = u1 - 2.0 * math.pi / n_vanes
    shifted = alpha + 2.0 * math.pi / n_vanes       # the Appendix's "(alpha pi + 2 pi)/N"

    rest = (lk * (n_vanes * math.pi - 2 * alpha * n_vanes - 2 * math.pi) / (2 * n_vanes)
            + c * (-le2 * math.cos(2 * shifted) / 8 + le2 * math.cos(2 * alpha) / 8)
            + c * (-lbe * math.sin(alpha) + lbe * math.sin(shifted))
            + c * v_n * 2 * math.pi / n_vanes)
    a_a0, a_b0 = math.pi * lk + rest, math.pi * lk - rest
    slope_a0 = (lk + c * (-le2 * math.sin(2 * shifted) / 4 + le2 * math.sin(2 * alpha) / 4)
                + c * lbe * math.cos(alpha) - (c if corrected else 1.0) * lbe * math.cos(shifted))

    def pair(f: Callable[[float], float], m: float) -> float:
        """f(m u1) - f(m u0), the evaluation of a primitive at the sector's ends."""
        return f(m * u1) - f(m * u0)

    a_an, b_an, slope_an, slope_bn = [], [], [], []
    for n in range(1, harmonics + 1):
        m = n_vanes * n
        a_an.append(
            0.5 * c * lk * math.pi / m * pair(math.sin, m)
            + 0.5 * c * lk / m**2 * ((m * u1 * math.sin(m * u1) + math.cos(m * u1))
                                      - (m * u0 * math.sin(m * u0) + fix * math.cos(m * u0)))
            - c * le2 / 8 * (pair(math.cos, m + 2) / (m + 2) - pair(math.cos, m - 2) / (m - 2))
            - 0.5 * c * lbe * (pair(math.cos, m + 1) / (m + 1)
                               - pair(math.cos, m - 1) / (m - 1))
            + c * v_n * pair(math.sin, m) / m)
        b_an.append(
            -0.5 * c * lk * math.pi / m * pair(math.cos, m)
            + 0.5 * c * lk / m**2 * (-(m * u1 * math.cos(m * u1) - fix * math.sin(m * u1))
                                      + (m * u0 * math.cos(m * u0) - math.sin(m * u0)))
            - c * le2 / 8 * (pair(math.sin, m + 2) / (m + 2) - pair(math.sin, m - 2) / (m - 2))
            - 0.5 * c * lbe * (pair(math.sin, m + 1) / (m + 1)
                               - pair(math.sin, m - 1) / (m - 1))
            - c * v_n * pair(math.cos, m) / m)
        slope_an.append(
            0.5 * c * lk / m * pair(math.sin, m)
            + c * le2 / 4 * (pair(math.sin, m + 2) / (m + 2) + pair(math.sin, m - 2) / (m - 2))
            + 0.5 * c * lbe * (pair(math.sin, m + 1) / (m + 1)
                               + pair(math.sin, m - 1) / (m - 1)))
        slope_bn.append(
            -0.5 * c * lk / m * pair(math.cos, m)
            - c * le2 / 4 * (pair(math.cos, m + 2) / (m + 2) + pair(math.cos, m - 2) / (m - 2))
            - 0.5 * c * lbe * (pair(math.cos, m + 1) / (m + 1)
                               + pair(math.cos, m - 1) / (m - 1)))
    volume_a = FourierSeries(n_vanes, a_a0, tuple(a_an), tuple(b_an))
    neg = -volume_a
    return ChamberSeries(volume_a, FourierSeries(n_vanes, a_b0, neg.a, neg.b),
                         FourierSeries(n_vanes, slope_a0, tuple(slope_an), tuple(slope_bn)))
