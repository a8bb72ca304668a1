"""The Fourier volume model of Section V: coefficients, Appendix, errors, dynamics, CLI."""

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from airmotor_sim.config_schema import ParameterError, read_params_file
from airmotor_sim.offline.compare import COMPARISON_COLUMNS, static_errors
from airmotor_sim.offline.simulate import simulate, summarize
from airmotor_sim.physics.fourier import (
    FourierChambers,
    appendix_series,
    chamber_series,
    quadrature_series,
)
from airmotor_sim.physics.geometry import ChamberGeometry
from airmotor_sim.physics.integrators import AdaptiveIntegrator, FixedStepIntegrator
from airmotor_sim.physics.model import AirMotorModel, MotorState, ValveCommand
from airmotor_sim.physics.params import MotorParams

FORWARD = ValveCommand(0.002, -0.002)
CONFIG = Path(__file__).resolve().parent.parent / 'config'


def params(**changes) -> MotorParams:
    return MotorParams(**changes)


def fourier(harmonics: int = 10, **changes) -> MotorParams:
    return params(volume_model='fourier', fourier_harmonics=harmonics, **changes)


def coefficients(series) -> np.ndarray:
    """All coefficients of a FourierSeries as one vector: a0, a_1.., b_1..."""
    return np.array((series.a0,) + series.a + series.b)


def run(model: AirMotorModel, command: ValveCommand, duration: float,
        step: float) -> list[MotorState]:
    integrator = FixedStepIntegrator(model)
    states = [model.initial_state()]
    for _ in range(int(round(duration / step))):
        states.append(integrator.advance(states[-1], command, step))
    return states


# --- coefficients -------------------------------------------------------------------

@pytest.mark.parametrize('vanes', [4, 5, 8, 16])
def test_b_chamber_series_is_minus_the_a_chamber_terms(vanes: int) -> None:
    """(5.2): a_bn = -a_an, b_bn = -b_an, a_b0 = 2 pi L K - a_a0; (5.4): slope_b = -slope_a.

    The V_b series is computed independently from the exact V_b of the geometry.
    """
    p = params(vanes=vanes)
    geometry = ChamberGeometry(p)
    series = chamber_series(p, 12)
    start, _ = geometry.sector_bounds(0, True)
    v_b = quadrature_series(lambda phi: geometry.volumes(phi, 0, True)[1], start, vanes, 12)
    scale = series.volume_a.a0
    assert coefficients(v_b) == pytest.approx(coefficients(series.volume_b), abs=1e-13 * scale)
    assert v_b.a0 == pytest.approx(2 * geometry.total_volume - series.volume_a.a0, rel=1e-13)
    assert np.array(v_b.a + v_b.b) == pytest.approx(
        -np.array(series.volume_a.a + series.volume_a.b), abs=1e-13 * scale)
    assert coefficients(series.slope_b) == pytest.approx(-coefficients(series.slope_a))
    # The model's V_b is (5.2) with these coefficients.
    chambers = FourierChambers(fourier(12, vanes=vanes))
    for phi in np.linspace(-3.0, 3.0, 37):
        v_a, v_b_model, slope = chambers.volumes(float(phi), 0, True)
        assert v_b_model == pytest.approx(float(series.volume_b(phi)), rel=1e-12)
        assert v_a == pytest.approx(float(series.volume_a(phi)), rel=1e-12)
        assert slope == pytest.approx(float(series.slope_a(phi)), rel=1e-12)


@pytest.mark.parametrize('vanes', [3, 4, 8, 16])
def test_reverse_series_are_the_mirror_image_of_forward(vanes: int) -> None:
    """B driving: V_b(phi) = V_a(-phi) of A driving, dV_a/dphi(phi) = dV_a/dphi(-phi)."""
    p = params(vanes=vanes)
    forward, reverse = chamber_series(p, 15, True), chamber_series(p, 15, False)
    scale = forward.volume_a.a0
    for back, ahead in ((reverse.volume_b, forward.volume_a),
                        (reverse.slope_a, forward.slope_a)):
        assert back.a0 == pytest.approx(ahead.a0, rel=1e-13)
        assert np.array(back.a) == pytest.approx(np.array(ahead.a), abs=1e-13 * scale)
        assert np.array(back.b) == pytest.approx(-np.array(ahead.b), abs=1e-13 * scale)


