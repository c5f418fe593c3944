"""ControllerBank (N joints, vectorized) against N single-joint DobImpedanceControllers.

The criterion: every output of the bank equals the single controller's to 1e-12
relative. Values that pass through 0 (the estimate with the DOB off, the position error at a
crossing) have no meaningful relative error, so the bound has an absolute floor: 1e-12 times
the peak magnitude of that signal on that joint over the run.
"""

import math

import numpy as np
import pytest

from sea_core.controller import DobImpedanceController
from sea_core.controller_bank import BANK_FILTERS, ControllerBank
from sea_core.params import CONTROLLER_TABLE, ControllerConfig, PlantParameters, SeaParameterError

# Some random sets (Kdt ~ 1e-5 beside Kpt ~ 300: Pn^-1 with a pole near 1e7 rad/s, far past
# Nyquist) make scipy's bilinear transform warn of an ill-conditioned solve. Bank and single
# controller share those coefficients (ControllerDesign), so their equality stands.
pytestmark = pytest.mark.filterwarnings('ignore::scipy.linalg.LinAlgWarning')

RTOL = 1e-12
FLOATS = ('current', 'current_unlimited', 'position_error', 'impedance_torque',
          'disturbance_estimate', 'torque_command')
FLAGS = ('saturated', 'dob_enabled')
RANGES = {spec.name: (spec.low, spec.high) for spec in CONTROLLER_TABLE}
#: Nominal plants: Table I, a small servo, a large joint (all inside PLANT_TABLE's ranges).
PLANTS = (PlantParameters(),
          PlantParameters(Jm=1.0e-5, bm=1.0e-4, JL=0.01, k=200.0, kt=0.02, N=50.0),
          PlantParameters(Jm=5.0e-4, bm=0.02, JL=2.0, bL=0.5, k=2.0e4, kt=0.1, N=160.0))
TICKS = 3000


def _log_uniform(rng, low, high, zero_chance=0.0):
    if rng.random() < zero_chance:
        return 0.0
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


def _random_plant(rng):
    if rng.random() < 0.6:
        return PLANTS[rng.integers(len(PLANTS))]
    base = PlantParameters()
    scale = {name: math.exp(rng.uniform(math.log(0.3), math.log(3.0)))
             for name in ('Jm', 'bm', 'k', 'kt', 'N')}
    return base.replace(**{name: getattr(base, name) * f for name, f in scale.items()})


def _random_config(rng, rate, small_limit):
    """Gains and cutoffs drawn over (most of) CONTROLLER_TABLE's ranges, log-uniform."""
    return ControllerConfig(
        Kpi=_log_uniform(rng, 1.0, RANGES['Kpi'][1], 0.1),
        Kdi=_log_uniform(rng, 1e-2, RANGES['Kdi'][1], 0.1),
        Kpt=_log_uniform(rng, 1e-2, RANGES['Kpt'][1], 0.1),
        # Kdt = 0 makes Pn^-1 Q of order 2: the padded case.
        Kdt=_log_uniform(rng, 1e-5, RANGES['Kdt'][1], 0.25),
        wq=_log_uniform(rng, RANGES['wq'][0], 0.9 * math.pi * rate),
        derivative_cutoff_hz=_log_uniform(rng, RANGES['derivative_cutoff_hz'][0], 0.45 * rate),
        current_limit=_log_uniform(rng, 0.5, 5.0) if small_limit else
        _log_uniform(rng, 50.0, RANGES['current_limit'][1]),
        dob_enabled=bool(rng.random() < 0.7), control_rate_hz=rate, nominal=_random_plant(rng))


def _smooth(rng, ticks, period, amplitude):
    """A sum of three sines of random frequency (0.2-30 Hz) and phase, plus a little noise."""
    t = np.arange(ticks) * period
    signal = sum(amplitude * rng.uniform(0.2, 1.0) *
                 np.sin(2 * np.pi * rng.uniform(0.2, 30.0) * t + rng.uniform(0, 2 * np.pi))
                 for _ in range(3))
    return signal + 1e-3 * amplitude * rng.normal(size=ticks)


