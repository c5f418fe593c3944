"""The stability and passivity map: sea_core.stability_map against the
per-point model and discrete loop, Re Z against python-control, the sea_map command, and the
map against the controller's refusal (its check function, then the node process)."""

import csv
import json
import math

import control
import numpy as np
import pytest

from ros_harness import CONFIG, controller_process
from sea_analysis.map import COLUMNS, main as sea_map
from sea_bringup.client import Parameters, client_node
from sea_control_node.node import check_controller_values
from sea_core import stability_map as sm
from sea_core.model import (ClosedLoopModel, discrete_stability, dob_filter, filtered_derivative,
                            frequency_response, plant_transfer_functions, pn_inverse)
from sea_core.params import controller_from_mapping, load_parameter_file

FILE_VALUES = load_parameter_file(CONFIG, 'sea_control_node')
BASE = controller_from_mapping(FILE_VALUES)
RNG_SEED = 10


def _model(config, kpi, kdi, dob):
    return ClosedLoopModel(config.nominal, config.replace(Kpi=kpi, Kdi=kdi), dob=dob,
                           derivative_filters=True)


def _sample(count, seed):
    """Random gains over and beyond the map's default grid, some exactly zero, and edges."""
    rng = np.random.default_rng(seed)
    kpi = 10.0 ** rng.uniform(-2.0, 4.7, count)
    kdi = 10.0 ** rng.uniform(-2.0, 3.5, count)
    kpi[rng.random(count) < 0.08] = 0.0
    kdi[rng.random(count) < 0.08] = 0.0
    edges_kpi = [0.0, 0.0, 0.0, 1.0, 1e4, 1e5, 100.0, 1000.0, 1e-3]
    edges_kdi = [0.0, 1.0, 1e3, 0.0, 1e4, 0.0, 7.36, 23.27, 1e-3]
    return np.concatenate([edges_kpi, kpi]), np.concatenate([edges_kdi, kdi])


