"""sea_core.closed_loop: the event schedule, the hook, priming, the trace's names."""

import dataclasses

import numpy as np
import pytest

from sea_core.actuator import SimulatedActuator
from sea_core.closed_loop import (RECORDED_NAMES, Event, IdealPlant, Trace, run_closed_loop,
                                  simulate, tick_at)
from sea_core.controller import DobImpedanceController
from sea_core.params import ControllerConfig, PlantParameters

PLANT = PlantParameters()
STEP = 0.05  # [rad]
TICKS = 1000


def _ideal(cfg, ticks=TICKS, tau_ext=0.0):
    return IdealPlant(PLANT, cfg.period, 1, np.full(ticks, tau_ext), np.zeros(ticks))


def _hand_loop(cfg, ticks, at_tick):
    """The loop written out, with ``at_tick(k, controller)`` before each measurement."""
    ctrl, plant = DobImpedanceController(cfg), _ideal(cfg, ticks)
    currents, estimates = [], []
    for k in range(ticks):
        at_tick(k, ctrl)
        m = plant.measurement()
        if k == 0:
            ctrl.prime(m.position, m.spring_torque, STEP)
        out = ctrl.step(m.position, m.spring_torque, STEP)
        currents.append(out.current)
        estimates.append(out.disturbance_estimate)
        plant.step(out.current)
    return np.array(currents), np.array(estimates)


def test_parameter_and_switch_events_act_at_their_tick():
    cfg = ControllerConfig(dob_enabled=False)

    def changes(k, ctrl):
        if k == 300:
            ctrl.reconfigure(ctrl.config.replace(Kpi=50.0, wq=500.0))
        if k == 600:
            ctrl.set_dob_enabled(True)

    currents, estimates = _hand_loop(cfg, TICKS, changes)
    events = [Event(0, reference=(STEP, 0.0, 0.0)), Event(600, dob_enabled=True),
              Event(300, parameters={'Kpi': 50.0, 'wq': 500.0})]
    ctrl = DobImpedanceController(cfg)
    trace = run_closed_loop(ctrl, _ideal(cfg), TICKS, events)
    assert np.array_equal(trace.current, currents)
    assert np.array_equal(trace.d_hat, estimates)
    assert ctrl.config.Kpi == 50.0 and ctrl.config.wq == 500.0
    assert not trace.dob_enabled[:600].any() and trace.dob_enabled[600:].all()


def test_dob_enabled_among_parameters_switches_the_dob():
    cfg = ControllerConfig(dob_enabled=False)
    trace = run_closed_loop(DobImpedanceController(cfg), _ideal(cfg), 10,
                            [Event(4, parameters={'dob_enabled': True})])
    assert trace.dob_enabled.tolist() == [False] * 4 + [True] * 6


def test_later_event_of_one_tick_wins_and_reference_is_held():
    cfg = ControllerConfig()
    events = [Event(5, reference=(0.01, 0.0, 0.0)), Event(5, reference=(0.02, 0.0, 0.5)),
              Event(8, reference=(0.03, 0.0, 0.0))]
    trace = run_closed_loop(DobImpedanceController(cfg), _ideal(cfg), 10, events)
    assert trace.theta_ref.tolist() == [0.0] * 5 + [0.02] * 3 + [0.03] * 2
    assert trace.tau_ff.tolist() == [0.0] * 5 + [0.5] * 3 + [0.0] * 2


def test_hook_sees_each_tick_before_the_plant_steps():
    cfg = ControllerConfig()
    actuator = SimulatedActuator(PLANT, cfg.period, 10)
    seen = []

    def hook(k, sample, out, reference):
        # The actuator is still at the tick's start: its messages are the tick's.
        seen.append((k, sample.time, actuator.time, out.current, reference[0]))

    trace = run_closed_loop(DobImpedanceController(cfg), actuator, 50,
                            [Event(10, reference=(STEP, 0.0, 0.0))], hook=hook)
    ks, times, plant_times, currents, refs = map(np.array, zip(*seen))
    assert ks.tolist() == list(range(50))
    assert np.array_equal(times, trace.time) and np.array_equal(plant_times, trace.time)
    assert np.array_equal(currents, trace.current)
    assert np.array_equal(refs, trace.theta_ref)
    assert actuator.step_index == 50