def test_mean_of_5_3_is_the_cell_volume_per_sector_angle_not_zero() -> None:
    """(5.3) is the series of (3.7); the derivative of (5.1) would have mean zero."""
    p = params()
    geometry = ChamberGeometry(p)
    series = chamber_series(p, 10)
    _, high = geometry.sector_bounds(0, True)
    jump = geometry.volumes(high, 0, True)[0] - geometry.volumes(high, 1, True)[0]
    assert series.slope_a.a0 / 2 == pytest.approx(jump / geometry.sector_angle, rel=1e-12)


def test_coefficients_are_cached_per_geometry() -> None:
    p = params(vanes=5)
    assert chamber_series(p, 7) is chamber_series(p.replace(inertia=2e-3), 7)
    assert chamber_series(p, 7) is not chamber_series(p.replace(body_radius=0.037), 7)


# --- the Appendix closed forms ------------------------------------------------------

# Printed terms of the Appendix, with the Appendix's sector: (series, field, printed right?).
APPENDIX_TERMS = {
    'a_a0': ('volume_a', 'a0', True),
    'a_b0': ('volume_b', 'a0', True),
    'a_an': ('volume_a', 'a', False),
    'b_an': ('volume_a', 'b', False),
    'tilde_a_a0': ('slope_a', 'a0', False),
    'tilde_a_an': ('slope_a', 'a', True),
    'tilde_b_an': ('slope_a', 'b', True),
}


@pytest.mark.parametrize('term', sorted(APPENDIX_TERMS))
def test_appendix_terms_against_numerical_coefficients_for_n4(term: str) -> None:
    """For N = 4 the Appendix's sector is the model's: corrected == numerical; the
    printed form agrees where model-notes say it is right and is off where they say not."""
    p = params(vanes=4)
    family, field, printed_is_right = APPENDIX_TERMS[term]

    def extract(series) -> np.ndarray:
        return np.array(getattr(getattr(series, family), field))

    numerical = extract(chamber_series(p, 20))
    scale = abs(getattr(chamber_series(p, 20), family).a0)
    corrected = extract(appendix_series(p, 20, corrected=True))
    printed = extract(appendix_series(p, 20, corrected=False))
    assert np.max(np.abs(corrected - numerical)) < 1e-13 * scale
    if printed_is_right:
        assert np.max(np.abs(printed - numerical)) < 1e-13 * scale
    else:
        assert np.max(np.abs(printed - numerical)) > 1e-3 * scale


@pytest.mark.parametrize('vanes', [5, 8, 16])
def test_appendix_integrates_the_wrong_sector_for_other_n(vanes: int) -> None:
    """The corrected closed forms are the series of (3.5) with j = 0 over
    [pi/2 - alpha - 2pi/N, pi/2 - alpha] for any N (V_n != 0 for N = 8, 16), which is not
    the model's sector unless N = 4."""
    p = params(vanes=vanes)
    geometry = ChamberGeometry(p)
    start = math.pi / 2 - p.sealing_angle - geometry.sector_angle
    closed = appendix_series(p, 10, corrected=True)
    over_appendix_sector = [
        quadrature_series(lambda phi, i=i: geometry.volumes(phi, 0, True)[i], start, vanes, 10)
        for i in (0, 2)]
    model = chamber_series(p, 10)
    for got, want, exact in ((closed.volume_a, over_appendix_sector[0], model.volume_a),
                             (closed.slope_a, over_appendix_sector[1], model.slope_a)):
        scale = abs(want.a0)
        assert coefficients(got) == pytest.approx(coefficients(want), abs=1e-13 * scale)
        assert np.max(np.abs(coefficients(got) - coefficients(exact))) > 1e-3 * scale


# --- static errors ------------------------------------------------------------------

