"""The discrete controller of Fig. 4 closed around the plant, against the model and the spec."""

import copy
import math
import subprocess
import sys
import types

import control
import numpy as np
import pytest
import scipy.signal

from sea_core.controller import ControllerDesign, DobImpedanceController
from sea_core.filters import DiscreteFilter
from sea_core.model import ClosedLoopModel, dob_filter, plant_transfer_functions, pn_inverse
from sea_core.params import ControllerConfig, PlantParameters
from sea_core.closed_loop import simulate, step_signal

PLANT = PlantParameters()
STEP = 0.05  # [rad]
# The linear model has no current limit; a 0.05 rad step through 250 Hz derivative filters
# asks for ~10 kA during a few ticks, so the limit is lifted for the comparisons.
NO_LIMIT = 1.0e5  # [A]


@pytest.mark.parametrize('dob', [False, True], ids=['no DOB', 'DOB'])
def test_discrete_loop_matches_model_15_with_filters(dob):
    cfg = ControllerConfig(dob_enabled=dob, current_limit=NO_LIMIT)
    run = simulate(PLANT, cfg, 1.0, theta_ref=STEP)
    model = ClosedLoopModel(PLANT, cfg, derivative_filters=True).reference_response()
    _, y = control.step_response(model, run.time)
    error = np.max(np.abs(run.theta_L - STEP * y))
    assert not run.saturated.any()
    assert error < 0.02 * STEP, f'max deviation {100 * error / STEP:.2f} % of the step'


@pytest.mark.parametrize('dob', [False, True], ids=['no DOB', 'DOB'])
def test_derivative_filters_alone_move_the_step_response(dob):
    """The paper omits the 250 Hz filters; the discrete loop (which has them) is measurably
    closer to the model that carries them: the option is not cosmetic."""
    cfg = ControllerConfig(dob_enabled=dob, current_limit=NO_LIMIT)
    run = simulate(PLANT, cfg, 1.0, theta_ref=STEP)
    deviations = []
    for filters in (False, True):
        tf = ClosedLoopModel(PLANT, cfg, derivative_filters=filters).reference_response()
        _, y = control.step_response(tf, run.time)
        deviations.append(np.max(np.abs(run.theta_L - STEP * y)) / STEP)
    assert 0.015 < deviations[0] < 0.04       # about 2.5 % of the step without them
    assert deviations[1] < 0.25 * deviations[0]


@pytest.mark.parametrize('dob', [False, True], ids=['no DOB', 'DOB'])
def test_external_torque_step_settles_at_one_over_kpi(dob):
    cfg = ControllerConfig(Kpi=1000.0, Kdi=23.27, dob_enabled=dob)
    run = simulate(PLANT, cfg, 1.5, tau_ext=lambda t: step_signal(t, 4.5, 0.1))
    tail = run.theta_L[run.time > 1.2]
    assert np.allclose(tail, 4.5 / 1000.0, rtol=1e-3), tail[-1]
    # and the transient follows eq. (14) with the filters
    model = ClosedLoopModel(PLANT, cfg, derivative_filters=True).external_torque_response()
    _, y, = control.forced_response(model, run.time, run.tau_ext)[:2]
    assert np.max(np.abs(run.theta_L - y)) < 0.02 * 4.5 / 1000.0


def test_dob_removes_steady_state_error_of_motor_friction():
    """A constant torque on the motor shaft (friction-like) leaves a deflection error without
    the DOB; with it the error is gone: the DOB enforces the nominal plant."""
    errors = {}
    for dob in (False, True):
        cfg = ControllerConfig(Kpi=1000.0, Kdi=23.27, dob_enabled=dob)
        run = simulate(PLANT, cfg, 1.5, tau_ext=4.5, motor_disturbance=-0.02)
        errors[dob] = abs(run.theta_L[-1] - 4.5 / 1000.0)
    assert errors[False] > 1e-4
    assert errors[True] < 0.01 * errors[False]