@pytest.mark.parametrize('prime', [True, False])
def test_priming_removes_the_first_tick_kick(prime):
    cfg = ControllerConfig()
    trace = run_closed_loop(DobImpedanceController(cfg), _ideal(cfg, 2), 2,
                            [Event(0, reference=(STEP, 0.0, 0.0))], prime=prime)
    # Primed: the error's derivative filter is at rest on the step, only Kpi e is left.
    kick = abs(trace.tau_imp[0] - cfg.Kpi * STEP)
    assert (kick < 1e-9) if prime else (kick > 1.0)


def test_simulated_actuator_is_the_ideal_plant_to_rounding():
    """SimulatedActuator by default is eqs. (1)-(2), summed in another order than SeaPlant."""
    cfg = ControllerConfig(dob_enabled=True)
    ideal = simulate(PLANT, cfg, 0.5, theta_ref=STEP, substeps=10)
    testbed = run_closed_loop(DobImpedanceController(cfg),
                              SimulatedActuator(PLANT, cfg.period, 10), ideal.time.size,
                              [Event(0, reference=(STEP, 0.0, 0.0))], prime=False)
    for name in ('theta_L', 'tau_k', 'current', 'd_hat'):
        ours, theirs = getattr(testbed, name), getattr(ideal, name)
        assert np.max(np.abs(ours - theirs)) <= 1e-11 * np.max(np.abs(theirs)), name
    assert np.array_equal(testbed.time, ideal.time)


def test_simulate_applies_its_signals_per_tick():
    cfg = ControllerConfig(dob_enabled=False)
    run = simulate(PLANT, cfg, 0.01, theta_ref=lambda t: np.where(t >= 0.004, STEP, 0.0),
                   tau_ext=2.0, dob_switches=[(0.006, True)])
    assert run.time.size == int(round(0.01 / cfg.period)) + 1
    start, switch = tick_at(0.004, cfg.period), tick_at(0.006, cfg.period)
    assert not run.theta_ref[:start].any() and (run.theta_ref[start:] == STEP).all()
    assert (run.tau_ext == 2.0).all()
    assert not run.dob_enabled[:switch].any() and run.dob_enabled[switch:].all()


@pytest.mark.parametrize('tick', [-1, 1.5, True])
def test_bad_event_tick_is_refused(tick):
    with pytest.raises(ValueError, match=f'event tick = {tick!r} must be an integer >= 0'):
        Event(tick)


def test_bad_tick_count_is_refused():
    cfg = ControllerConfig()
    with pytest.raises(ValueError, match='ticks = -3 must be an integer >= 0'):
        run_closed_loop(DobImpedanceController(cfg), _ideal(cfg), -3)


def test_non_finite_signal_is_refused():
    with pytest.raises(ValueError, match='tau_ext has non-finite samples'):
        simulate(PLANT, ControllerConfig(), 0.01, tau_ext=np.nan)


def test_recorded_names_are_trace_signals_and_recorded_fields(tmp_path):
    from sea_analysis.recorded_run import locate_bag, read_run
    from synthetic_bags import synthetic_bag
    # A bag laid out as the nodes publish (test/data/fig9_head holds the one-joint layout of
    # before the joint arrays, which the analysis refuses), of two joints: each joint's view has the fields.
    run = read_run(locate_bag(str(synthetic_bag(tmp_path / 'run' / 'bag', duration=0.01,
                                                joints=('hip', 'knee')))), joint='knee')
    signals = {f.name for f in dataclasses.fields(Trace)}
    for signal, (topic, field) in RECORDED_NAMES.items():
        assert signal in signals, signal
        assert field in getattr(run, topic), (topic, field)
        assert getattr(run, topic)[field].size == 51, (topic, field)   # 0 to 0.01 s at 5 kHz