@pytest.mark.parametrize('vanes', [4, 8, 16])
def test_rms_error_falls_like_one_over_root_h_while_max_stays_half_the_jump(vanes: int) -> None:
    """RMS falls with H (about H^-1/2, the law for a jump); the maximum is Gibbs: ~J/2."""
    p = params(vanes=vanes)
    geometry = ChamberGeometry(p)
    _, high = geometry.sector_bounds(0, True)
    half_jump = 0.5 * (geometry.volumes(high, 0, True)[0] - geometry.volumes(high, 1, True)[0])
    mean = chamber_series(p, 1).volume_a.a0 / 2
    errors = {h: static_errors(p, h, samples=4096) for h in (1, 3, 10, 30)}
    v_rms = [errors[h][1] for h in (1, 3, 10, 30)]
    slope_rms = [errors[h][3] for h in (1, 3, 10, 30)]
    assert v_rms == sorted(v_rms, reverse=True) and len(set(v_rms)) == 4
    assert slope_rms == sorted(slope_rms, reverse=True) and len(set(slope_rms)) == 4
    assert 0.25 < v_rms[3] / v_rms[1] < 0.45          # (30/3)^-1/2 = 0.32
    for h in (3, 10, 30):
        assert errors[h][0] * mean == pytest.approx(half_jump, rel=0.03)


# --- positivity and parameters --------------------------------------------------------

def test_gibbs_undershoot_to_a_non_positive_volume_is_rejected() -> None:
    """N = 6 with the paper's alpha = pi/6 (2pi/N = pi/2 - alpha, the edge of the V_n
    clause): the exact V_b stays > 0 (4.6e-7 m^3), the 10-harmonic series dips below 0."""
    assert ChamberGeometry(params(vanes=6)).minimum_volume() > 4e-7
    with pytest.raises(ParameterError) as info:
        fourier(10, vanes=6)
    assert info.value.name == 'fourier_harmonics'
    assert str(info.value).startswith("parameter 'fourier_harmonics' = 10: ")
    assert 'Gibbs' in str(info.value) and 'fewer harmonics' in str(info.value)
    assert FourierChambers(fourier(3, vanes=6)).minimum_volume() > 0
    assert params(fourier_harmonics=10, vanes=6).volume_model == 'exact'


@pytest.mark.parametrize('name, value, words', [
    ('volume_model', 'smooth', "'exact', 'fourier'"),
    ('fourier_harmonics', 0, 'integer >= 1'),
    ('fourier_harmonics', 2.5, 'integer'),
    ('fourier_harmonics', 1001, '<= 1000'),
])
def test_bad_volume_model_parameters_name_the_rule(name: str, value, words: str) -> None:
    with pytest.raises(ParameterError) as info:
        MotorParams.from_mapping({name: value})
    assert info.value.name == name and words in str(info.value)


@pytest.mark.parametrize('name', ['motor.yaml', 'motor_n4.yaml', 'motor_n5.yaml',
                                  'motor_n16.yaml'])
def test_shipped_config_files_list_the_volume_model(name: str) -> None:
    values = read_params_file(CONFIG / name)
    assert (values['volume_model'], values['fourier_harmonics']) == ('exact', 10)


# --- dynamics -----------------------------------------------------------------------

def test_mean_speed_of_fourier_model_matches_exact_for_n8() -> None:
    """Documented: N = 8, 10 harmonics, valves +-2 mm: -0.001 % (issue asks < 2 %)."""
    exact = simulate(params(), FORWARD, 0.4)
    approx = simulate(fourier(10), FORWARD, 0.4)
    speed_exact = summarize(exact)['mean_speed']
    error = summarize(approx)['mean_speed'] / speed_exact - 1.0
    assert speed_exact > 50
    assert abs(error) < 1e-3
    # ... and it is a different model: its pressures differ from the exact ones.
    assert np.sqrt(np.mean((approx['p_a'] - exact['p_a'])**2)) > 50.0