def test_pn_inverse_as_implemented_inverts_the_fixed_output_torque_loop():
    cfg = ControllerConfig()
    ctrl = DobImpedanceController(cfg)
    dt = cfg.period
    omega = np.logspace(0, math.log10(5.0 * cfg.wq), 40)   # well past the DOB's band
    z = np.exp(1j * omega * dt)

    def response(f: DiscreteFilter):
        return np.polyval(f.b[::-1], 1 / z) / np.polyval(f.a[::-1], 1 / z)

    pn_inv_q, q, _ = ctrl.design.observer
    implemented = response(pn_inv_q) / response(q)
    # The fixed-output plant: W(s) of eq. (6) with J_L -> infinity, evaluated numerically.
    fixed = types.SimpleNamespace(**{**cfg.nominal.__dict__, 'JL': 1e12})
    n_w, d_w = plant_transfer_functions(fixed)['W']
    s = 1j * omega
    P = np.polyval(n_w, s) / np.polyval(d_w, s)
    T = cfg.Kpt + cfg.Kdt * s          # eq. (8)
    Pn = P * (cfg.feedforward + T) / (1 + P * T)   # tau_k / tau_d of Fig. 4's torque loop
    # The continuous Pn^-1 the controller discretizes is the exact inverse ...
    num, den = pn_inverse(cfg.nominal, cfg.Kpt, cfg.Kdt)
    assert np.allclose(np.polyval(num, s) / np.polyval(den, s) * Pn, 1.0, rtol=1e-9, atol=0)
    # ... and the discrete filters are, to Tustin's frequency warping (0.5 % at 5 wq).
    assert np.allclose(implemented * Pn, 1.0, rtol=5e-3, atol=0)


def _settled_run(start_on: bool, disturbance: float):
    cfg = ControllerConfig(dob_enabled=start_on)
    ramp = lambda t: STEP * np.clip(t / 0.5, 0.0, 1.0)   # noqa: E731, no saturation
    return cfg, simulate(PLANT, cfg, 3.0, theta_ref=ramp, motor_disturbance=disturbance,
                         dob_switches=[(2.0, not start_on)])


@pytest.mark.parametrize('start_on', [False, True], ids=['enable', 'disable'])
def test_dob_switch_is_bumpless(start_on):
    cfg, run = _settled_run(start_on, disturbance=-0.05)
    switch = int(round(2.0 / cfg.period))
    steps = np.abs(np.diff(run.current))
    assert not run.saturated.any()
    # Settled before the switch, then every tick-to-tick change below 1 % of the limit.
    assert steps[switch - 100:switch - 1].max() < 1e-4 * cfg.current_limit
    assert steps[switch - 1:].max() < 0.01 * cfg.current_limit
    estimate = run.d_hat
    assert run.dob_enabled[switch] != start_on
    if start_on:   # disabling: the estimate fades over a few 1/wq, not at once
        assert abs(estimate[switch - 1]) > 0.1
        assert abs(estimate[switch]) > 0.9 * abs(estimate[switch - 1])
        fade_ticks = int(round(10.0 / cfg.wq / cfg.period))
        assert abs(estimate[switch + fade_ticks]) < 0.01 * abs(estimate[switch - 1])
    else:          # enabling: from a zero estimate, growing in with Q
        assert abs(estimate[switch]) < 1e-3 * abs(estimate[-1])
        assert abs(estimate[-1]) > 0.1


def test_dob_toggle_while_fading_stays_bumpless():
    cfg = ControllerConfig(dob_enabled=True)
    switches = [(2.0, False), (2.004, True), (2.010, False), (2.011, True)]
    run = simulate(PLANT, cfg, 2.5, theta_ref=lambda t: STEP * np.clip(t / 0.5, 0, 1),
                   motor_disturbance=-0.05, dob_switches=switches)
    assert np.abs(np.diff(run.current))[int(1.9 / cfg.period):].max() < 0.01 * cfg.current_limit