@pytest.mark.parametrize('dob', [True, False])
@pytest.mark.parametrize('filters', [True, False])
def test_denominator_terms_add_up_to_the_model_denominator(dob, filters):
    for kpi, kdi in [(0.0, 0.0), (300.0, 12.0), (1e4, 1e3)]:
        model = ClosedLoopModel(BASE.nominal, BASE.replace(Kpi=kpi, Kdi=kdi), dob=dob,
                                derivative_filters=filters)
        fixed, p, d = model.denominator_terms()
        total = fixed + kpi * p + kdi * d
        den = model.external_torque_response().den[0][0]
        assert len(total) >= len(den)
        assert np.allclose(total[len(total) - len(den):], den, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize('dob', [True, False])
def test_continuous_verdicts_equal_the_model_point_by_point(dob):
    kpi, kdi = _sample(300, RNG_SEED + dob)
    model = sm.GainMapModel.build(BASE, dob)
    fast = sm.continuous_verdicts(model, kpi, kdi)
    poles = sm.continuous_poles(model, kpi, kdi)
    from_poles = sm.classify_poles(poles)
    expected, max_real = [], []
    for a, b in zip(kpi, kdi):
        reference = _model(BASE, a, b, dob)
        expected.append(sm.VERDICTS.index(reference.stability()[0]))
        max_real.append(reference.poles().real.max())
    expected = np.array(expected)
    assert np.array_equal(fast, expected), [(a, b, f, e) for a, b, f, e in
                                            zip(kpi, kdi, fast, expected) if f != e]
    assert np.array_equal(from_poles, expected)
    # Every verdict is represented, the transparency setting is marginal.
    assert set(expected) == {sm.STABLE, sm.MARGINAL, sm.UNSTABLE}
    assert fast[0] == sm.MARGINAL
    scale = np.maximum(1.0, np.abs(poles).max(axis=1))
    assert np.allclose(poles.real.max(axis=1), max_real, rtol=0.0, atol=1e-7 * scale.max())


@pytest.mark.parametrize('dob', [True, False])
def test_routh_hurwitz_and_eigenvalue_verdicts_agree_over_a_wide_sample(dob):
    kpi, kdi = _sample(20000, RNG_SEED + 2)
    grid = [g.ravel() for g in np.meshgrid(np.concatenate([[0.0], np.logspace(0, 4, 41)]),
                                           np.concatenate([[0.0], np.logspace(-1, 3, 41)]))]
    kpi, kdi = np.concatenate([kpi, grid[0]]), np.concatenate([kdi, grid[1]])
    model = sm.GainMapModel.build(BASE, dob)
    fast = sm.continuous_verdicts(model, kpi, kdi)
    assert np.array_equal(fast, sm.classify_poles(sm.continuous_poles(model, kpi, kdi)))
    assert np.all(np.bincount(fast, minlength=3) > 100)


def _grid_points(dob):
    """Gain sets of each (continuous, discrete) verdict pair found on a coarse default grid."""
    axis_p = np.concatenate([[0.0], np.logspace(0, 4, 25)])
    axis_d = np.concatenate([[0.0], np.logspace(-1, 3, 25)])
    kpi, kdi = (g.ravel() for g in np.meshgrid(axis_p, axis_d))
    result = sm.gain_map(BASE, kpi, kdi, dob, points=200)
    picks = {}
    for n in range(len(kpi)):
        key = (int(result['continuous'][n]), int(result['discrete'][n]))
        picks.setdefault(key, []).append(n)
    return kpi, kdi, result, picks


@pytest.mark.parametrize('dob', [True, False])
def test_discrete_verdicts_equal_discrete_stability(dob):
    kpi, kdi, result, picks = _grid_points(dob)
    # Gains stable in continuous time and unstable when sampled exist in both cases.
    assert (sm.STABLE, sm.UNSTABLE) in picks
    chosen = [n for indices in picks.values() for n in indices[:4]]
    rng = np.random.default_rng(RNG_SEED)
    chosen += list(rng.choice(len(kpi), 10, replace=False))
    for n in chosen:
        config = BASE.replace(Kpi=kpi[n], Kdi=kdi[n], dob_enabled=dob)
        verdict, pole = discrete_stability(config.nominal, config)
        assert sm.VERDICTS[result['discrete'][n]] == verdict, (kpi[n], kdi[n])
        if verdict == 'unstable':
            assert result['max_pole_radius'][n] == pytest.approx(abs(pole), rel=1e-6)


def _z_from_blocks(config, dob, kpi, kdi, omega):
    """Z(jw) = 1 / (jw G_ext) with G_ext written as eq. (14), each block a python-control
    transfer function evaluated at jw (no cleared polynomials)."""
    s = 1j * omega
    p = config.nominal
    blocks = {name: control.tf(*pair) for name, pair in plant_transfer_functions(p).items()}
    u, v, w, x = (blocks[n](s) for n in 'UVWX')
    wf = 2.0 * math.pi * config.derivative_cutoff_hz
    der = control.tf(*filtered_derivative(wf))(s)
    i_ = kpi + kdi * der
    t_ = config.Kpt + config.Kdt * der
    beta = config.feedforward + t_
    if dob:
        pq = control.tf(*pn_inverse(p, config.Kpt, config.Kdt))(s) * \
            control.tf(*dob_filter(config.wq))(s)
        q = control.tf(*dob_filter(config.wq))(s)
    else:
        pq, q = 0.0, 0.0
    alpha = 1.0 - q
    g_ext = (((v * w - u * x) * (pq * beta + t_ * alpha) + v * alpha)
             / ((pq * w + u * i_) * beta + (t_ * w + 1.0) * alpha))
    return 1.0 / (s * g_ext)


@pytest.mark.parametrize('dob', [True, False])
@pytest.mark.parametrize('kpi, kdi', [(0.0, 0.0), (100.0, 7.36), (1000.0, 23.27),
                                      (50.0, 0.3), (3000.0, 0.15)])
def test_min_re_z_matches_python_control(dob, kpi, kdi):
    model = sm.GainMapModel.build(BASE, dob)
    least, where = sm.passivity(model, kpi, kdi)
    omega = np.logspace(-1, 4, 200001)
    reference = _model(BASE, kpi, kdi, dob).external_torque_response()
    z = 1.0 / (1j * omega * frequency_response(reference, omega))
    n = np.argmin(z.real)
    assert least[0] == pytest.approx(z.real[n], rel=1e-5, abs=1e-9)
    assert where[0] == pytest.approx(omega[n], rel=2e-4)
    # The same Re Z by eq. (14) block by block, on a coarse grid.
    coarse = np.logspace(-1, 4, 60)
    r0, r1, r2 = sm.impedance_real_parts(model, coarse)
    by_blocks = _z_from_blocks(BASE, dob, kpi, kdi, coarse)
    assert np.allclose(r0 + kpi * r1 + kdi * r2, by_blocks.real, rtol=1e-6,
                       atol=1e-9 * np.abs(by_blocks).max())


def test_the_paper_points_are_stable_and_the_passive_region_is_below_the_spring():
    kpi, kdi = np.array([100.0, 1000.0, 0.0]), np.array([7.36, 23.27, 0.0])
    for dob in (True, False):
        result = sm.gain_map(BASE, kpi, kdi, dob)
        assert list(result['continuous']) == [sm.STABLE, sm.STABLE, sm.MARGINAL]
        assert list(result['discrete']) == [sm.STABLE, sm.STABLE, sm.MARGINAL]
        # The transparency setting renders a passive free inertia.
        assert result['passive'][2]


def test_bad_gains_are_refused():
    model = sm.GainMapModel.build(BASE, True)
    with pytest.raises(ValueError, match=r'Kpi = -1\.0 must be finite and >= 0'):
        sm.continuous_verdicts(model, [-1.0], [1.0])
    with pytest.raises(ValueError, match=r'Kdi = nan'):
        sm.passivity(model, [1.0], [math.nan])
    with pytest.raises(ValueError, match=r'band = \(10\.0, 1\.0\) rad/s'):
        sm.passivity(model, [1.0], [1.0], band=(10.0, 1.0))


# -- the command ----------------------------------------------------------------------------------

SMALL = ['--kpi-count', '4', '--kdi-count', '3', '--band-points', '100']


def _no_nan(text):
    raise ValueError(f'{text} in the JSON')


def test_sea_map_writes_json_csv_and_pngs(tmp_path, capsys):
    out = tmp_path / 'map'
    assert sea_map(['--params-file', CONFIG, '--output-dir', str(out), *SMALL]) == 0
    printed = capsys.readouterr().out
    assert '20 gain sets x 2 DOB case(s)' in printed and 'DOB on : stable and passive' in printed
    with open(out / 'map.json', encoding='utf-8') as stream:
        document = json.load(stream, parse_constant=_no_nan)
    points = document['points']
    assert len(points) == 5 * 4 * 2
    assert all(set(p) == set(COLUMNS) for p in points)
    assert {p['dob'] for p in points} == {True, False}
    assert document['inputs']['Kpi'][0] == 0.0 and document['inputs']['Kdi'][-1] == 1000.0
    for p in points:
        assert isinstance(p['stable_continuous'], bool) and isinstance(p['passive'], bool)
        assert all(isinstance(p[k], float) for k in ('max_pole_real', 'min_re_z',
                                                     'min_re_z_frequency'))
        assert p['stable_continuous'] == (p['continuous_verdict'] != 'unstable')
        assert 0.1 <= p['min_re_z_frequency'] <= 1e4
    origin = [p for p in points if p['Kpi'] == 0.0 and p['Kdi'] == 0.0]
    assert [p['continuous_verdict'] for p in origin] == ['marginal', 'marginal']
    counts = document['summary']['on']
    assert counts['stable_and_passive'] + counts['stable_not_passive'] + counts['unstable'] == 20
    with open(out / 'map.csv', encoding='utf-8', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == len(points) and tuple(rows[0]) == COLUMNS
    assert float(rows[7]['min_re_z']) == pytest.approx(points[7]['min_re_z'], rel=1e-12)
    for name in ('map_dob_on.png', 'map_dob_off.png'):
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('arguments, message', [
    (['--kpi-count', '1'], '--kpi-count 1: must be >= 2'),
    (['--kpi-range', '10', '1'], '--kpi-range 10 1: must be 0 < low < high'),
    (['--kdi-range', '1', '1e6'], '--kdi-range high = 1e+06 N*m*s/rad is out of range'),
    (['--band', '0', '100'], '--band 0 100: must be 0 < low < high'),
    (['--band-points', '1'], '--band-points 1: must be >= 2'),
    (['--kdi-count', 'many'], "argument --kdi-count: invalid int value: 'many'"),
    (['--dob', 'maybe'], "argument --dob: invalid choice: 'maybe'"),
    (['--params-file', 'no_such.yaml'], "parameter file 'no_such.yaml' does not exist"),
])
def test_sea_map_refuses_bad_arguments_and_writes_nothing(tmp_path, capsys, arguments, message):
    out = tmp_path / 'map'
    argv = ['--params-file', CONFIG, '--output-dir', str(out), *SMALL, *arguments]
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('sea_map: error: ') and message in err, err
    assert not out.exists()


def _exit_code(argv):
    """sea_map's return value, or the code of argparse's exit."""
    try:
        return sea_map(argv)
    except SystemExit as end:
        return end.code


# -- the map and the controller's refusal ---------------------------------------------------------

def _map_picks():
    """(Kpi, Kdi, dob, accepted-by-the-map) for each verdict pair found in both DOB cases."""
    picks = []
    for dob in (True, False):
        kpi, kdi, result, found = _grid_points(dob)
        for (continuous, discrete), indices in sorted(found.items()):
            for n in indices[:2]:
                picks.append((float(kpi[n]), float(kdi[n]), dob,
                              continuous != sm.UNSTABLE and discrete != sm.UNSTABLE))
    return picks


def test_the_controller_check_refuses_exactly_the_unstable_map_points():
    picks = _map_picks()
    kinds = {accepted for *_, accepted in picks}
    assert kinds == {True, False}
    for kpi, kdi, dob, accepted in picks:
        values = dict(FILE_VALUES, Kpi=kpi, Kdi=kdi, dob_enabled=dob)
        if accepted:
            check_controller_values(values)
        else:
            with pytest.raises(ValueError, match='unstable'):
                check_controller_values(values)


@pytest.mark.process
def test_the_controller_node_accepts_and_refuses_as_the_map_says(tmp_path):
    # One point per kind: marginal (transparency), stable, unstable in continuous time with
    # the DOB, and stable in continuous time but unstable when sampled.
    wanted = {}
    for dob in (True, False):
        kpi, kdi, result, found = _grid_points(dob)
        for key, indices in found.items():
            n = indices[len(indices) // 2]
            wanted.setdefault(key, (float(kpi[n]), float(kdi[n]), dob))
    points = [wanted[(sm.MARGINAL, sm.MARGINAL)], wanted[(sm.STABLE, sm.STABLE)],
              wanted[(sm.UNSTABLE, sm.UNSTABLE)], wanted[(sm.STABLE, sm.UNSTABLE)]]
    with client_node() as tn, controller_process(tmp_path, 'controller') as controller:
        params = Parameters(tn, '/sea_control_node')
        outcomes = [params.set_atomically(Kpi=kpi, Kdi=kdi, dob_enabled=dob)
                    for kpi, kdi, dob in points]
        last = params.get('Kpi', 'Kdi', 'dob_enabled')
        code = controller.stop()
    assert code == 0, controller.output()
    assert [o.successful for o in outcomes] == [True, True, False, False], \
        [(p, o.reason) for p, o in zip(points, outcomes)]
    assert 'unstable for the nominal plant: pole at s = ' in outcomes[2].reason
    assert 'unstable at 5000 Hz' in outcomes[3].reason
    assert last == [points[1][0], points[1][1], points[1][2]]