def _piecewise(rng, ticks, amplitude, hold=400):
    """Steps of random height held for about ``hold`` ticks (zero half of the time)."""
    values = np.where(rng.random(ticks // hold + 1) < 0.5, 0.0,
                      amplitude * rng.uniform(-1, 1, ticks // hold + 1))
    return np.repeat(values, hold)[:ticks]


def _events(rng, n, ticks, rate):
    """(tick, kind, joint(s), argument): a fixed skeleton for every joint plus random extras."""
    events = []
    for j in range(n):
        events += [(300 + j, 'toggle', j, None), (305 + 2 * j, 'toggle', j, None),  # mid-fade
                   (900 + j, 'toggle', j, None),
                   (1200, 'reconfigure', j, _random_config(rng, rate, j % 2 == 0)),
                   (1800 + j, 'gains', j, (_log_uniform(rng, 1.0, 1e4),
                                           _log_uniform(rng, 1e-2, 1e3))),
                   # A node's re-start of one joint after a sensor fault: reset, then prime.
                   (1500 + 3 * j, 'reset', j, None), (1500 + 3 * j, 'prime', j, None),
                   (2200, 'prime', j, None)]
    for _ in range(6 * n):
        tick, j = int(rng.integers(1, ticks)), int(rng.integers(n))
        kind = rng.choice(['toggle', 'reconfigure', 'partial', 'gains', 'prime'])
        argument = None
        if kind == 'reconfigure':
            argument = _random_config(rng, rate, rng.random() < 0.5)
        elif kind == 'partial':
            # Only some filters rebuilt: the cutoff, or the observer (wq, Kdt 0 <-> not 0).
            argument = (dict(derivative_cutoff_hz=_log_uniform(rng, 1.0, 0.45 * rate))
                        if rng.random() < 0.5 else
                        dict(wq=_log_uniform(rng, 1.0, 0.9 * math.pi * rate),
                             Kdt=_log_uniform(rng, 1e-4, 1.0, 0.5)))
        elif kind == 'gains':
            argument = (_log_uniform(rng, 1.0, 1e4), _log_uniform(rng, 1e-2, 1e3))
        events.append((tick, str(kind), j, argument))
    # Several joints reconfigured in one atomic batch.
    events.append((2500, 'batch', tuple(range(0, n, 2)),
                   {j: _random_config(rng, rate, j % 2 == 0) for j in range(0, n, 2)}))
    return sorted(events, key=lambda e: e[0])


def _apply(event, bank, singles, inputs):
    _, kind, j, argument = event
    if kind == 'toggle':
        enabled = not singles[j].dob_enabled
        bank.set_dob_enabled(j, enabled)
        singles[j].set_dob_enabled(enabled)
    elif kind == 'reconfigure':
        bank.reconfigure(j, argument)
        singles[j].reconfigure(argument)
    elif kind == 'partial':
        config = singles[j].config.replace(**argument)
        bank.reconfigure(j, config)
        singles[j].reconfigure(config)
    elif kind == 'gains':
        config = singles[j].config.replace(Kpi=argument[0], Kdi=argument[1])
        bank.reconfigure(j, config)
        singles[j].reconfigure(config)
    elif kind == 'prime':
        theta_L, tau_k, theta_ref, tau_ff = inputs
        bank.prime(theta_L, tau_k, theta_ref, tau_ff, joints=[j])
        singles[j].prime(theta_L[j], tau_k[j], theta_ref[j], tau_ff[j])
    elif kind == 'reset':
        bank.reset([j])
        fresh = DobImpedanceController(singles[j].config)
        fresh.set_dob_enabled(singles[j].dob_enabled)     # the switch stays as requested
        singles[j] = fresh
    elif kind == 'batch':
        bank.reconfigure_joints(argument)
        for index, config in argument.items():
            singles[index].reconfigure(config)


def _run(seed, n, ticks=TICKS, vectorized=None):
    """Bank and singles over the same inputs and events; outputs as (ticks, n) arrays."""
    rng = np.random.default_rng(seed)
    rate = float(rng.choice([1000.0, 5000.0, 10000.0]))
    configs = [_random_config(rng, rate, j % 2 == 0) for j in range(n)]
    bank = ControllerBank(configs, vectorized=vectorized)
    singles = [DobImpedanceController(c) for c in configs]
    period = 1.0 / rate
    theta_L = np.stack([_smooth(rng, ticks, period, 0.1) for _ in range(n)], axis=1)
    tau_k = np.stack([_smooth(rng, ticks, period, 30.0) for _ in range(n)], axis=1)
    theta_ref = np.stack([_piecewise(rng, ticks, 0.2) for _ in range(n)], axis=1)
    tau_ff = np.stack([_piecewise(rng, ticks, 5.0, 700) for _ in range(n)], axis=1)
    events = _events(rng, n, ticks, rate)
    got = {name: np.empty((ticks, n), dtype=bool if name in FLAGS else float)
           for name in FLOATS + FLAGS}
    want = {name: np.empty_like(values) for name, values in got.items()}
    fading = np.zeros((ticks, n), dtype=bool)
    e = 0
    for tick in range(ticks):
        inputs = (theta_L[tick], tau_k[tick], theta_ref[tick], tau_ff[tick])
        while e < len(events) and events[e][0] == tick:
            _apply(events[e], bank, singles, inputs)
            e += 1
        out = bank.step(*inputs[:3], tau_ff=inputs[3])
        for j, single in enumerate(singles):
            expected = single.step(*(x[j] for x in inputs[:3]), tau_ff=inputs[3][j])
            for name in FLOATS + FLAGS:
                want[name][tick, j] = getattr(expected, name)
        for name in FLOATS + FLAGS:
            got[name][tick] = getattr(out, name)
        fading[tick] = bank.fading
    return bank, singles, got, want, fading


def _assert_equal(got, want):
    for name in FLAGS:
        mismatch = np.argwhere(got[name] != want[name])
        assert mismatch.size == 0, f'{name} differs first at (tick, joint) {mismatch[0]}'
    for name in FLOATS:
        floor = RTOL * np.max(np.abs(want[name]), axis=0)   # per joint
        error = np.abs(got[name] - want[name])
        bad = np.argwhere(error > RTOL * np.abs(want[name]) + floor)
        assert bad.size == 0, (
            f'{name} differs first at (tick, joint) {bad[0]}: bank {got[name][tuple(bad[0])]!r}'
            f', single {want[name][tuple(bad[0])]!r}')


def _assert_same_state(bank, singles):
    """The bank's explicit state equals the single controllers', filter by filter.

    The state of a filter the single controller holds still (Pn^-1 Q and Q with the
    observer off, the fade copy when not fading) is dead until it is primed again; the bank
    advances it all the same, so only the live filters are compared (their coefficients
    all)."""
    for j, single in enumerate(singles):
        assert bank.dob_on[j] == single._dob_on and bank.fading[j] == single._fading
        assert bank.last_estimate[j] == pytest.approx(single._last_estimate, rel=RTOL,
                                                      abs=1e-300)
        live = {'d_error': True, 'd_torque': True, 'pn_inv_q': single._dob_on,
                'q': single._dob_on, 'fade': single._fading}
        for k, name in enumerate(BANK_FILTERS):
            f = getattr(single, '_' + name)
            order = len(f.state)
            np.testing.assert_array_equal(bank.b[k, j, :order + 1], f.b)
            np.testing.assert_array_equal(bank.a[k, j, :order + 1], f.a)
            if live[name]:
                np.testing.assert_allclose(bank.state[k, j, :order], f.state, rtol=RTOL,
                                           atol=1e-300, err_msg=f'joint {j} {name}')
            assert not bank.state[k, j, order:].any(), f'joint {j} {name}: padding not zero'


@pytest.mark.parametrize('seed', range(4))
def test_bank_equals_single_controllers(seed):
    bank, singles, got, want, fading = _run(seed, n=7)
    _assert_equal(got, want)
    _assert_same_state(bank, singles)
    # The run went through what it is meant to test.
    assert got['saturated'].any() and not got['saturated'].all()
    assert fading.any()
    assert (np.diff(fading.astype(int), axis=0) == -1).any()   # a fade ended or was taken back
    assert got['dob_enabled'].any() and not got['dob_enabled'].all()


def test_padded_pn_inverse_q_of_order_two_equals_the_single_controller():
    """Kdt = 0 beside Kdt > 0: Pn^-1 Q is of order 2 and 3 in one bank."""
    configs = [ControllerConfig(Kdt=0.0, current_limit=5.0), ControllerConfig(current_limit=5.0)]
    bank = ControllerBank(configs)
    pn_inv_q = BANK_FILTERS.index('pn_inv_q')
    assert bank.a[pn_inv_q, 0, 3] == 0.0 and bank.a[pn_inv_q, 1, 3] != 0.0
    singles = [DobImpedanceController(c) for c in configs]
    rng = np.random.default_rng(7)
    for tick in range(2000):
        theta, tau = 0.05 * np.sin(tick * 2e-3 + np.arange(2)), 20 * rng.normal(size=2)
        out = bank.step(theta, tau, 0.05)
        for j, single in enumerate(singles):
            assert out.joint(j) == single.step(theta[j], tau[j], 0.05), (tick, j)
    _assert_same_state(bank, singles)


@pytest.mark.parametrize('seed', range(3))
def test_one_joint_bank_on_arrays_equals_the_single_controller(seed):
    bank, singles, got, want, _ = _run(100 + seed, n=1, vectorized=True)
    assert bank.single is None
    _assert_equal(got, want)
    _assert_same_state(bank, singles)


@pytest.mark.parametrize('seed', range(3))
def test_one_joint_bank_ticks_its_single_controller_bit_for_bit(seed):
    """One joint by default: the bank's own DobImpedanceController ticks (every event of the
    run delegated to it), exactly as a separate one does."""
    bank, singles, got, want, _ = _run(100 + seed, n=1)
    assert isinstance(bank.single, DobImpedanceController)
    for name in FLOATS + FLAGS:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    mine, theirs = bank.single, singles[0]
    assert (mine._dob_on, mine._fading, mine._last_estimate, mine.config) == \
        (theirs._dob_on, theirs._fading, theirs._last_estimate, theirs.config)
    for name in BANK_FILTERS:
        f, g = getattr(mine, '_' + name), getattr(theirs, '_' + name)
        assert (f.b, f.a, f.state, f.last_input) == (g.b, g.a, g.state, g.last_input), name


def test_vectorized_false_needs_one_joint():
    _one_line_error(ValueError, 'needs one joint, not 2', ControllerBank,
                    [ControllerConfig()] * 2, vectorized=False)
    assert ControllerBank([ControllerConfig()] * 2).single is None


def test_outputs_are_fresh_arrays():
    bank = ControllerBank([ControllerConfig()] * 3)
    first = bank.step(np.zeros(3), np.ones(3), 0.05)
    kept = {name: getattr(first, name).copy() for name in first._fields}
    bank.step(np.full(3, 0.01), np.full(3, 2.0), 0.0)
    for name, values in kept.items():
        np.testing.assert_array_equal(getattr(first, name), values, err_msg=name)
    with pytest.raises(ValueError):
        bank.state[0, 0, 0] = 1.0


# -- bad input -------------------------------------------------------------------------------

def _one_line_error(error_type, match, call, *args, **kwargs):
    with pytest.raises(error_type, match=match) as info:
        call(*args, **kwargs)
    assert '\n' not in str(info.value), str(info.value)


@pytest.mark.parametrize('name', ['theta_L', 'tau_k', 'theta_ref', 'tau_ff'])
def test_step_refuses_arrays_of_the_wrong_length(name):
    bank = ControllerBank([ControllerConfig()] * 5)
    args = {'theta_L': np.zeros(5), 'tau_k': np.zeros(5), 'theta_ref': np.zeros(5),
            'tau_ff': np.zeros(5)}
    args[name] = np.arange(3.0)
    _one_line_error(ValueError, rf'{name} = \[0, 1, 2\] has shape \(3,\); expected .*'
                    r'one value per joint, shape \(5,\)', bank.step, **args)
    args[name] = np.zeros((5, 2))
    _one_line_error(ValueError, rf'{name} = .* has shape \(5, 2\)', bank.step, **args)


def test_a_reference_velocity_is_no_argument():
    # It enters no term: a call that still passes one fails instead of taking it for tau_ff.
    bank = ControllerBank([ControllerConfig()] * 2)
    with pytest.raises(TypeError):
        bank.step(np.zeros(2), np.zeros(2), 0.05, 0.0)
    with pytest.raises(TypeError):
        DobImpedanceController(ControllerConfig()).step(0.0, 0.0, 0.05, 0.0, 1.0)


def test_step_refuses_a_scalar_measurement_but_broadcasts_a_scalar_reference():
    bank = ControllerBank([ControllerConfig()] * 2)
    _one_line_error(ValueError, r'theta_L = 0 has shape \(\); expected one value per joint',
                    bank.step, 0.0, np.zeros(2))
    out = bank.step(np.zeros(2), np.zeros(2), 0.05, tau_ff=1.0)
    np.testing.assert_array_equal(out.position_error, [0.05, 0.05])


def test_step_refuses_values_that_are_not_numbers():
    bank = ControllerBank([ControllerConfig()] * 2)
    _one_line_error(ValueError, r"tau_k = \['a', 'b'\] must be numbers, one per joint \(2\)",
                    bank.step, np.zeros(2), ['a', 'b'])


def test_long_arrays_are_echoed_on_one_line():
    bank = ControllerBank([ControllerConfig()] * 2)
    _one_line_error(ValueError, r'theta_L = \[0, 1, 2, \.\.\., 997, 998, 999\] has shape \(1000,\)',
                    bank.step, np.arange(1000.0), np.zeros(2))


def test_rates_must_match():
    _one_line_error(SeaParameterError, "joint 2: control_rate_hz = 1000 Hz differs from joint "
                    "0's 5000 Hz; the bank ticks all joints at one rate", ControllerBank,
                    [ControllerConfig(), ControllerConfig(),
                     ControllerConfig(control_rate_hz=1000.0)])


def test_reconfigure_refuses_a_new_rate_and_applies_nothing():
    configs = (ControllerConfig(), ControllerConfig(Kpi=300.0))
    bank = ControllerBank(configs)
    good = ControllerConfig(Kpi=50.0)
    _one_line_error(SeaParameterError, 'joint 1: control_rate_hz = 1000 Hz cannot change at '
                    r'runtime \(running at 5000 Hz\)', bank.reconfigure_joints,
                    {0: good, 1: ControllerConfig(control_rate_hz=1000.0)})
    assert bank.configs == configs
    bank.reconfigure_joints({0: good})
    assert bank.configs == (good, configs[1])


@pytest.mark.parametrize('call', ['set_dob_enabled', 'reconfigure', 'prime'])
def test_joint_index_out_of_range(call):
    bank = ControllerBank([ControllerConfig()] * 3)
    args = {'set_dob_enabled': (3, True), 'reconfigure': (3, ControllerConfig())}.get(call)
    if call == 'prime':
        _one_line_error(SeaParameterError, r'joint index 3 is out of range for 3 joints '
                        r'\(0 to 2\)', bank.prime, np.zeros(3), np.zeros(3), joints=[0, 3])
    else:
        _one_line_error(SeaParameterError, r'joint index 3 is out of range for 3 joints '
                        r'\(0 to 2\)', getattr(bank, call), *args)
    _one_line_error(SeaParameterError, r"joint index 'hip' must be an integer",
                    bank.set_dob_enabled, 'hip', True)


def test_configs_must_be_controller_configs_and_not_empty():
    _one_line_error(SeaParameterError, 'at least one joint', ControllerBank, [])
    _one_line_error(SeaParameterError, r"joint 1: config = \{'Kpi': 1\.0\} must be a "
                    'ControllerConfig', ControllerBank, [ControllerConfig(), {'Kpi': 1.0}])
    bank = ControllerBank([ControllerConfig()])
    _one_line_error(SeaParameterError, 'joint 0: config = None must be a ControllerConfig',
                    bank.reconfigure, 0, None)


def test_a_bad_gain_is_refused_with_the_parameter_named():
    bank = ControllerBank([ControllerConfig()] * 2)
    # A gain change is a new config: refused where it is made, the parameter named ...
    _one_line_error(SeaParameterError, r'Kpi = -1\.0 is out of range', bank.configs[1].replace,
                    Kpi=-1.0)
    # ... and a batch with anything else applies none of its entries.
    _one_line_error(SeaParameterError, r"joint 1: config = \{'Kpi': -1\.0\} must be a "
                    'ControllerConfig', bank.reconfigure_joints,
                    {0: ControllerConfig(Kpi=10.0), 1: {'Kpi': -1.0}})
    assert bank.configs == (ControllerConfig(),) * 2


def test_dob_enabled_is_one_state_in_the_bank():
    configs = [ControllerConfig(dob_enabled=False)] * 2
    for vectorized in (None, True):
        bank = ControllerBank(configs[:1], vectorized=vectorized)
        bank.reconfigure(0, configs[0].replace(dob_enabled=True))
        assert bank.configs[0].dob_enabled and bank.dob_enabled[0]
        assert bank.step(np.zeros(1), np.ones(1)).dob_enabled[0]
        bank.set_dob_enabled(0, False)
        assert not bank.configs[0].dob_enabled and not bank.dob_enabled[0]
    bank = ControllerBank(configs)
    bank.reconfigure_joints({1: configs[1].replace(dob_enabled=True)})
    np.testing.assert_array_equal(bank.step(np.zeros(2), np.ones(2)).dob_enabled, [False, True])
    assert [c.dob_enabled for c in bank.configs] == [False, True]


def test_a_gain_change_keeps_the_bank_filters():
    bank = ControllerBank([ControllerConfig()] * 3)
    before = bank.designs[1]
    b, a = bank.b.copy(), bank.a.copy()
    bank.reconfigure(1, bank.configs[1].replace(Kpi=10.0, Kdi=1.0))
    assert bank.designs[1].observer is before.observer
    assert bank.designs[1].derivative is before.derivative
    np.testing.assert_array_equal(bank.b, b)
    np.testing.assert_array_equal(bank.a, a)
    assert bank.configs[1].Kpi == 10.0