@pytest.mark.parametrize('dob', [False, True], ids=['no DOB', 'DOB'])
def test_current_limit_and_no_windup(dob):
    cfg = ControllerConfig(dob_enabled=dob, current_limit=2.0)
    # Ask for far more torque than 2 A gives for 0.5 s, then nothing.
    ref = lambda t: np.where((t > 0.05) & (t < 0.55), 1.0, 0.0)   # noqa: E731
    run = simulate(PLANT, cfg, 1.5, theta_ref=ref)
    assert np.all(np.abs(run.current) <= cfg.current_limit)
    during = (run.time > 0.1) & (run.time < 0.55)
    assert run.saturated[during].all()
    assert np.max(np.abs(run.tau_imp[during])) > 90.0   # [N*m] asked for
    # The DOB sees tau_k lag tau_d for half a second. Fed the unrealisable command, its
    # estimate would integrate ~90 N*m of error; fed the realised one, it stays within the
    # torque the limited current can make.
    reachable = cfg.current_limit * PLANT.N * PLANT.kt   # [N*m]
    assert np.max(np.abs(run.d_hat)) < reachable
    assert np.max(np.abs(run.tau_d)) < reachable
    # Released, it comes back to rest, out of saturation.
    assert not run.saturated[run.time > 1.3].any()
    assert abs(run.theta_L[-1]) < 0.05 * np.max(np.abs(run.theta_L))


def test_discrete_filter_matches_lfilter_and_primes_at_steady_state():
    b, a = scipy.signal.cont2discrete(((1.0,), tuple(dob_filter(188.5)[1])), 2e-4,
                                      method='bilinear')[:2]
    b, a = np.squeeze(b), np.squeeze(a)
    f = DiscreteFilter(b, a)
    u = np.random.default_rng(0).normal(size=500)
    ours = [f.advance(x) for x in u]
    assert np.allclose(ours, scipy.signal.lfilter(b, a, u), rtol=1e-12, atol=1e-12)
    f.prime(3.0)
    dc_gain = sum(f.b) / sum(f.a)
    assert f.output(3.0) == pytest.approx(3.0 * dc_gain)
    assert all(f.advance(3.0) == pytest.approx(3.0 * dc_gain) for _ in range(10))


def test_prime_takes_over_without_kick():
    cfg = ControllerConfig()
    fresh = DobImpedanceController(cfg).step(0.0, 0.0, theta_ref=STEP)
    primed_ctrl = DobImpedanceController(cfg)
    primed_ctrl.prime(0.0, 0.0, theta_ref=STEP)
    primed = primed_ctrl.step(0.0, 0.0, theta_ref=STEP)
    assert fresh.saturated and abs(fresh.current) == cfg.current_limit
    assert abs(primed.impedance_torque - cfg.Kpi * STEP) < 1e-9


@pytest.mark.parametrize('change', [dict(Kpt=2.0, Kdt=0.02), dict(wq=300.0),
                                    dict(derivative_cutoff_hz=400.0), dict(Kpi=150.0)],
                         ids=lambda c: ','.join(c))
def test_reconfigure_keeps_the_dob_estimate_continuous(change):
    cfg = ControllerConfig()
    ctrl = DobImpedanceController(cfg)
    sea = __import__('sea_core.plant', fromlist=['SeaPlant']).SeaPlant(PLANT, cfg.period)
    x = np.zeros(4)
    estimates = []
    for n in range(15000):
        if n == 10000:
            ctrl.reconfigure(cfg.replace(**change))
        theta, tau = sea.measure(x)
        out = ctrl.step(theta, tau, theta_ref=STEP * min(n / 2500, 1.0))
        estimates.append(out.disturbance_estimate)
        x = sea.step(x, out.current, motor_disturbance=-0.05)
    estimates = np.array(estimates)
    jump = abs(estimates[10000] - estimates[9999])
    assert abs(estimates[9999]) > 0.3
    assert jump < 0.01 * abs(estimates[9999])
    # The estimate settles on the motor disturbance seen through the torque loop's DC gain:
    # d = N tau_dm / (1 + N kt Kpt) [N*m].
    kpt = change.get('Kpt', cfg.Kpt)
    expected = -0.05 * PLANT.N / (1.0 + PLANT.N * PLANT.kt * kpt)
    assert estimates[-1] == pytest.approx(expected, rel=1e-3)


def test_reconfigure_refuses_a_new_rate():
    ctrl = DobImpedanceController(ControllerConfig())
    with pytest.raises(ValueError, match='control_rate_hz = 1000 Hz cannot change at runtime'):
        ctrl.reconfigure(ControllerConfig(control_rate_hz=1000.0))


