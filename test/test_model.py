"""The analytic model: eqs. (4)-(15) against the paper's numbers and against statics."""

import math
import types

import control
import numpy as np
import pytest

from sea_core.fig5 import PAPER_RISE_TIMES, STEP, fig5_cases
from sea_core.model import (ClosedLoopModel, desired_reference_response, dob_filter,
                            frequency_response, kdt_for_damping, plant_transfer_functions,
                            step_metrics, torque_loop_damping)
from sea_core.params import ControllerConfig, PlantParameters

PLANT = PlantParameters()
FINE = np.arange(0.0, 1.5, 1e-5)   # [s]: fine enough that sampling moves no rise time


@pytest.mark.parametrize('case', fig5_cases(ControllerConfig()), ids=lambda c: c.name)
def test_fig5_rise_times_within_3_percent(case):
    if case.config is None:
        system = desired_reference_response(PLANT.JL, 100.0, 7.36)
    else:
        system = ClosedLoopModel(PLANT, case.config, dob=case.dob).reference_response()
    rise = step_metrics(system, STEP, FINE).rise_time
    paper = PAPER_RISE_TIMES[case.name]
    assert rise == pytest.approx(paper, rel=0.03), f'{case.name}: {rise:.4f} s vs {paper} s'


def test_fig5_high_gain_case_keeps_torque_loop_damping():
    base = ControllerConfig()
    zeta = torque_loop_damping(base.nominal, 1.0, 0.0143)
    assert 0.9 < zeta < 1.0  # the paper calls Table I's torque gains critically damped
    kdt = kdt_for_damping(base.nominal, 5.0, zeta)
    assert torque_loop_damping(base.nominal, 5.0, kdt) == pytest.approx(zeta, rel=1e-12)
    assert kdt > 0.0143


@pytest.mark.parametrize('dob', [False, True])
@pytest.mark.parametrize('filters', [False, True])
def test_static_gains_match_statics(dob, filters):
    cfg = ControllerConfig(Kpi=1000.0, Kdi=23.27)
    model = ClosedLoopModel(PLANT, cfg, dob=dob, derivative_filters=filters)
    assert model.stability() == ('stable', None)
    # A stiffness Kpi at DC: theta_L / tau_ext -> 1/Kpi, theta_L / theta_ref -> 1.
    assert control.dcgain(model.external_torque_response()) == pytest.approx(1.0 / 1000.0,
                                                                              rel=1e-9)
    assert control.dcgain(model.reference_response()) == pytest.approx(1.0, rel=1e-9)


def test_identity_vw_minus_ux_equals_u():
    blocks = plant_transfer_functions(PLANT)
    s = 1j * np.logspace(-1, 4, 50)
    u, v, w, x = (np.polyval(blocks[n][0], s) / np.polyval(blocks[n][1], s) for n in 'UVWX')
    assert np.allclose(v * w - u * x, u, rtol=1e-9)


def test_paper_equation_15_by_plain_transfer_function_algebra():
    """Build (15) literally from the blocks with python-control and compare frequency by
    frequency (no poles compared: the literal product carries cancelling factors)."""
    cfg = ControllerConfig()
    b = plant_transfer_functions(PLANT)
    U, W = (control.tf(*b[n]) for n in 'UW')
    from sea_core.model import pn_inverse
    num_p, den_p = pn_inverse(cfg.nominal, cfg.Kpt, cfg.Kdt)
    Q = control.tf(*dob_filter(cfg.wq))
    PQ = control.tf(np.polymul(num_p, Q.num[0][0]), np.polymul(den_p, Q.den[0][0]))
    s = control.tf('s')
    I = cfg.Kdi * s + cfg.Kpi
    T = cfg.Kdt * s + cfg.Kpt
    beta = cfg.feedforward + T
    alpha = 1 - Q
    omega = np.logspace(-1, 3.5, 60)
    # Evaluate every block at s = j omega and combine there: (15) as printed.
    ev = {name: frequency_response(sys, omega) for name, sys in
          dict(U=U, W=W, PQ=PQ, I=I, beta=beta, alpha=alpha, T=T).items()}
    literal = (ev['U'] * ev['I'] * ev['beta']) / (
        (ev['PQ'] * ev['W'] + ev['U'] * ev['I']) * ev['beta'] + (ev['T'] * ev['W'] + 1)
        * ev['alpha'])
    ours = frequency_response(ClosedLoopModel(PLANT, cfg, dob=True).reference_response(), omega)
    assert np.allclose(ours, literal, rtol=1e-8)


def test_marginal_when_nothing_holds_the_load():
    model = ClosedLoopModel(PLANT, ControllerConfig(Kpi=0.0, Kdi=0.0), dob=True)
    verdict, pole = model.stability()
    assert verdict == 'marginal'
    assert abs(pole) < 1e-6


def test_unstable_gains_are_found():
    # A stiff impedance with no damping on a high torque gain: the loop goes unstable.
    model = ClosedLoopModel(PLANT, ControllerConfig(Kpi=20000.0, Kdi=0.0, Kpt=100.0, Kdt=0.0),
                            dob=True)
    verdict, pole = model.stability()
    assert verdict == 'unstable'
    assert pole.real > 0


