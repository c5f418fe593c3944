"""Lockstep and realtime runs of the two nodes, with or without the recorder beside them."""

from __future__ import annotations

import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray

from sea_core.params import load_parameter_file
from sea_ros_common import interfaces as io

from ..client import wait_for
from ..processes import NodeProcess
from ..session import LockstepSession, wait_recorder_subscribed, wait_subscribed
from .cpu import _cpu_per_step, _cpu_seconds
from .defaults import sim_default

__all__ = ['lockstep_run', 'lockstep_line', 'realtime_run', 'realtime_line']


def _sim_rate(params_file: str) -> float:
    """The simulator's step rate in the params file [Hz] (the table's default if unset)."""
    return float(load_parameter_file(params_file, 'sea_plant_sim_node').get(
        'rate_hz', sim_default('rate_hz')))


def lockstep_run(params_file: str, log_dir: str, duration: float, record: bool = False,
                 tag: str | None = None, decimation: int = 1) -> dict:
    """A lockstep run of ``duration`` s of sim time, optionally with ``sea_record`` beside the
    nodes (as sea_experiment starts it: sim time, the simulator waiting for 3 readers).

    Steps per second: the simulator's steps over the wall time from the first joint state
    (seen by the session's client) to the simulator's end. CPU per step of each process: its
    CPU time over the same window (read at the first joint state, and at the end: the
    simulator's once it ended, the others' just before they are stopped) over the steps.

    Returns ``steps``, ``wall`` [s], ``steps_per_s``, ``codes``, ``cpu_per_step_us``,
    ``rate`` [Hz]; with ``record`` also ``bag`` (folder) and ``recorder_output``.
    ``decimation`` > 1 publishes the monitoring topics (ground truth, external torque, /clock,
    controller_state) every that many steps.
    """
    rate = _sim_rate(params_file)
    steps = int(round(duration * rate))
    tag = tag or f'lockstep{"_recorded" if record else ""}'
    bag = os.path.join(log_dir, f'{tag}_bag') if record else None
    recorder = NodeProcess('sea_bag', 'sea_record',
                           ['-p', f'output:={bag}', '-p', 'use_sim_time:=true'], log_dir,
                           tag=f'{tag}_recorder') if record else None
    # The recorder reads every topic from step 0 on (sea_experiment's setting: the
    # simulator waits for its readers on each topic).
    sim_args = ['-p', f'monitor_decimation:={decimation}']
    codes, after = {}, {}
    with LockstepSession(params_file, duration, log_dir, tag=tag, controller_args=[
                             '-p', f'state_decimation:={decimation}'],
                         sim_args=sim_args, recorders=1 if record else 0) as run:
        processes = {'sim': run.sim, 'controller': run.controller}
        try:
            run.publish_reference(0.1, 0.05)
            if recorder is not None:
                processes['recorder'] = recorder.start()
                wait_recorder_subscribed(run.client.node, [f'/{io.MOTOR_CURRENT_COMMAND}',
                                                       f'/{io.CONTROLLER_STATE}',
                                                       f'/{io.IMPEDANCE_REFERENCE}'])
            run.start_simulator()
            run.wait_until(0.0, timeout=120.0)
            first = time.monotonic()
            before = _cpu_seconds(processes)
            if not run.sim.wait_ended(timeout=steps / 50.0 + 300.0):
                raise RuntimeError(f'{tag}: the simulator did not end')
            wall = time.monotonic() - first
            after['sim'] = run.sim.cpu_seconds()
            codes['sim'] = run.sim.wait(10.0)
            if recorder is None:
                # Every joint state reached the client (the recorder's are counted apart).
                wait_for(lambda: run.received() >= steps, 30.0, f'{steps} joint states')
            after['controller'] = run.controller.cpu_seconds()
            codes['controller'] = run.controller.stop()
            if recorder is not None:
                after['recorder'] = recorder.cpu_seconds()
        finally:
            if recorder is not None:
                codes['recorder'] = recorder.stop(signal.SIGTERM)
    result = {'steps': steps, 'wall': wall, 'steps_per_s': steps / wall, 'codes': codes,
              'cpu_per_step_us': _cpu_per_step(before, after, steps), 'rate': rate}
    if recorder is not None:
        result.update(bag=bag, recorder_output=recorder.output())
    return result