@pytest.mark.process
def test_the_loop_controller_does_not_load_python_control():
    # The controller that runs in the loop needs numpy and scipy only (sea_core.design).
    code = ('import sys, sea_core.controller, sea_core.controller_bank; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] == "control"))')
    loaded = subprocess.run([sys.executable, '-c', code], check=True, capture_output=True,
                            text=True).stdout.strip()
    assert loaded == '[]'


def _run_with_change(ctrl, change_at, change, ticks=6000):
    sea = __import__('sea_core.plant', fromlist=['SeaPlant']).SeaPlant(PLANT, ctrl.config.period)
    x = np.zeros(4)
    outputs = []
    for n in range(ticks):
        if n == change_at:
            change(ctrl)
        theta, tau = sea.measure(x)
        out = ctrl.step(theta, tau, theta_ref=STEP * min(n / 2500, 1.0), tau_ff=0.1)
        outputs.append(out)
        x = sea.step(x, out.current, motor_disturbance=-0.05)
    return outputs


def test_a_gain_change_swaps_the_gains_and_keeps_every_filter():
    cfg = ControllerConfig(dob_enabled=True)
    new = cfg.replace(Kpi=150.0, Kdi=3.0, current_limit=20.0)
    ctrl = DobImpedanceController(cfg)
    before = ctrl.design
    kept = {}

    def change(c):
        # The reference: what reconfigure did before a gain change was short (the config
        # swapped, every filter carried on), on a copy of the controller at this tick.
        kept['old_path'] = copy.deepcopy(c)
        kept['old_path'].config = new
        c.reconfigure(c.config.replace(Kpi=150.0, Kdi=3.0))
        c.reconfigure(c.config.replace(current_limit=20.0))

    got = _run_with_change(ctrl, 3000, change)
    assert ctrl.config == new
    assert ctrl.design.derivative is before.derivative
    assert ctrl.design.observer is before.observer
    reference = kept['old_path']
    sea = __import__('sea_core.plant', fromlist=['SeaPlant']).SeaPlant(PLANT, cfg.period)
    # Carry the reference through the same inputs as the changed controller saw.
    x = np.zeros(4)
    for n in range(6000):
        theta, tau = sea.measure(x)
        out = got[n]
        if n >= 3000:
            assert reference.step(theta, tau, theta_ref=STEP * min(n / 2500, 1.0),
                                  tau_ff=0.1) == out, n
        x = sea.step(x, out.current, motor_disturbance=-0.05)
    assert got[3000].impedance_torque != got[2999].impedance_torque


@pytest.mark.parametrize('change, rebuilt', [
    (dict(Kpi=10.0, Kdi=1.0), ()), (dict(current_limit=3.0), ()), (dict(dob_enabled=False), ()),
    (dict(wq=300.0), ('observer',)), (dict(Kdt=0.0), ('observer',)),
    (dict(nominal=PlantParameters(k=300.0)), ('observer',)),
    (dict(derivative_cutoff_hz=100.0), ('derivative',))])
def test_design_updated_rediscretizes_only_what_the_change_enters(change, rebuilt):
    old = ControllerDesign.of(ControllerConfig())
    new = old.updated(old.config.replace(**change))
    fresh = ControllerDesign.of(new.config)
    for group in ('derivative', 'observer'):
        assert (getattr(new, group) is not getattr(old, group)) == (group in rebuilt), group
        assert getattr(new, group) == getattr(fresh, group), group
    assert (new.slope, new.q_gap) == (fresh.slope, fresh.q_gap)


def test_dob_enabled_is_one_state_the_config_and_the_switch():
    cfg = ControllerConfig(dob_enabled=False)
    ctrl = DobImpedanceController(cfg)
    ctrl.reconfigure(cfg.replace(dob_enabled=True))
    assert ctrl.dob_enabled and ctrl.config.dob_enabled
    assert ctrl.step(0.0, 1.0).dob_enabled
    ctrl.set_dob_enabled(False)
    assert not ctrl.dob_enabled and not ctrl.config.dob_enabled
    assert not ctrl.step(0.0, 1.0).dob_enabled
