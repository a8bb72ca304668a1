"""Chamber volumes (3.1)-(3.11): identities, the reference table, (3.7), symmetry."""

import math

import pytest

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.physics.geometry import ChamberGeometry
from airmotor_sim.physics.params import MotorParams


def geometry(**changes) -> ChamberGeometry:
    return ChamberGeometry(MotorParams(**changes))


def sector_angles(geo: ChamberGeometry, a_drives: bool, count: int = 200) -> list[float]:
    """Angles strictly inside sector 0."""
    low, high = geo.sector_bounds(0, a_drives)
    return [low + (high - low) * (i + 0.5) / count for i in range(count)]


@pytest.mark.parametrize('vanes', [3, 4, 5, 8, 16, 64])
@pytest.mark.parametrize('a_drives', [True, False])
def test_total_volume_is_constant(vanes: int, a_drives: bool) -> None:
    geo = geometry(vanes=vanes)
    assert geo.total_volume == pytest.approx(3.8585e-5, rel=1e-4)
    for sector in (-3, 0, 7):
        for phi in sector_angles(geo, a_drives):
            phi += sector * geo.sector_angle
            v_a, v_b, _ = geo.volumes(phi, sector, a_drives)
            assert v_a + v_b == pytest.approx(geo.total_volume, rel=1e-13)
            assert v_a > 0 and v_b > 0


# Extremes over one revolution, units 1e-5 m^3 (shared/notes/model-notes.md).
TABLE = {4: (3.150, 1.267, 2.591, 0.708), 5: (2.832, 1.267, 2.591, 1.027),
         8: (3.227, 2.227, 1.632, 0.632), 16: (3.015, 2.523, 1.335, 0.843)}


@pytest.mark.parametrize('vanes', sorted(TABLE))
def test_volume_extremes_match_reference_table(vanes: int) -> None:
    geo = geometry(vanes=vanes)
    low, high = geo.sector_bounds(0, True)
    # The sector is [low, high): its supremum is the limit at high, evaluated in sector 0.
    angles = [low + (high - low) * i / 4000 for i in range(4001)]
    v_a = [geo.volumes(phi, 0, True)[0] * 1e5 for phi in angles]
    v_b = [geo.volumes(phi, 0, True)[1] * 1e5 for phi in angles]
    expected = TABLE[vanes]
    assert (max(v_a), min(v_a), max(v_b), min(v_b)) == pytest.approx(expected, abs=6e-4)


def test_section_iv_quoted_ranges_are_not_reproduced() -> None:
    """The paper's '2.73e-5 to 3.81e-5' for the driving chamber cannot be reproduced."""
    maxima = []
    for vanes in TABLE:
        geo = geometry(vanes=vanes)
        low, high = geo.sector_bounds(0, True)
        maxima.append(max(geo.volumes(low + (high - low) * i / 400, 0, True)[0]
                          for i in range(401)))
    assert max(maxima) < 3.3e-5 < 3.81e-5


@pytest.mark.parametrize('vanes', [3, 4, 8, 16])
@pytest.mark.parametrize('a_drives', [True, False])
def test_derivative_3_7_matches_numerical_derivative(vanes: int, a_drives: bool) -> None:
    geo = geometry(vanes=vanes)
    h = 1e-6
    for phi in sector_angles(geo, a_drives, 50):
        _, _, slope = geo.volumes(phi, 0, a_drives)
        numeric = (geo.volumes(phi + h, 0, a_drives)[0]
                   - geo.volumes(phi - h, 0, a_drives)[0]) / (2 * h)
        assert slope == pytest.approx(numeric, rel=1e-7)
        assert slope > 0  # V_a grows with phi in both directions of drive


@pytest.mark.parametrize('vanes', [4, 8, 16])
def test_forward_vane_passage_moves_one_cell_from_a_to_b(vanes: int) -> None:
    geo = geometry(vanes=vanes)
    _, high = geo.sector_bounds(0, True)
    before = geo.volumes(high, 0, True)
    after = geo.volumes(high, 1, True)
    cell = geo.primitive(high) - geo.primitive(high - geo.sector_angle)
    assert before[0] - after[0] == pytest.approx(cell, rel=1e-12)
    assert after[1] - before[1] == pytest.approx(cell, rel=1e-12)
    assert geo.sector_of(high + 1e-9, True) == 1
    assert geo.sector_of(high - 1e-9, True) == 0


@pytest.mark.parametrize('vanes', [3, 4, 5, 8, 16])
def test_reverse_drive_is_the_mirror_image_of_forward(vanes: int) -> None:
    geo = geometry(vanes=vanes)
    for i in range(997):
        phi = -7.0 + 14.0 * i / 997
        rev = geo.volumes(phi, geo.sector_of(phi, False), False)
        fwd = geo.volumes(-phi, geo.sector_of(-phi, True), True)
        assert rev[0] == pytest.approx(fwd[1], rel=1e-12)
        assert rev[1] == pytest.approx(fwd[0], rel=1e-12)
        assert rev[2] == pytest.approx(fwd[2], rel=1e-12)


def test_isolated_volume_3_3_and_its_clause() -> None:
    geo8 = geometry(vanes=8)
    # floor((pi - pi/3) / (pi/4)) = 2 isolated cells, half of them counted: V_n = V_m.
    assert geo8.isolated_cells == 2
    assert geo8.isolated_volume == pytest.approx(geo8.cell_volume, rel=1e-12)
    geo4 = geometry(vanes=4)
    assert geo4.isolated_volume == 0.0
    # Without the clause, N = 4 would get V_n = V_m/2 and a negative V_b.
    v_n_without_clause = 0.5 * geo4.cell_volume * geo4.isolated_cells
    assert geo4.minimum_volume() - v_n_without_clause < 0


@pytest.mark.parametrize('changes, name', [
    ({'eccentricity': 0.0}, 'eccentricity'),
    ({'eccentricity': -0.001}, 'eccentricity'),
    ({'eccentricity': 0.04}, 'eccentricity'),
    ({'rotor_radius': 0.033}, 'rotor_radius'),
    ({'vane_length': 0.0}, 'vane_length'),
    ({'sealing_angle': 0.0}, 'sealing_angle'),
    ({'sealing_angle': math.pi / 2}, 'sealing_angle'),
    ({'vanes': 2}, 'vanes'),
])
def test_invalid_geometry_is_rejected_naming_the_parameter(changes: dict, name: str) -> None:
    with pytest.raises(ParameterError) as info:
        MotorParams(**changes)
    assert info.value.name == name
    assert repr(changes[name]) in str(info.value)


def test_rotor_smaller_than_touching_is_allowed() -> None:
    geo = geometry(rotor_radius=0.030)
    assert geo.minimum_volume() > 0