def test_poles_agree_with_state_space_interconnection():
    """Second route for the poles: python-control interconnect of proper blocks (filtered
    derivatives), as the numerics note recommends."""
    cfg = ControllerConfig()
    model = ClosedLoopModel(PLANT, cfg, dob=True, derivative_filters=True)
    wf = 2 * math.pi * cfg.derivative_cutoff_hz
    from sea_core.plant import state_space
    from sea_core.model import pn_inverse
    a, b, c = state_space(PLANT)
    plant = control.ss(a, b[:, :2], c, 0, inputs=['i', 'tau_ext'], outputs=['thL', 'tauk'],
                       name='plant')
    s = control.tf('s')
    der = wf * s / (s + wf)
    imp = control.tf2ss(cfg.Kpi + cfg.Kdi * der, inputs='e', outputs='tau_imp', name='imp')
    torque = control.tf2ss(cfg.Kpt + cfg.Kdt * der, inputs='et', outputs='i_fb', name='T')
    num_p, den_p = pn_inverse(cfg.nominal, cfg.Kpt, cfg.Kdt)
    q = control.tf(*dob_filter(cfg.wq))
    pq = control.tf2ss(control.tf(num_p, den_p) * q, inputs='tauk', outputs='pq', name='pq')
    qd = control.tf2ss(q, inputs='tau_d', outputs='q_tau_d', name='q')
    sums = [
        control.summing_junction(['thref', '-thL'], 'e', name='s_e'),
        # tau_d = tau_imp - (pq - q_tau_d)
        control.summing_junction(['tau_imp', '-pq', 'q_tau_d'], 'tau_d', name='s_d'),
        control.summing_junction(['tau_d', '-tauk'], 'et', name='s_t'),
        control.summing_junction(['i_fb', 'i_ff'], 'i', name='s_i'),
    ]
    ff = control.tf2ss(control.tf(cfg.feedforward, 1), inputs='tau_d', outputs='i_ff',
                       name='ff')
    loop = control.interconnect([plant, imp, torque, pq, qd, ff] + sums,
                                inputs=['thref', 'tau_ext'], outputs=['thL'])
    ss_poles = np.sort_complex(loop.poles())
    # Pn^-1 Q and Q realised apart carry Q's denominator twice: the copy is a hidden mode
    # that stays at Q's poles. The input-output poles are the rest.
    hidden = np.roots(dob_filter(cfg.wq)[1])
    expected = np.sort_complex(np.concatenate([model.poles(), hidden]))
    assert len(ss_poles) == len(expected)
    assert np.allclose(ss_poles, expected, rtol=1e-5, atol=1e-6)


def test_jl_irrelevant_to_pn_inverse_and_fixed_output_limit():
    """W(s) of eq. (6) tends to the fixed-output plant as J_L grows (used by the Pn test)."""
    p = types.SimpleNamespace(**{**PLANT.__dict__, 'JL': 1e12})
    b = plant_transfer_functions(p)
    s = 1j * np.logspace(0, 3, 20)
    w = np.polyval(b['W'][0], s) / np.polyval(b['W'][1], s)
    fixed = PLANT.N * PLANT.kt * PLANT.k / (PLANT.N ** 2 * PLANT.Jm * s ** 2
                                            + PLANT.N ** 2 * PLANT.bm * s + PLANT.k)
    assert np.allclose(w, fixed, rtol=1e-6)


@pytest.mark.parametrize('dob', [False, True], ids=['no DOB', 'DOB'])
def test_discrete_loop_is_the_controller_as_implemented(dob):
    """discrete_loop() (python-control interconnect) and simulate() (controller + plant
    stepping) share only the block definitions: their step responses agree to rounding."""
    from sea_core.model import discrete_loop
    from sea_core.closed_loop import simulate
    cfg = ControllerConfig(dob_enabled=dob, current_limit=1e5)
    run = simulate(PLANT, cfg, 0.5, theta_ref=STEP)
    u = np.vstack([np.full_like(run.time, STEP), np.zeros_like(run.time)])
    _, y = control.forced_response(discrete_loop(PLANT, cfg), run.time, u)
    assert np.max(np.abs(y - run.theta_L)) < 1e-9 * STEP


@pytest.mark.parametrize('change, continuous, discrete', [
    (dict(), 'stable', 'stable'),
    (dict(Kpt=1000.0), 'stable', 'unstable'),     # sampling alone destabilises it
    (dict(wq=15000.0), 'stable', 'unstable'),
    (dict(Kpi=20000.0), 'unstable', 'unstable'),
    (dict(Kpi=0.0, Kdi=0.0), 'marginal', 'marginal'),
])
def test_discrete_stability_sees_what_sampling_does(change, continuous, discrete):
    from sea_core.model import discrete_stability
    cfg = ControllerConfig().replace(**change)
    assert ClosedLoopModel(PLANT, cfg, derivative_filters=True).stability()[0] == continuous
    verdict, pole = discrete_stability(PLANT, cfg)
    assert verdict == discrete
    if verdict == 'unstable':
        assert abs(pole) > 1.0