def test_fourier_model_is_continuous_and_has_no_sector_changes() -> None:
    """Fine samples (1e-5 s) of a forward run at about 50 rad/s: V_a and dV_a/dphi change
    by a few % of the exact model's jumps at most, and the sector never changes; the
    exact run jumps."""
    geometry = ChamberGeometry(params())
    _, high = geometry.sector_bounds(0, True)
    before, after = geometry.volumes(high, 0, True), geometry.volumes(high, 1, True)
    cell, slope_jump = before[0] - after[0], abs(before[2] - after[2])
    steps = {}
    for name, p in (('fourier', fourier(10, initial_velocity=50.0)),
                    ('exact', params(initial_velocity=50.0))):
        model = AirMotorModel(p)
        states = run(model, FORWARD, 0.06, step=1e-5)
        outputs = [model.outputs(s, FORWARD) for s in states]
        steps[name] = (np.max(np.abs(np.diff([o.v_a for o in outputs]))),
                       np.max(np.abs(np.diff([o.dva_dphi for o in outputs]))),
                       {s.mode.sector for s in states}, states[-1].phi)
    dv, dslope, sectors, phi = steps['fourier']
    assert phi > 3 * geometry.sector_angle            # several vane passages' worth
    assert sectors == {0}
    assert dv < 0.03 * cell and dslope < 0.05 * slope_jump
    dv, dslope, sectors, _ = steps['exact']
    assert dv > 0.9 * cell and len(sectors) > 4


@pytest.mark.parametrize('vanes', [4, 8])
def test_reverse_fourier_run_is_the_forward_run_reflected(vanes: int) -> None:
    model = AirMotorModel(fourier(10, vanes=vanes))
    forward = run(model, ValveCommand(0.002, -0.002, 0.1), 0.2, step=1e-3)
    reverse = run(model, ValveCommand(-0.002, 0.002, -0.1), 0.2, step=1e-3)
    assert forward[-1].omega > 30
    for f, r in zip(forward[::10], reverse[::10]):
        assert r.phi == pytest.approx(-f.phi, rel=1e-9, abs=1e-12)
        assert r.omega == pytest.approx(-f.omega, rel=1e-9, abs=1e-9)
        assert r.p_a == pytest.approx(f.p_b, rel=1e-9)
        assert r.p_b == pytest.approx(f.p_a, rel=1e-9)


def test_adaptive_integrator_agrees_on_the_fourier_model() -> None:
    model = AirMotorModel(fourier(10))
    duration = 0.1
    fixed = run(model, FORWARD, duration, step=1e-3)[-1]
    reference = AdaptiveIntegrator(model, rtol=1e-10).advance(model.initial_state(), FORWARD,
                                                              duration)
    assert reference.mode == fixed.mode and reference.mode.sector == 0
    assert fixed.omega == pytest.approx(reference.omega, rel=1e-5)
    assert fixed.p_a == pytest.approx(reference.p_a, abs=5.0)


# --- command line -------------------------------------------------------------------

def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'airmotor_sim', *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_compare_writes_table_csv_and_png(tmp_path: Path) -> None:
    proc = run_cli('compare', '--duration', '0.2', '--valve-a', '0.002', '--valve-b', '-0.002',
                   '--harmonics', '1,10', '--output', 'out/c.csv', '--plot', 'out/c.png',
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert 'N = 8' in proc.stdout and 'V_a max' in proc.stdout
    with (tmp_path / 'out/c.csv').open() as stream:
        rows = list(csv.reader(stream))
    assert tuple(rows[0]) == COMPARISON_COLUMNS
    assert [int(r[0]) for r in rows[1:]] == [1, 10]
    table = [dict(zip(rows[0], map(float, r))) for r in rows[1:]]
    assert table[1]['volume_rms_error'] < table[0]['volume_rms_error']
    assert all(abs(r['mean_speed_error']) < 0.02 for r in table)
    assert table[0]['mean_speed_exact'] > 40
    assert (tmp_path / 'out/c.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('args, message', [
    (['--harmonics', '0,3'], 'comma-separated list of integers >= 1'),
    (['--harmonics', 'ten'], 'comma-separated list of integers >= 1'),
    (['--set', 'vanes=6', '--harmonics', '3,10'],
     "error: parameter 'fourier_harmonics' = 10"),
])
def test_compare_rejects_bad_input(tmp_path: Path, args: list, message: str) -> None:
    proc = run_cli('compare', '--duration', '0.01', *args, cwd=tmp_path)
    assert proc.returncode == 2
    assert message in proc.stderr and 'Traceback' not in proc.stderr