def lockstep_line(run: dict, label: str, pingpong: float | None = None) -> str:
    """``lockstep 5 kHz, <label> <steps/s> ...`` (and its ratio to the ping-pong's rate)."""
    ratio = '' if pingpong is None else f'; {run["steps_per_s"] / pingpong:.2f} of ping-pong'
    return (f'lockstep {run["rate"] / 1e3:g} kHz, {label:28s} {run["steps_per_s"]:7.0f} '
            f'steps/s ({run["steps"]} steps in {run["wall"]:.1f} s){ratio}{_failed(run)}')


def _failed(run: dict) -> str:
    """``; exit codes {...}`` when a process of ``run`` did not exit 0, else nothing."""
    return f'; exit codes {run["codes"]}' if any(run['codes'].values()) else ''


def realtime_run(params_file: str, log_dir: str, rate_hz: float, duration: float,
                 record: bool = False, tag: str | None = None,
                 rss_period: float | None = None) -> dict:
    """A realtime run (no sim time) of ``duration`` s at ``rate_hz``, optionally with
    ``sea_record`` beside the nodes; read from the ``/diagnostics`` of both nodes.

    Late commands and steps: the simulator's final report; reaction times: the controller's
    last report before the end with a full window (:func:`_reaction_reports`). CPU per step: each process's CPU time from the simulator's
    first report (and its step count there) to the end (the simulator's once it ended, the
    others' just before they are stopped), over the steps between. With the recorder, it is
    subscribed to the controller's topics before the simulator starts, and the run waits for
    two more controller reports after the end (its tick count no longer moves).

    Parameters
    ----------
    rss_period : float, optional
        Also sample the resident memory of each process every ``rss_period`` s, from the
        simulator's first report on (``rss_mib``: ``{name: [MiB, ...]}``).

    Returns
    -------
    dict
        ``steps``, ``late``, ``late_fraction``, ``reaction_time_us`` (p50, p99, p999, max, or
        None), ``codes``, ``cpu_per_step_us``, ``sim_reports`` (``[(steps, late commands)]``
        of every simulator report), ``rss_mib``; with ``record`` also ``bag``,
        ``recorder_output``, ``sim_final`` (the simulator's final report) and ``ticks`` (the
        controller's tick counts of its last two reports).
    """
    from ..client import client_node
    steps = int(round(duration * rate_hz))
    tag = tag or f'realtime_{rate_hz:g}{"_recorded" if record else ""}'
    bag = os.path.join(log_dir, f'{tag}_bag') if record else None
    sim_final, sim_reports, ctrl_reports = {}, [], []
    processes, start, codes, after = {}, {}, {}, {}
    args = ['--params-file', params_file]
    controller = NodeProcess('sea_control_node', 'sea_control_node', args, log_dir,
                             tag=f'{tag}_controller')
    sim = NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                      args + ['-p', 'time_mode:=realtime', '-p', f'rate_hz:={rate_hz}',
                              '-p', f'duration:={duration}']
                      # With the recorder, the first step waits for its readers on every
                      # topic (the controller's two and the recorder's), so the bag has
                      # every step from the first.
                      + (['-p', 'wait_for_subscribers:=2', '-p', 'wait_for_recorders:=1']
                         if record else []), log_dir, tag=f'{tag}_sim')
    recorder = NodeProcess('sea_bag', 'sea_record', ['-p', f'output:={bag}'], log_dir,
                           tag=f'{tag}_recorder') if record else None
    with client_node() as client:
        def on_diagnostics(msg):
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if 'sea_plant_sim_node' in status.name:
                    with client.lock:
                        sim_final.update(values)
                        sim_reports.append((int(values['steps']), int(values['late_commands'])))
                        if not start and sim_reports[-1][0] >= 1:
                            # The CPU window starts here, with the simulator's own count.
                            start.update(steps=sim_reports[-1][0],
                                         cpu=_cpu_seconds(processes))
                elif 'sea_control_node' in status.name:
                    with client.lock:
                        ctrl_reports.append(values)
        client.node.create_subscription(DiagnosticArray, io.DIAGNOSTICS, on_diagnostics, 50)
        try:
            processes['controller'] = controller.start()
            # The simulator steps from its start on: a controller still importing would
            # answer none of the first steps, and the late count starts at its first answer.
            wait_subscribed(client.node, [f'/{io.JOINT_STATES}', f'/{io.SPRING_TORQUE}'],
                            'sea_control_node')
            if recorder is not None:
                processes['recorder'] = recorder.start()
                wait_recorder_subscribed(client.node, [f'/{io.MOTOR_CURRENT_COMMAND}',
                                                   f'/{io.CONTROLLER_STATE}', io.DIAGNOSTICS])
            with client.lock:
                processes['sim'] = sim.start()
            wait_for(lambda: bool(start), 60.0, 'the simulator\'s first diagnostics')
            rss = ({name: [] for name in ('sim', 'controller', 'recorder') if name in processes}
                   if rss_period else None)
            deadline = time.monotonic() + duration + 120.0
            next_sample = time.monotonic()
            while True:
                if rss is not None and time.monotonic() >= next_sample:
                    try:
                        sample = {name: processes[name].rss_bytes() / 2 ** 20 for name in rss}
                    except (ProcessLookupError, FileNotFoundError):    # one is ending
                        sample = {}
                    for name, value in sample.items():
                        rss[name].append(value)
                    next_sample += rss_period
                wait = (next_sample if rss is not None else deadline) - time.monotonic()
                if sim.wait_ended(timeout=max(min(wait, deadline - time.monotonic()), 0.0)):
                    break
                if time.monotonic() >= deadline:
                    raise RuntimeError(f'{tag}: the simulator did not end')
            after['sim'] = sim.cpu_seconds()
            codes['sim'] = sim.wait(10.0)
            wait_for(lambda: sim_final.get('steps') == str(steps), 10.0,
                     'the simulator\'s final diagnostics')
            if recorder is not None:
                # Two reports of the controller after the end: its tick count no longer moves.
                seen = len(ctrl_reports)
                wait_for(lambda: len(ctrl_reports) >= seen + 2, 10.0,
                         'two controller diagnostics after the run')
            after['controller'] = controller.cpu_seconds()
            codes['controller'] = controller.stop()
            if recorder is not None:
                after['recorder'] = recorder.cpu_seconds()
        finally:
            sim.stop()
            controller.stop()
            if recorder is not None:
                codes['recorder'] = recorder.stop(signal.SIGTERM)
        with client.lock:
            reports = _reaction_reports(ctrl_reports)
            ticks = [int(r['ticks']) for r in ctrl_reports[-2:]]
            sim_reports = list(sim_reports)
    late = int(sim_final['late_commands'])
    reaction = {name: float(reports[-1][f'reaction_time_{name}_us'])
                for name in ('p50', 'p99', 'p999', 'max')} if reports else None
    cpu = {name: after[name] - start['cpu'][name] for name in ('sim', 'controller', 'recorder')
           if name in after}
    result = {'steps': steps, 'late': late, 'late_fraction': late / steps,
              'reaction_time_us': reaction, 'codes': codes,
              'cpu_per_step_us': {name: 1e6 * value / max(steps - start['steps'], 1)
                                  for name, value in cpu.items()},
              'sim_reports': sim_reports, 'rss_mib': rss, 'rate': rate_hz, 'duration': duration}
    if recorder is not None:
        result.update(bag=bag, recorder_output=recorder.output(), sim_final=dict(sim_final),
                      ticks=ticks)
    return result


def _reaction_reports(reports: list[dict]) -> list[dict]:
    """The controller reports whose reaction-time window is worth quoting, oldest first.

    Each report's percentiles are of the samples since the one before
    (``reaction_time_samples``); the last of a run often holds its few final ticks (one
    sample: p50 = max). Kept: the reports with a window of at least a quarter of the largest."""
    windows = [(int(report.get('reaction_time_samples', 0)), report) for report in reports
               if report.get('reaction_time_p50_us', '-') != '-']
    largest = max((size for size, _ in windows), default=0)
    return [report for size, report in windows if size >= largest / 4]


def realtime_line(run: dict) -> str:
    """``realtime <rate> Hz[ + sea_record], <s> s: <late> late of <steps> steps ...``."""
    reaction = run['reaction_time_us']
    text = ('' if reaction is None else '; controller reaction (last full report) ' +
            ', '.join(f'{name} {value:.0f} us' for name, value in reaction.items()))
    label = f'{run["rate"]:5.0f} Hz{" + sea_record" if "bag" in run else ""}'
    return (f'realtime {label}, {run["duration"]:g} s: {run["late"]:6d} late of {run["steps"]} '
            f'steps ({100.0 * run["late_fraction"]:.2f} %){text}{_failed(run)}')
