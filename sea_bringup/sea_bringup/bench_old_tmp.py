"""sea_bench: the stack's speed on this machine, as numbers (a benchmark, not a test).

Speed targets live here, never in a timed pass/fail test: each section measures one part of
the stack (the bare rclpy ping-pong as the yardstick, the controller's compute time, many
joints, lockstep and realtime loops, the analyser, the recorder's losses, a soak, fuzz,
faults, the stability map) and prints its numbers; ``--json`` writes them. What each section
measures and how is in ``sea_bench --help`` (``SECTIONS_HELP`` below).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import signal
import sys
import tempfile
import time

import numpy as np
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Header

from sea_core.actuator import (EnvironmentConfig, NonIdealities, SimulatedActuator,
                               environment_from_mapping, nonidealities_from_mapping)
from sea_core.actuator_bank import ActuatorBank
from sea_core.closed_loop import Event, run_closed_loop, tick_at
from sea_core.controller import DobImpedanceController
from sea_core.controller_bank import ControllerBank
from sea_core.params import (ControllerConfig, PlantParameters, controller_from_mapping,
                             joint_prefixes, load_parameter_file, plant_from_mapping)
from sea_msgs.msg import ControllerState, ImpedanceReference, MotorCurrentCommand
from sea_ros_common import interfaces as io

from sea_control_node.node import PER_JOINT_NAMES as CONTROL_PER_JOINT
from sea_plant_sim_node.messages import step_messages
from sea_plant_sim_node.node import JOINT_TABLES as SIM_JOINT_TABLES
from sea_plant_sim_node.node import NODE_TABLE as SIM_NODE_TABLE

from .client import wait_for
from .processes import NodeProcess
from .session import LockstepSession, wait_recorder_subscribed, wait_subscribed

__all__ = ['main']

#: [s] The simulator's amplifier watchdog, its default.
COMMAND_WATCHDOG = next(s.default for s in SIM_NODE_TABLE if s.name == 'command_watchdog')


def _percentiles(samples_ns) -> str:
    samples = np.asarray(samples_ns) / 1000.0
    return f'median {np.median(samples):6.2f} us, p99 {np.percentile(samples, 99):6.2f} us'


def compute_times(ticks: int = 50000) -> list[str]:
    """Per-call times of the controller tick and the actuator step, in-process."""
    ctrl = DobImpedanceController(ControllerConfig())
    times = np.empty(ticks, dtype=np.int64)
    clock = time.perf_counter_ns
    for n in range(ticks):
        theta = 0.05 * np.sin(n * 1e-3)
        start = clock()
        ctrl.step(theta, 1.0 + theta, 0.05)
        times[n] = clock() - start
    lines = [f'controller tick (sea_core, DOB on):        {_percentiles(times)}']
    for name, nonideal, env in [
            ('ideal', NonIdealities(), EnvironmentConfig()),
            ('friction, noise, hand', NonIdealities(motor_coulomb=0.01, output_coulomb=1.0,
                                                    torque_noise_std=0.05),
             EnvironmentConfig(hand_enabled=True))]:
        actuator = SimulatedActuator(PlantParameters(), 2e-4, 10, nonideal=nonideal,
                                     environment=env)
        for n in range(ticks // 5):
            start = clock()
            actuator.step(0.1)
            actuator.measurement()
            times[n] = clock() - start
        lines.append(f'actuator step, 10 sub-steps ({name}):'.ljust(43)
                     + _percentiles(times[:ticks // 5]))
    return lines


#: Each node's per-joint parameters (plain names), which joints_params_file copies per joint.
PER_JOINT = {'sea_control_node': CONTROL_PER_JOINT,
             'sea_plant_sim_node': tuple(prefix + spec.name for table, prefix in SIM_JOINT_TABLES
                                         for spec in table)}
#: The joint counts of the many_joints section (issue 9: a limb to a Valkyrie and beyond).
JOINT_COUNTS = (1, 5, 25, 100)


def many_joints(ticks: int = 20000) -> tuple[list[str], dict]:
    """The ControllerBank's tick time per sample, all N joints, in-process, per N.

    Joints of three plants, inputs varying from tick to tick; every DOB on (as the compute
    section's single controller), then every other DOB off (the tick's masked branch). Then
    the ActuatorBank's step + measurement, 10 sub-steps at 5 kHz, ideal and with friction,
    noise and hand (as the compute section's SimulatedActuator). Returns the lines and
    ``{str(N): {'tick_us', 'tick_us_half_dob_off', 'sim_step_us',
    'sim_step_us_friction_noise_hand'}}``, medians [us].
    """
    plants = (PlantParameters(), PlantParameters(k=2.0e4, N=160.0, kt=0.1),
              PlantParameters(Jm=1.0e-5, k=200.0, N=50.0, kt=0.02))
    clock = time.perf_counter_ns
    lines, results = [], {}
    for n in JOINT_COUNTS:
        phase = np.arange(n)
        results[str(n)] = {}
        for key, label in (('tick_us', 'DOB on'), ('tick_us_half_dob_off', 'half DOB off')):
            bank = ControllerBank([ControllerConfig(nominal=plants[j % 3],
                                                    dob_enabled=key == 'tick_us' or j % 2 == 0)
                                   for j in range(n)])
            times = np.empty(ticks, dtype=np.int64)
            for k in range(ticks):
                theta = 0.05 * np.sin(k * 1e-3 + phase)
                torque = 1.0 + theta
                start = clock()
                bank.step(theta, torque, 0.05)
                times[k] = clock() - start
            tick = results[str(n)][key] = float(np.median(times)) / 1000.0
            lines.append(f'controller bank tick, {n:3d} joints, {label}:'.ljust(48)
                         + _percentiles(times) + f' ({tick / n:.2f} us per joint)')
        # The simulator's side: ActuatorBank step + measurement, as compute_times times one.
        for key, label, nonideal, env in (
                ('sim_step_us', 'ideal', NonIdealities(), EnvironmentConfig()),
                ('sim_step_us_friction_noise_hand', 'friction, noise, hand',
                 NonIdealities(motor_coulomb=0.01, output_coulomb=1.0, torque_noise_std=0.05),
                 EnvironmentConfig(hand_enabled=True))):
            sim = ActuatorBank([plants[j % 3] for j in range(n)], 2e-4, 10,
                               [nonideal] * n, [env] * n)
            command = np.full(n, 0.1)
            times = np.empty(ticks // 5, dtype=np.int64)
            for k in range(ticks // 5):
                start = clock()
                sim.step(command)
                sim.measurement()
                times[k] = clock() - start
            step = results[str(n)][key] = float(np.median(times)) / 1000.0
            lines.append(f'actuator bank step, {n:3d} joints, {label}:'.ljust(48)
                         + _percentiles(times) + f' ({step / n:.2f} us per joint)')
    return lines, results


def joints_params_file(params_file: str, joints: list[str], path: str,
                       per_joint: dict[str, tuple[str, ...]]) -> str:
    """Write a parameter file for ``joints``: N copies of ``params_file``'s joint.

    Parameters
    ----------
    per_joint : dict
        Node name to the plain names of its per-joint parameters; for several joints each
        one the file sets becomes ``<joint>.<name>`` for every joint, the rest stay as given.

    Returns
    -------
    str
        ``path``, a ROS 2 parameter file (nested: ``<joint>: {Kpi: ...}``) for both nodes.
    """
    document = {}
    for node, names in per_joint.items():
        values = load_parameter_file(params_file, node)
        flat = {name: value for name, value in values.items() if name not in names}
        flat['joints'] = list(joints)
        for prefix in joint_prefixes(joints):
            flat.update({prefix + name: value for name, value in values.items()
                         if name in names})
        tree: dict = {}
        for name, value in flat.items():
            *groups, leaf = name.split('.')
            branch = tree
            for group in groups:
                branch = branch.setdefault(group, {})
            branch[leaf] = value
        document[node] = {'ros__parameters': tree}
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(document, stream, sort_keys=False)
    return path


def many_joints_loops(params_file: str, log_dir: str, lockstep_seconds: float,
                      realtime_seconds: float, per_joint: dict) -> tuple[list[str], dict]:
    """The two nodes with N = 1, 5, 25, 100 joints (copies of the params file's joint): the
    lockstep steps per second (every topic every step, no recorder) and the late fraction in
    realtime at 1 kHz. Returns the lines and ``{str(N): {'lockstep_steps_per_s',
    'realtime_1khz_late_fraction'}}``."""
    lines, results = [], {}
    for n in JOINT_COUNTS:
        joints = [f'joint{j:03d}' for j in range(n)] if n > 1 else ['sea_joint']
        path = joints_params_file(params_file, joints,
                                  os.path.join(log_dir, f'joints_{n}.yaml'), per_joint)
        lockstep = lockstep_run(path, log_dir, lockstep_seconds, tag=f'lockstep_{n}_joints')
        realtime = realtime_run(path, log_dir, 1000.0, realtime_seconds,
                                tag=f'realtime_1000_{n}_joints')
        results[str(n)] = {'lockstep_steps_per_s': lockstep['steps_per_s'],
                           'realtime_1khz_late_fraction': realtime['late_fraction']}
        lines.append(f'{n:3d} joints: lockstep {lockstep["steps_per_s"]:6.0f} steps/s'
                     f'{_failed(lockstep)}; realtime 1 kHz {realtime["late"]} late of '
                     f'{realtime["steps"]} steps ({100.0 * realtime["late_fraction"]:.2f} %)'
                     f'{_failed(realtime)}; CPU per step (lockstep) '
                     + ', '.join(f'{name} {us:.0f} us' for name, us in
                                 lockstep['cpu_per_step_us'].items()))
    base = results['1']['lockstep_steps_per_s']
    lines.append('lockstep rate at N joints over the rate at 1: ' + ', '.join(
        f'{n}: {results[str(n)]["lockstep_steps_per_s"] / base:.2f}' for n in JOINT_COUNTS[1:]))
    return lines, results


# -- the ping-pong yardstick -----------------------------------------------------------------

def pingpong_rate(log_dir: str, seconds: float) -> tuple[str, dict]:
    """Round trips per second of the bare rclpy ping-pong (``sea_pingpong``, two processes).

    Returns the printed line and ping's JSON line (``round_trips_per_s``, ``median_us``,
    ``p99_us``, ``round_trips``, ``seconds``).
    """
    with NodeProcess('sea_bringup', 'sea_pingpong', [], log_dir, tag='pingpong_pong',
                     arguments=['--role', 'pong']) as pong, \
            NodeProcess('sea_bringup', 'sea_pingpong', [], log_dir, tag='pingpong_ping',
                        arguments=['--role', 'ping', '--seconds', f'{seconds:g}']) as ping:
        code = ping.wait(timeout=seconds + 120.0)
        pong_code = pong.stop()
    lines = ping.output().splitlines()
    if code != 0 or not lines or not lines[-1].startswith('{'):
        raise RuntimeError(f'sea_pingpong --role ping: exit code {code}: '
                           + ' | '.join(lines[-3:]))
    if pong_code != 0:
        raise RuntimeError(f'sea_pingpong --role pong: exit code {pong_code}: '
                           + ' | '.join(pong.output().splitlines()[-3:]))
    result = json.loads(lines[-1])
    return (f'ping-pong (two processes, Float64 each way): {result["round_trips_per_s"]:.0f} '
            f'round trips/s, median {result["median_us"]:.0f} us, p99 {result["p99_us"]:.0f} us',
            result)


# -- CPU time of the node processes ------------------------------------------------------------

def _cpu_seconds(processes: dict) -> dict:
    """``{name: CPU time so far [s]}`` of each (running or ended, unreaped) process."""
    return {name: process.cpu_seconds() for name, process in processes.items()}


def _cpu_per_step(before: dict, after: dict, steps: int) -> dict:
    """``{name: CPU time per step [us]}`` over a window of ``steps`` steps."""
    return {name: 1e6 * (after[name] - before[name]) / max(steps, 1) for name in after}


def _cpu_line(per_step: dict) -> str:
    return '  CPU per step: ' + ', '.join(f'{name} {value:.0f} us'
                                          for name, value in per_step.items())


# -- lockstep and realtime runs, with or without the recorder -------------------------------

def _sim_rate(params_file: str) -> float:
    """The simulator's step rate in the params file [Hz] (the table's default if unset)."""
    default = next(spec.default for spec in SIM_NODE_TABLE if spec.name == 'rate_hz')
    return float(load_parameter_file(params_file, 'sea_plant_sim_node').get('rate_hz', default))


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
    # The recorder is a third joint_states reader that must see step 0 (sea_experiment's
    # setting; rcl takes the last -p of a name).
    sim_args = ((['-p', 'wait_for_subscribers:=3'] if record else [])
                + ['-p', f'monitor_decimation:={decimation}'])
    codes, after = {}, {}
    with LockstepSession(params_file, duration, log_dir, tag=tag, controller_args=[
                             '-p', f'state_decimation:={decimation}'],
                         sim_args=sim_args) as run:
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
    from .client import client_node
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
                              '-p', f'duration:={duration}'], log_dir, tag=f'{tag}_sim')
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

# -- the analyser's speed over a synthesized bag ---------------------------------------------

#: The recorder's topics that a lockstep step fills, as sea_record names them (no namespace).
GROUND_TRUTH_TOPIC = f'/sea_plant_sim_node/{io.GROUND_TRUTH[2:]}'
#: One message per step each (lockstep): the simulator's, then the controller's answer.
STEP_TOPICS = ('/clock', '/joint_states', '/spring_torque', '/external_torque',
               GROUND_TRUTH_TOPIC, '/motor_current_command', '/controller_state')
#: The simulator's own topics (one message per step in both time modes; no /clock in realtime).
SIM_TOPICS = ('/joint_states', '/spring_torque', '/external_torque', GROUND_TRUTH_TOPIC)
_INFINITE = 2 ** 63 - 1     # RMW_DURATION_INFINITE [ns]


def _offered(profile) -> dict:
    """A publisher's QoS as sea_record stores it: what the ROS graph reports for ``profile``
    (DDS does not announce history and depth: ``unknown`` and 0; unset durations infinite;
    the default liveliness ``automatic``), see ``sea_bagfile.bagformat.qos_dict``."""
    from sea_bagfile.bagformat import qos_dict
    offered = qos_dict(profile)
    offered.update(history='unknown', depth=0)
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        if offered[key] == {'sec': 0, 'nsec': 0}:
            offered[key] = {'sec': _INFINITE // 1_000_000_000, 'nsec': _INFINITE % 1_000_000_000}
    if offered['liveliness'] == 'system_default':
        offered['liveliness'] = 'automatic'
    return offered


def _time_msg(nanoseconds: int) -> Time:
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def analysis_references(duration: float) -> list[tuple[float, float]]:
    """``(at [s], position [rad])``: six 0.05 rad steps, one every duration/6 from 0.1 s."""
    positions = (0.05, 0.0, 0.05, 0.0, -0.05, 0.0)
    return [(round(0.1 + n * duration / 6.0, 4), p) for n, p in enumerate(positions)]


def synthesize_bag(folder: str, params_file: str, duration: float) -> dict:
    """Write the bag of a lockstep run of ``duration`` s as sea_record would have recorded it.

    The closed loop is :func:`sea_core.closed_loop.run_closed_loop` (``SimulatedActuator``
    from the params file's ``sea_plant_sim_node`` section, ``DobImpedanceController`` primed
    as the node primes it, references applied from their stamps); its per-tick hook writes
    the step's messages. Every message is filled field by field as ``sea_plant_sim_node`` and ``sea_control_node``
    fill theirs and serialized by ``rclpy.serialization.serialize_message``; the recorder's
    ``BagWriter`` writes them with the recorder's times (log time: the newest /clock, i.e. the
    step's time; publish time: the header stamp; sequence: per-topic count from 1), the
    schemas and type hashes of ``sea_bagfile.definitions`` and the offered QoS the graph reports.
    The references, published before the simulator starts, come first with log time 0 (the
    recorder holds what comes before the first /clock). Not in it: /rosout, /parameter_events,
    /diagnostics (a few messages per wall-clock second in a recorded run, well under 0.1 %).

    Returns ``{'messages', 'steps', 'seconds', 'bytes'}``.
    """
    from rclpy.serialization import serialize_message

    from sea_bagfile.definitions import message_definition, type_hash
    from sea_bagfile.writer import BagWriter

    started = time.perf_counter()
    sim_values = load_parameter_file(params_file, 'sea_plant_sim_node')
    config = controller_from_mapping(load_parameter_file(params_file, 'sea_control_node'),
                                     others='ignore')
    period = 1.0 / float(sim_values.get('rate_hz', 5000.0))
    joint = str(sim_values.get('joints', ['sea_joint'])[0])
    actuator = SimulatedActuator(
        plant_from_mapping(sim_values), period, int(sim_values.get('substeps', 10)),
        nonideal=nonidealities_from_mapping(sim_values),
        environment=environment_from_mapping(sim_values), seed=int(sim_values.get('seed', 0)))
    controller = DobImpedanceController(config)
    steps = int(round(duration / period))

    topics = [  # in the order sea_record subscribes (the controller's first: they exist first)
        ('/impedance_reference', 'sea_msgs/msg/ImpedanceReference', io.REFERENCE_QOS),
        ('/motor_current_command', 'sea_msgs/msg/MotorCurrentCommand', io.LOOP_QOS),
        ('/controller_state', 'sea_msgs/msg/ControllerState', io.LOOP_QOS),
        ('/clock', 'rosgraph_msgs/msg/Clock', io.CLOCK_QOS),
        ('/spring_torque', 'sea_msgs/msg/JointTorque', io.LOOP_QOS),
        ('/external_torque', 'sea_msgs/msg/JointTorque', io.LOOP_QOS),
        (GROUND_TRUTH_TOPIC, 'sea_msgs/msg/PlantGroundTruth', io.LOOP_QOS),
        ('/joint_states', 'sensor_msgs/msg/JointState', io.LOOP_QOS),
    ]
    writer = BagWriter(folder)
    sequence = {}
    for name, type_name, qos in topics:
        writer.add_topic(name, message_definition(type_name), [_offered(qos)],
                         type_hash(type_name))
        sequence[name] = 0

    def write(topic, log_time, publish_time, msg):
        sequence[topic] += 1
        writer.write(topic, log_time, publish_time, serialize_message(msg), sequence[topic])

    events = []
    for at, position in analysis_references(duration):
        ns = int(round(at * 1e9))
        msg = ImpedanceReference(position=[float(position)])
        msg.header.stamp = _time_msg(ns)
        write('/impedance_reference', 0, ns, msg)
        # Applied from its stamp on: the first tick at or after it.
        events.append(Event(tick_at(at, period), reference=(float(position), 0.0, 0.0)))

    def write_tick(k, sample, out, reference):
        # sea_plant_sim_node._publish_step (the actuator is not stepped yet), then
        # sea_control_node._tick's messages.
        ns = round(k * period * 1e9)
        stamp = _time_msg(ns)
        write('/clock', ns, ns, ClockMsg(clock=stamp))
        header = Header(stamp=stamp)
        joint_state, spring, external, truth = step_messages(actuator, header, joint)
        write('/joint_states', ns, ns, joint_state)
        write('/spring_torque', ns, ns, spring)
        write('/external_torque', ns, ns, external)
        write(GROUND_TRUTH_TOPIC, ns, ns, truth)
        theta_ref, omega_ref, _ = reference
        write('/motor_current_command', ns, ns, MotorCurrentCommand(
            header=header, name=[joint], current=[float(out.current)]))
        write('/controller_state', ns, ns, ControllerState(
            header=header, time_step=config.period, name=[joint],
            reference_position=[theta_ref], reference_velocity=[omega_ref],
            position=[sample.position], velocity=[sample.velocity],
            spring_torque=[sample.spring_torque], position_error=[out.position_error],
            impedance_torque=[out.impedance_torque],
            disturbance_estimate=[out.disturbance_estimate],
            torque_command=[out.torque_command], current_command=[out.current],
            current_unlimited=[out.current_unlimited], saturated=[bool(out.saturated)],
            dob_enabled=[bool(out.dob_enabled)], kpi=[config.Kpi], kdi=[config.Kdi]))

    try:
        run_closed_loop(controller, actuator, steps, events, hook=write_tick)
    finally:
        writer.close()
    size = sum(os.path.getsize(os.path.join(folder, name)) for name in os.listdir(folder))
    return {'messages': writer.message_count, 'steps': steps,
            'seconds': time.perf_counter() - started, 'bytes': size}


def _peer_rates(bag_path: str, topics: set[str]) -> tuple[list[str], dict]:
    """Messages per second of the independent readers over the same bag: mcap-ros2-support
    (``make_reader(..., decoder_factories=[DecoderFactory()]).iter_decoded_messages``, file
    order) over every message and over the analysis' topics; ``rosbags`` when installed."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from sea_bagfile.reader import locate_bag
    files = locate_bag(bag_path).files
    lines, rates = [], {}
    for label, wanted in (('every message', None), ('the analysis\' topics', sorted(topics))):
        count, started = 0, time.perf_counter()
        for path in files:
            with open(path, 'rb') as handle:
                reader = make_reader(handle, decoder_factories=[DecoderFactory()])
                for _ in reader.iter_decoded_messages(topics=wanted, log_time_order=False):
                    count += 1
        seconds = time.perf_counter() - started
        key = 'mcap_ros2_all' if wanted is None else 'mcap_ros2_analysis_topics'
        rates[key] = count / seconds
        lines.append(f'  peer mcap-ros2-support, {label}: {count} messages decoded in '
                     f'{seconds:6.2f} s, {count / seconds:8.0f} messages/s')
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        lines.append('  peer rosbags: not installed in the venv (not measured)')
        return lines, rates
    import pathlib
    count, started = 0, time.perf_counter()
    with AnyReader([pathlib.Path(bag_path)]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
    seconds = time.perf_counter() - started
    rates['rosbags_all'] = count / seconds
    lines.append(f'  peer rosbags, every message: {count} messages deserialized in '
                 f'{seconds:6.2f} s, {count / seconds:8.0f} messages/s')
    return lines, rates


def analysis_speed(params_file: str, work_dir: str, duration: float,
                   bag_path: str | None = None) -> tuple[list[str], dict]:
    """Messages per second of sea_analysis over a synthesized bag of ``duration`` s at 5 kHz
    (or over ``bag_path``), and of the independent readers over the same bag.

    Returns the lines and the numbers: ``analysis_messages_per_s`` (messages in the bag over
    the reading's seconds, the median of 3 reads), ``analysis_decoded_per_s``,
    ``analysis_whole_messages_per_s`` (the whole ``analyse``), ``analysis_messages``,
    ``analysis_peer_messages_per_s`` ({reader: messages/s}).
    """
    from sea_analysis.bag import TOPIC_TYPES, locate_bag, read_run
    if bag_path is None:
        # Laid out as sea_experiment lays out a run: <name>_<date>_<time>/bag.
        folder = os.path.join(work_dir, 'bench_20000101_000000', 'bag')
        os.makedirs(os.path.dirname(folder))
        bag = synthesize_bag(folder, params_file, duration)
        head = (f'analysis of a {duration:g} s, 5 kHz bag SYNTHESIZED OFFLINE with the '
                f'recorder\'s writer (sea_bagfile.writer.BagWriter; sea_core closed loop, '
                f'rclpy-serialized messages, {len(STEP_TOPICS) + 1} topics; not recorded): '
                f'{{count}} messages, {bag["bytes"] / 1e6:.1f} MB (written in '
                f'{bag["seconds"]:.1f} s)')
    else:
        folder = bag_path
        size = sum(os.path.getsize(path) for path in locate_bag(folder).files)
        head = f'analysis of the bag {folder}: {{count}} messages, {size / 1e6:.1f} MB'
    # (python-control, scipy and matplotlib, which analyse() imports after the reading, are
    # loaded already: sea_core imports them.)
    from sea_analysis.analyze import analyse
    reads = [read_run(locate_bag(folder)) for _ in range(3)]
    seconds_read = sorted(run.seconds for run in reads)
    run = reads[0]
    count, decoded = run.messages_read, run.messages_decoded
    started = time.perf_counter()
    summary = analyse(folder)
    seconds = time.perf_counter() - started
    segments = summary['segments']
    rises = ', '.join(f'{s["rise_time_s"] * 1e3:.1f}' if s.get('rise_time_s') else '-'
                      for s in segments)
    median = seconds_read[1]
    lines = [
        head.format(count=count),
        f'  reading (sea_analysis.bag.read_run, sea_bagfile columnar; median of 3: '
        f'{", ".join(f"{s:.3f}" for s in seconds_read)} s): {median:6.3f} s, '
        f'{count / median:8.0f} messages/s ({decoded} decoded: {decoded / median:.0f}/s)',
        f'  whole analyse(<bag folder>):  {seconds:6.2f} s, {count / seconds:8.0f} messages/s '
        f'({len(segments)} segments, rise times {rises} ms)',
    ]
    topics = {name if name.startswith('/') else '/' + name for name in TOPIC_TYPES}
    peer_lines, peers = _peer_rates(folder, topics)
    numbers = {'analysis_messages': count, 'analysis_messages_per_s': count / median,
               'analysis_decoded_per_s': decoded / median,
               'analysis_whole_messages_per_s': count / seconds,
               'analysis_peer_messages_per_s': peers}
    return lines + peer_lines, numbers


# -- the recorder's lost messages ------------------------------------------------------------

_COUNT_LINE = re.compile(r'\]:\s+(/\S+) \[(\S+)\]: (\d+) received, (\d+) written'
                         r'(?:, (\d+) not written)?(?:, (\d+) lost in transport)?\s*$')
_BAG_LINE = re.compile(r'bag (\S+): (\d+) messages? on (\d+) topics?, (\d+) bytes')


def _recorder_report(output: str) -> tuple[dict, str]:
    """``({topic: (received, written, not written, lost in transport)}, bag line)`` from the
    recorder's final log lines (sea_bag.recorder.SeaRecorder.stop)."""
    counts, bag_line = {}, ''
    for line in output.splitlines():
        match = _COUNT_LINE.search(line)
        if match:
            topic, _, received, written, failed, lost = match.groups()
            counts[topic] = (int(received), int(written), int(failed or 0), int(lost or 0))
        match = _BAG_LINE.search(line)
        if match:
            bag_line = f'{match.group(2)} messages, {int(match.group(4)) / 1e6:.1f} MB'
    return counts, bag_line


def _read_stamps(folder: str, topics) -> tuple[dict, list]:
    """``({topic: [stamp ns or None, ...]}, [(stamp ns, DiagnosticArray), ...])`` of a bag,
    in file order: the leading stamps read in bulk by the bag library
    (``sea_bagfile.reader.read_file``, ``sea_bagfile.stamps``)."""
    from rclpy.serialization import deserialize_message

    from sea_bagfile.reader import locate_bag, read_file
    from sea_bagfile.stamps import stamp_ns, stamps_ns
    stamps = {topic: [] for topic in topics}
    diagnostics = []
    for path in locate_bag(folder).files:
        contents = read_file(path, [*topics, io.DIAGNOSTICS])
        for payloads in contents.payloads.values():
            topic = payloads.channel.topic
            if topic in stamps:
                found = stamps_ns(payloads.buffer, payloads.starts, payloads.lengths).tolist()
                stamps[topic] += [s if s >= 0 else None for s in found]
            else:
                diagnostics += [(stamp_ns(data), deserialize_message(data, DiagnosticArray))
                                for data in payloads]
    return stamps, diagnostics


def _recorder_columns(counts: dict, topic: str) -> str:
    if topic not in counts:
        return 'not in the report'
    received, written, failed, lost = counts[topic]
    return f'{received:8d} {written:8d} {failed:5d} {lost:5d}'


_RECORDER_HEADER = 'recorder: received  written  not-w  lost-in-transport'


def recorder_lockstep(run: dict) -> list[str]:
    """Lost messages of sea_record beside a lockstep run: ``run`` from
    ``lockstep_run(..., record=True)``, its bag read back."""
    rate, steps, wall, codes = run['rate'], run['steps'], run['wall'], run['codes']
    period = 1.0 / rate
    counts, bag_line = _recorder_report(run['recorder_output'])
    stamps, _ = _read_stamps(run['bag'], STEP_TOPICS)
    expected = {round(k * period * 1e9) for k in range(steps)}
    lines = [f'recorder, lockstep {rate:g} Hz, {steps * period:g} s ({steps} steps) with '
             f'sea_record beside the nodes: {wall:.1f} s wall, {steps / wall:.0f} steps/s; '
             f'exit codes {codes}; bag {bag_line or "?"}',
             '  expected per topic: one message with each step\'s stamp, steps 0..'
             f'{steps - 1}; lost = steps - distinct step stamps in the bag (read with '
             'sea_bagfile.reader)',
             f'  {"topic":34s} {"in bag":>7s} {"steps":>7s} {"lost":>5s} {"repeats":>7s} '
             f'{"other":>5s}   {_RECORDER_HEADER}']
    total = 0
    for topic in STEP_TOPICS:
        found = stamps[topic]
        on_steps = [s for s in found if s in expected]
        distinct = len(set(on_steps))
        lost = steps - distinct
        total += lost
        lines.append(f'  {topic:34s} {len(found):7d} {distinct:7d} {lost:5d} '
                     f'{len(on_steps) - distinct:7d} {len(found) - len(on_steps):5d}   '
                     f'{_recorder_columns(counts, topic)}')
    lines.append(f'  lost in all: {total} (repeats: step 0 re-sent until the controller '
                 'answered, and its answers; other: the controller\'s zero-current commands '
                 'after the run, stamped with its own clock)')
    return lines


def recorder_realtime(run: dict) -> tuple[list[str], bool]:
    """Lost messages of sea_record beside a realtime run: ``run`` from
    ``realtime_run(..., record=True)``, its bag read back.

    Returns the lines and whether the bag is complete: on each of the simulator's topics
    every step it published between its first and its last ``/diagnostics`` in the bag
    (what came before the recorder subscribed is startup, not a loss), and a
    ``controller_state`` message for each of the controller's ticks.
    """
    rate_hz, steps, codes = run['rate'], run['steps'], run['codes']
    sim_final, ticks = run['sim_final'], run['ticks']
    counts, bag_line = _recorder_report(run['recorder_output'])
    topics = SIM_TOPICS + (f'/{io.CONTROLLER_STATE}', f'/{io.MOTOR_CURRENT_COMMAND}')
    stamps, diagnostics = _read_stamps(run['bag'], topics)

    def published(reported: int) -> int:
        """joint_states published by the time the simulator reported ``reported`` steps:
        step 0, then one after each step but the last (sea_plant_sim_node._advance)."""
        return reported + 1 if reported < steps else steps

    reports = sorted((stamp, int(v.value)) for stamp, msg in diagnostics for status in msg.status
                     if 'sea_plant_sim_node' in status.name
                     for v in status.values if v.key == 'steps' and int(v.value) >= 1)
    lines = [f'recorder, realtime {rate_hz:g} Hz, {run["duration"]:g} s with sea_record beside '
             f'the nodes: the simulator took {steps} steps, one message a step on each of its '
             f'topics (its final /diagnostics: {sim_final.get("steps")} steps, '
             f'{sim_final.get("late_commands")} late commands); '
             f'exit codes {codes}; bag {bag_line or "?"}']
    if len(reports) < 2:
        lines.append(f'  only {len(reports)} simulator /diagnostics in the bag: no window to '
                     'compare over')
        return lines, False
    (t_first, x_first), (t_last, x_last) = reports[0], reports[-1]
    window = published(x_last) - published(x_first)
    lines += [
        '  simulator topics: the distinct stamps in the bag between the first and the last of '
        'the simulator\'s /diagnostics in the bag, against the steps it published between '
        f'them by its own counts (steps {x_first}..{x_last}, {len(reports)} reports: '
        f'{window} messages per topic); realtime does not wait for readers, and the recorder '
        'subscribes once it sees a publisher, so the first steps before its first report are '
        'shown apart (startup), not as lost',
        f'  {"topic":34s} {"compared":>8s} {"in bag":>7s} {"lost":>5s} {"startup":>15s}   '
        f'{_RECORDER_HEADER}']
    total = 0
    for topic in SIM_TOPICS:
        values = np.unique(np.asarray([s for s in stamps[topic] if s is not None],
                                      dtype=np.int64))
        before = int(np.searchsorted(values, t_first, side='right'))
        inside = int(np.searchsorted(values, t_last, side='right')) - before
        lost = window - inside
        total += lost
        lines.append(f'  {topic:34s} {window:8d} {inside:7d} {lost:5d} '
                     f'{f"{before} of {published(x_first)}":>15s}   '
                     f'{_recorder_columns(counts, topic)}')
    lines.append(f'  lost in all (simulator topics): {total}')
    # The controller's: one controller_state and one command per tick; the recorder reads them
    # before the simulator starts, so every tick counts.
    expected = ticks[-1]
    states = set(stamps[f'/{io.CONTROLLER_STATE}'])
    samples = states | set(stamps['/joint_states'])
    commands = stamps[f'/{io.MOTOR_CURRENT_COMMAND}']
    answers = len({s for s in commands if s in samples})
    lines += [f'  controller topics: against its tick count ({expected} ticks at its last '
              f'/diagnostics after the run{"" if ticks[0] == ticks[-1] else ", still moving"}'
              '); commands counted are the answers to a sample (stamped with a sample\'s '
              'stamp), not its zero-current commands after the run',
              f'  {"/" + io.CONTROLLER_STATE:34s} {expected:8d} {len(states):7d} '
              f'{expected - len(states):5d} {"":15s}   '
              f'{_recorder_columns(counts, "/" + io.CONTROLLER_STATE)}',
              f'  {"/" + io.MOTOR_CURRENT_COMMAND:34s} {expected:8d} {answers:7d} '
              f'{expected - answers:5d} {"":15s}   '
              f'{_recorder_columns(counts, "/" + io.MOTOR_CURRENT_COMMAND)}']
    # Complete: no step lost on the simulator's topics, a controller_state for every tick
    # (counted as messages: ticks on the same sample share its stamp).
    return lines, total <= 0 and len(stamps[f'/{io.CONTROLLER_STATE}']) >= expected


# -- soak: a long realtime run with the recorder ---------------------------------------------

#: [s] Period of the soak's resident-memory samples.
SOAK_SAMPLE_PERIOD = 10.0


def late_per_minute(reports, steps: int, rate_hz: float) -> list[float]:
    """Share of late commands in each minute of a realtime run, from the simulator's
    cumulative ``(steps, late commands)`` reports (once a second): minute ``m`` spans steps
    ``[60 m rate, 60 (m + 1) rate)``, its ends taken at the reports next to them (the last
    minute may be shorter)."""
    points = sorted({(0, 0), *reports})
    per_minute = int(round(60.0 * rate_hz))
    shares = []
    for low in range(0, steps, per_minute):
        high = min(low + per_minute, steps)
        a = max((p for p in points if p[0] <= low), default=points[0])
        b = min((p for p in points if p[0] >= high), default=points[-1])
        shares.append((b[1] - a[1]) / (b[0] - a[0]) if b[0] > a[0] else 0.0)
    return shares


def soak(params_file: str, log_dir: str, seconds: float) -> tuple[list[str], dict, dict]:
    """Realtime at 1 kHz for ``seconds`` with sea_record beside the nodes: the resident memory
    of each process every ``SOAK_SAMPLE_PERIOD`` s, the late commands minute by minute, and
    whether the bag is complete (:func:`recorder_realtime`).

    Returns the lines, the numbers (bench JSON key ``soak``: ``rss_mib`` ``{process:
    [MiB, ...]}``, ``late_fraction_per_minute``, ``bag_complete``, ``seconds``,
    ``rss_period_s``) and the CPU per step [us] of each process.
    """
    rate = 1000.0
    run = realtime_run(params_file, log_dir, rate, seconds, record=True, tag='soak',
                       rss_period=SOAK_SAMPLE_PERIOD)
    loss_lines, complete = recorder_realtime(run)
    shutil.rmtree(run['bag'], ignore_errors=True)
    late = late_per_minute(run['sim_reports'], run['steps'], rate)
    rss = run['rss_mib']
    lines = [f'soak: realtime {rate:g} Hz + sea_record, {seconds:g} s: {run["late"]} late of '
             f'{run["steps"]} steps ({100.0 * run["late_fraction"]:.3f} %); exit codes '
             f'{run["codes"]}',
             f'  resident memory (VmRSS every {SOAK_SAMPLE_PERIOD:g} s, '
             f'{len(rss["sim"])} samples):']
    for name, samples in rss.items():
        if samples:
            lines.append(f'    {name:10s} first {samples[0]:6.1f} MiB, last {samples[-1]:6.1f} '
                         f'MiB, max {max(samples):6.1f} MiB: growth '
                         f'{samples[-1] - samples[0]:+.1f} MiB')
    lines.append(f'  late commands per minute: first {100.0 * late[0]:.3f} %, last '
                 f'{100.0 * late[-1]:.3f} % ({len(late)} minute{"s" if len(late) > 1 else ""}: '
                 + ' '.join(f'{100.0 * x:.3f}' for x in late) + ' %)')
    lines.append(f'  bag complete: {"yes" if complete else "NO"} (every step between the '
                 'simulator\'s first and last /diagnostics in the bag on each of its topics, '
                 'a controller_state for every controller tick)')
    lines += loss_lines[1:]
    return lines, {'seconds': seconds, 'rss_period_s': SOAK_SAMPLE_PERIOD, 'rss_mib': rss,
                   'late_fraction_per_minute': late, 'bag_complete': complete}, \
        run['cpu_per_step_us']


# -- no input stops the loop: the long fuzz and fault campaigns --------------------------------

def fuzz_campaign(params_file: str, log_dir: str, parameter_sets: int,
                  messages: int) -> tuple[list[str], dict]:
    """The fuzz campaigns of test_fuzz.py at length (sea_bringup.fuzz), against both nodes.

    Returns the printed lines and the numbers (bench JSON key ``fuzz``).
    """
    import random

    from . import fuzz
    from .client import Parameters, client_node

    args = ['--params-file', params_file]
    lines, numbers = [], {'parameter_sets': 0, 'parameter_violations': 0, 'messages': 0,
                          'bad_commands': 0, 'node_deaths': 0}
    for node, share in (('sea_control_node', 0.9), ('sea_plant_sim_node', 0.1)):
        with client_node() as client, NodeProcess(node, node, args, log_dir,
                                                  tag=f'fuzz_{node}') as process:
            stats = fuzz.parameter_fuzz(Parameters(client, f'/{node}'), process.is_running,
                                        random.Random(1),
                                        sets_at_least=int(share * parameter_sets))
            died = not process.is_running()
        violations = stats['violations']
        numbers['parameter_sets'] += stats['sets']
        numbers['parameter_violations'] += len(violations)
        numbers['node_deaths'] += died
        lines.append(f'fuzz: {node:18s} {stats["sets"]:6d} parameter sets '
                     f'({stats["accepted"]} accepted) in {stats["seconds"]:.0f} s: '
                     f'{len(violations)} violations, {"died" if died else "alive"}')
        lines += [f'  violation: {v}' for v in violations[:5]]
    # Each odd pair costs 2 messages, a valid pair after every tenth 0.2 more, plus the
    # references (a fifth of the pairs): 2.4 messages a pair toward the controller; a tenth
    # of the total goes to the simulator as odd commands.
    pairs = int(0.9 * messages / 2.4) + 1
    with client_node() as client, NodeProcess('sea_control_node', 'sea_control_node', args,
                                              log_dir, tag='fuzz_messages') as process:
        stats = fuzz.controller_message_campaign(
            client, process.is_running, random.Random(3), pairs,
            pairs // 5, current_limit=controller_from_mapping(
                load_parameter_file(params_file, 'sea_control_node')).current_limit)
    bad = stats['nonfinite_commands'] + stats['commands_over_limit']
    numbers['messages'] += stats['messages']
    numbers['bad_commands'] += bad
    numbers['node_deaths'] += not stats['alive']
    lines.append(f'fuzz: sea_control_node   {stats["messages"]:6d} odd measurements and '
                 f'references: {stats["commands"]} commands, {bad} not finite or over the '
                 f'limit, {"alive" if stats["alive"] else "died"}, '
                 f'{"still answering" if stats["answered_after"] else "NOT answering"}')
    limit = 30.0
    with client_node() as client, NodeProcess(
            'sea_plant_sim_node', 'sea_plant_sim_node',
            args + ['-p', 'time_mode:=realtime', '-p', 'rate_hz:=1000.0',
                    '-p', f'nonideal.amplifier_current_limit:={limit}'],
            log_dir, tag='fuzz_commands') as process:
        stats = fuzz.simulator_command_campaign(
            client, process.is_running, random.Random(4),
            max(messages - numbers['messages'], 1000), limit, COMMAND_WATCHDOG)
    bad = stats['nonfinite_applied'] + stats['applied_over_limit']
    numbers['messages'] += stats['messages']
    numbers['bad_commands'] += bad
    numbers['node_deaths'] += not stats['alive']
    numbers['watchdog_zero_after_s'] = stats['zero_after_s']
    zero = ('never' if stats['zero_after_s'] is None
            else f'{1e3 * stats["zero_after_s"]:.0f} ms after the last')
    lines.append(f'fuzz: sea_plant_sim_node {stats["messages"]:6d} odd commands: '
                 f'{stats["steps"]} steps, {bad} applied currents not finite or over the '
                 f'limit, {"alive" if stats["alive"] else "died"}; zero current {zero} '
                 f'(command_watchdog {1e3 * COMMAND_WATCHDOG:.0f} ms)')
    return lines, numbers


def fault_campaign(params_file: str, log_dir: str, rounds: int) -> tuple[list[str], dict]:
    """kill -9 of either node at random moments in realtime at 1 kHz, then its restart
    (sea_bringup.fuzz.fault_campaign). Returns the lines and the numbers (JSON ``faults``:
    ``random`` and ``settled``, each per node)."""
    import random

    from . import fuzz
    from .client import client_node

    sensor_timeout, watchdog = 0.1, COMMAND_WATCHDOG
    args = ['--params-file', params_file]
    count = {'controller': 0, 'simulator': 0}

    def start(name, package, extra):
        def started():
            count[name] += 1
            return NodeProcess(package, package, args + extra, log_dir,
                               tag=f'faults_{name}_{count[name]}').start()
        return started
    lines, results = [], {}
    # At random moments (0-0.5 s after the loop runs again), then with 3 s more after each
    # restart: a simulator killed soon after the controller's restart can block the
    # controller in a synchronous Fast DDS publish (sea_bringup.fuzz.fault_campaign).
    for case, settle in (('random', 0.0), ('settled', 3.0)):
        with client_node() as client:
            result = fuzz.fault_campaign(
                client,
                start('controller', 'sea_control_node', [
                    '-p', 'control_rate_hz:=1000.0', '-p', f'sensor_timeout:={sensor_timeout}']),
                start('simulator', 'sea_plant_sim_node', [
                    '-p', 'time_mode:=realtime', '-p', 'rate_hz:=1000.0',
                    '-p', 'environment.torque_profile:=step',
                    '-p', 'environment.torque_amplitude:=1.0',
                    '-p', f'command_watchdog:={watchdog}']),
                random.Random(5), rounds, watchdog, sensor_timeout, settle=settle)
        for name, limit, what in (('controller', watchdog, 'applied current zero (ground truth)'),
                                  ('simulator', sensor_timeout, 'zero current commanded')):
            stats = result[name]
            delays = [d for d in stats['zero_delays_s'] if d is not None]
            stats['zero_within_limit'] = sum(d <= limit for d in delays)
            stats['zero_delay_max_s'] = max(delays) if delays else None
            worst = f'{1e3 * max(delays):.0f} ms' if delays else '-'
            lines.append(f'faults ({case}): kill -9 of the {name:10s} x {stats["kills"]:2d}: '
                         f'{what} after {len(delays)} (within {1e3 * limit:.0f} ms: '
                         f'{stats["zero_within_limit"]}, worst {worst}); control resumed '
                         f'after {stats["resumed"]} restarts')
        results[case] = result
    return lines, results


def map_speed(params_file: str, gain_sets: int) -> tuple[list[str], dict]:
    """Gain sets per second of each part of the stability and passivity map, per DOB case.

    The gains are log-uniform over the default map ranges (Kpi 1 to 1e4 N*m/rad, Kdi 0.1 to
    1e3 N*m*s/rad); the continuous verdict runs on ``gain_sets`` of them, the slower parts on
    a tenth (poles, passivity) or a twentieth (discrete).
    """
    from sea_core import stability_map as sm
    from sea_core.model import ClosedLoopModel

    config = controller_from_mapping(load_parameter_file(params_file, 'sea_control_node'),
                                     others='ignore')
    rng = np.random.default_rng(10)
    kpi = 10.0 ** rng.uniform(0.0, 4.0, gain_sets)
    kdi = 10.0 ** rng.uniform(-1.0, 3.0, gain_sets)
    lines, results = [], {}

    def rate(function, count):
        function(kpi[:min(count, 100)], kdi[:min(count, 100)])     # warm-up
        start = time.perf_counter()
        function(kpi[:count], kdi[:count])
        return count / (time.perf_counter() - start)
    for dob in (True, False):
        model = sm.GainMapModel.build(config, dob)
        case = {
            'continuous_verdict': rate(lambda p, d: sm.continuous_verdicts(model, p, d),
                                       gain_sets),
            'continuous_poles': rate(lambda p, d: sm.continuous_poles(model, p, d),
                                     max(gain_sets // 10, 1)),
            'discrete_verdict': rate(lambda p, d: sm.discrete_verdicts(model, p, d),
                                     max(gain_sets // 20, 1)),
            'passivity': rate(lambda p, d: sm.passivity(model, p, d),
                              max(gain_sets // 10, 1)),
        }

        def per_point(p, d):
            for a, b in zip(p, d):
                ClosedLoopModel(config.nominal, config.replace(Kpi=a, Kdi=b), dob=dob,
                                derivative_filters=True).stability()
        case['per_point_model'] = rate(per_point, 200)
        results[f'dob_{"on" if dob else "off"}'] = case
        lines.append(f'map, DOB {"on " if dob else "off"}: continuous verdict '
                     f'{case["continuous_verdict"]:9.0f} gain sets/s ({gain_sets}), poles '
                     f'{case["continuous_poles"]:8.0f}/s, discrete verdict '
                     f'{case["discrete_verdict"]:7.0f}/s, passivity (1000 frequencies) '
                     f'{case["passivity"]:7.0f}/s; per point with ClosedLoopModel '
                     f'{case["per_point_model"]:5.0f}/s')
    results['gain_sets'] = gain_sets
    return lines, results


SECTIONS = ('pingpong', 'compute', 'many_joints', 'lockstep', 'realtime', 'analysis',
            'recorder', 'soak', 'fuzz', 'faults', 'map')
#: What each section measures (the epilog of ``sea_bench --help``).
SECTIONS_HELP = '''\
sections:
- the yardstick (pingpong, run first): round trips per second of the bare rclpy
  ping-pong, two processes with one std_msgs/Float64 each way (sea_pingpong, the
  loop topics' QoS, SingleThreadedExecutor), median and p99 round trip;
- the controller's compute time per tick (sea_core, median and p99) and the simulated
  actuator's per step;
- many_joints: the tick time per sample of sea_core's ControllerBank for N = 1, 5, 25
  and 100 joints (issue 9), and the step time of its ActuatorBank, in-process; then the
  two nodes with N copies of the params file's joint: lockstep steps per second and the
  late fraction in realtime at 1 kHz, per N;
- closed-loop steps per second in lockstep at 5 kHz between the two processes: every topic
  every step, the monitoring topics every 10th step (monitor_decimation,
  state_decimation), and every step with sea_record beside the nodes (as
  sea_experiment starts it); each rate also as a share of the ping-pong's;
- the share of late commands in realtime mode at 1, 2 and 5 kHz over 60 s, each without and
  with sea_record beside the nodes, and the controller's reaction time at 1 kHz;
- for each lockstep and realtime run the CPU time per step of each node process (user +
  system of /proc/<pid>/stat, over the run's steps: from its first joint state in
  lockstep, from the simulator's first /diagnostics in realtime, so that the processes'
  start-up, some 1.5 s of CPU for the controller, is not counted);
- the analyser's speed: messages per second of sea_analysis.analyze.analyse (the reading
  part alone, and the whole analysis) over a bag of 60 s of sim time at 5 kHz. The bag is
  synthesized offline, not recorded (a recorded run that long takes some 15 min in lockstep):
  the ROS-free closed loop (SimulatedActuator + DobImpedanceController, a few
  reference steps) fills the messages as the two nodes fill them, rclpy serializes them
  and the recorder's own writer (sea_bagfile.writer.BagWriter) writes the bag, with the
  schemas, the channels' QoS metadata and the times sea_record gives them
  (--analysis-bag reads a given bag instead); beside it the independent readers' rates on
  the same bag (mcap-ros2-support; rosbags when it is installed);
- the recorder's lost messages (goal: none), sea_record beside the nodes: in lockstep at
  5 kHz, the distinct per-step stamps of each topic in the bag against the steps the
  simulator took; in realtime at 1 kHz, the stamps in the bag against the simulator's own
  step counts (window by window between its /diagnostics reports) and the controller's
  tick count; with the recorder's own received / written / lost in transport counts from its
  final report. These are the bags of the recorded lockstep run and of the recorded 1 kHz
  realtime run when those sections run (nothing is run twice), else runs of their own
  (--recorder-lockstep-seconds, --recorder-realtime-seconds);
- soak: 10 min realtime at 1 kHz with the recorder: the resident memory of the three
  processes every 10 s, the late commands minute by minute, and whether the bag is complete.

- no input stops the loop (fuzz): >= 10,000 parameter sets through the parameter
  services of both nodes and >= 100,000 odd messages at them (sea_bringup.fuzz, the
  campaigns of test_fuzz.py at length), with the violations counted;
- faults (faults): kill -9 of the controller and of the simulator at random moments of
  a realtime run at 1 kHz, the time to zero current, and whether control resumes after a
  restart.

- the stability and passivity map (map, sea_core.stability_map): gain sets per second
  of the continuous verdict over 200,000 random (Kpi, Kdi) of the default map ranges, DOB on
  and off, and apart from it the continuous poles (batch eigenvalues), the discrete verdict
  at the control rate and the passivity minimum over the default band; beside them the
  per-point check (ClosedLoopModel) the batch replaces.

--sections picks some of them; the durations and counts are options; --json writes
the numbers of the sections run (see its help for the keys).
'''
#: [Hz] The realtime section's rates.
REALTIME_RATES = (1000.0, 2000.0, 5000.0)


def main(argv=None) -> int:
    """Command line of ``sea_bench``."""
    parser = argparse.ArgumentParser(prog='sea_bench', description=__doc__.splitlines()[0],
                                     epilog=SECTIONS_HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--params-file', required=True,
                        help='parameter file for both nodes (e.g. config/valkyrie_hip.yaml)')
    parser.add_argument('--pingpong-seconds', type=float, default=10.0,
                        help='length of the ping-pong measurement (default: %(default)s s)')
    parser.add_argument('--realtime-seconds', type=float, default=60.0,
                        help='length of each realtime run, %s Hz, each without and with the '
                             'recorder (default: %%(default)s s)'
                             % ', '.join(f'{r:g}' for r in REALTIME_RATES))
    parser.add_argument('--lockstep-seconds', type=float, default=4.0,
                        help='simulated time of each lockstep run (default: %(default)s s)')
    parser.add_argument('--many-joints-lockstep-seconds', type=float, default=6.0,
                        help='simulated time of each lockstep run of the many_joints section '
                             '(default: %(default)s s)')
    parser.add_argument('--many-joints-realtime-seconds', type=float, default=20.0,
                        help='length of each realtime 1 kHz run of the many_joints section '
                             '(default: %(default)s s)')
    parser.add_argument('--analysis-seconds', type=float, default=60.0,
                        help='simulated time of the synthesized bag the analyser reads '
                             '(default: %(default)s s)')
    parser.add_argument('--analysis-bag', metavar='PATH',
                        help='bag the analysis section reads instead of a synthesized one '
                             '(e.g. the Fig. 9 bag of make demo) (default: synthesize one)')
    parser.add_argument('--recorder-lockstep-seconds', type=float, default=10.0,
                        help='simulated time of the recorded lockstep run of the recorder '
                             'section when the lockstep section does not run (it shows the '
                             'bag of that section\'s recorded run) (default: %(default)s s)')
    parser.add_argument('--recorder-realtime-seconds', type=float, default=30.0,
                        help='length of the recorded realtime run at 1 kHz of the recorder '
                             'section when the realtime section does not run (it shows the '
                             'bag of that section\'s recorded 1 kHz run) (default: '
                             '%(default)s s)')
    parser.add_argument('--soak-seconds', type=float, default=600.0,
                        help='length of the soak run, realtime at 1 kHz with the recorder '
                             '(default: %(default)s s)')
    parser.add_argument('--fuzz-parameter-sets', type=int, default=10000,
                        help='parameter sets of the fuzz campaign, both nodes (default: '
                             '%(default)s)')
    parser.add_argument('--fuzz-messages', type=int, default=100000,
                        help='odd messages of the fuzz campaign (default: %(default)s)')
    parser.add_argument('--fault-rounds', type=int, default=20,
                        help='kill -9 rounds of the fault campaign, alternating the nodes '
                             '(default: %(default)s)')
    parser.add_argument('--map-gain-sets', type=int, default=200000,
                        help='random gain sets of the map section\'s continuous verdict '
                             '(default: %(default)s)')
    parser.add_argument('--json', metavar='PATH',
                        help='also write the numbers as JSON, those of the sections run: '
                             'pingpong_round_trips_per_s (pingpong); lockstep_steps_per_s, '
                             'lockstep_recorded_steps_per_s (lockstep); realtime_late_fraction, '
                             'realtime_recorded_late_fraction (by rate in Hz, "1000"), '
                             'reaction_time_us (1 kHz, no recorder) (realtime); '
                             'analysis_messages_per_s, analysis_decoded_per_s, '
                             'analysis_whole_messages_per_s, analysis_peer_messages_per_s '
                             '(analysis); '
                             'cpu_per_step_us (by run: lockstep, lockstep_recorded, '
                             'realtime_1000, realtime_1000_recorded, ..., soak) (lockstep, '
                             'realtime, recorder, soak); many_joints (by joint count, "25": '
                             'lockstep_steps_per_s, realtime_1khz_late_fraction, '
                             'tick_us, tick_us_half_dob_off, sim_step_us, '
                             'sim_step_us_friction_noise_hand); soak; fuzz; faults; '
                             'map_gain_sets_per_s (the continuous verdict, the slower DOB '
                             'case) and map (each part\'s rate per DOB case) (map)')
    parser.add_argument('--sections', default=','.join(SECTIONS),
                        help='comma-separated sections to run, of ' + ', '.join(SECTIONS) +
                             ' (default: all; they run in this order whatever the order given; '
                             'pingpong first, as the yardstick of the lockstep rates)')
    args = parser.parse_args(argv)
    if not os.path.isfile(args.params_file):
        print(f'sea_bench: error: parameter file {args.params_file!r} does not exist',
              file=sys.stderr)
        return 2
    sections = [name.strip() for name in args.sections.split(',') if name.strip()]
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown or not sections:
        print(f'sea_bench: error: --sections {args.sections!r}: unknown section(s) '
              f'{", ".join(unknown) or "none given"}; choose from {", ".join(SECTIONS)}',
              file=sys.stderr)
        return 2
    for name in ('pingpong_seconds', 'realtime_seconds', 'lockstep_seconds', 'analysis_seconds',
                 'many_joints_lockstep_seconds', 'many_joints_realtime_seconds',
                 'recorder_lockstep_seconds', 'recorder_realtime_seconds', 'soak_seconds',
                 'fuzz_parameter_sets', 'fuzz_messages', 'fault_rounds', 'map_gain_sets'):
        if not getattr(args, name) > 0:
            print(f'sea_bench: error: --{name.replace("_", "-")} must be > 0', file=sys.stderr)
            return 2
    if args.analysis_bag is not None and not os.path.exists(args.analysis_bag):
        print(f'sea_bench: error: --analysis-bag {args.analysis_bag!r} does not exist',
              file=sys.stderr)
        return 2
    if args.json and not os.path.isdir(os.path.dirname(os.path.abspath(args.json))):
        print(f'sea_bench: error: --json {args.json!r}: its folder does not exist',
              file=sys.stderr)
        return 2
    numbers = {}
    cpu = {}    # bench JSON cpu_per_step_us: {run: {process: us}}

    def show_cpu(run_name, per_step):
        cpu[run_name] = per_step
        print(_cpu_line(per_step), flush=True)
    started = time.monotonic()
    print(f'sea_bench on {platform.node()}: {os.cpu_count()} cores, '
          f'{platform.processor() or platform.machine()}, Python {platform.python_version()}; '
          'load average ' + ' '.join(f'{v:.2f}' for v in os.getloadavg()), flush=True)
    with tempfile.TemporaryDirectory(prefix='sea_bench_') as log_dir:
        pingpong = None
        if 'pingpong' in sections:
            line, result = pingpong_rate(log_dir, args.pingpong_seconds)
            print(line, flush=True)
            pingpong = numbers['pingpong_round_trips_per_s'] = float(
                result['round_trips_per_s'])
        if 'compute' in sections:
            for line in compute_times():
                print(line, flush=True)
        if 'many_joints' in sections:
            lines, numbers['many_joints'] = many_joints()
            print('\n'.join(lines), flush=True)
            lines, loops = many_joints_loops(args.params_file, log_dir,
                                             args.many_joints_lockstep_seconds,
                                             args.many_joints_realtime_seconds, PER_JOINT)
            print('\n'.join(lines), flush=True)
            for n, figures in loops.items():
                numbers['many_joints'][n].update(figures)
        recorded = {}   # the recorded runs the recorder section shows: 'lockstep', 'realtime'
        if 'lockstep' in sections:
            runs = {}
            for name, record, decimation, label in (
                    ('lockstep', False, 1, 'every topic every step'),
                    ('lockstep_decimated', False, 10, 'monitoring every 10th step'),
                    ('lockstep_recorded', True, 1, 'every step + sea_record')):
                run = runs[name] = lockstep_run(args.params_file, log_dir, args.lockstep_seconds,
                                                record, decimation=decimation)
                if not record and run['codes'] != {'sim': 0, 'controller': 0}:
                    raise RuntimeError(f'{name}: exit codes {run["codes"]}')
                print(lockstep_line(run, label, pingpong), flush=True)
                show_cpu(name, run['cpu_per_step_us'])
            plain, with_recorder = runs['lockstep'], runs['lockstep_recorded']
            recorded['lockstep'] = with_recorder
            numbers['lockstep_steps_per_s'] = plain['steps_per_s']
            numbers['lockstep_recorded_steps_per_s'] = with_recorder['steps_per_s']
            ratios = ('' if pingpong is None else
                      f'; of ping-pong {plain["steps_per_s"] / pingpong:.2f} and '
                      f'{with_recorder["steps_per_s"] / pingpong:.2f}')
            print(f'lockstep: {plain["steps_per_s"]:.0f} steps/s without the '
                  f'recorder, {with_recorder["steps_per_s"]:.0f} with it '
                  f'({with_recorder["steps_per_s"] / plain["steps_per_s"]:.2f}){ratios}',
                  flush=True)
        if 'realtime' in sections:
            numbers['realtime_late_fraction'] = {}
            numbers['realtime_recorded_late_fraction'] = {}
            for rate in REALTIME_RATES:
                for record in (False, True):
                    run = realtime_run(args.params_file, log_dir, rate, args.realtime_seconds,
                                       record=record)
                    print(realtime_line(run), flush=True)
                    show_cpu(f'realtime_{rate:g}{"_recorded" if record else ""}',
                             run['cpu_per_step_us'])
                    key = 'realtime_recorded_late_fraction' if record else \
                        'realtime_late_fraction'
                    numbers[key][f'{rate:g}'] = run['late_fraction']
                    if rate == 1000.0 and not record:
                        numbers['reaction_time_us'] = run['reaction_time_us']
                    if record and rate == 1000.0:
                        recorded['realtime'] = run
                    elif record:
                        shutil.rmtree(run['bag'], ignore_errors=True)
        if 'analysis' in sections:
            with tempfile.TemporaryDirectory(prefix='sea_bench_bag_') as bag_dir:
                lines, analysis = analysis_speed(args.params_file, bag_dir,
                                                 args.analysis_seconds, args.analysis_bag)
                print('\n'.join(lines), flush=True)
                numbers.update(analysis)
        if 'recorder' in sections:
            if 'lockstep' not in recorded:
                run = recorded['lockstep'] = lockstep_run(
                    args.params_file, log_dir, args.recorder_lockstep_seconds, record=True,
                    tag='recorder_lockstep')
            else:
                print('recorder, lockstep: the lockstep section\'s recorded run', flush=True)
            for line in recorder_lockstep(recorded['lockstep']):
                print(line, flush=True)
            if 'lockstep' not in sections:
                show_cpu('recorder_lockstep', run['cpu_per_step_us'])
            if 'realtime' not in recorded:
                run = recorded['realtime'] = realtime_run(
                    args.params_file, log_dir, 1000.0, args.recorder_realtime_seconds,
                    record=True, tag='recorder_realtime_1000')
            else:
                print('recorder, realtime: the realtime section\'s recorded 1 kHz run',
                      flush=True)
            lines, _ = recorder_realtime(recorded['realtime'])
            print('\n'.join(lines), flush=True)
            if 'realtime' not in sections:
                show_cpu('recorder_realtime_1000', run['cpu_per_step_us'])
        for run in recorded.values():
            shutil.rmtree(run['bag'], ignore_errors=True)
        if 'soak' in sections:
            lines, numbers['soak'], per_step = soak(args.params_file, log_dir,
                                                    args.soak_seconds)
            print('\n'.join(lines), flush=True)
            show_cpu('soak', per_step)
        if 'fuzz' in sections:
            lines, numbers['fuzz'] = fuzz_campaign(args.params_file, log_dir,
                                                   args.fuzz_parameter_sets, args.fuzz_messages)
            print('\n'.join(lines), flush=True)
        if 'faults' in sections:
            lines, numbers['faults'] = fault_campaign(args.params_file, log_dir,
                                                      args.fault_rounds)
            print('\n'.join(lines), flush=True)
        if 'map' in sections:
            lines, numbers['map'] = map_speed(args.params_file, args.map_gain_sets)
            numbers['map_gain_sets_per_s'] = min(
                numbers['map'][case]['continuous_verdict'] for case in ('dob_on', 'dob_off'))
            print('\n'.join(lines), flush=True)
    if cpu:
        numbers['cpu_per_step_us'] = cpu
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(numbers, stream, indent=2)
            stream.write('\n')
    print(f'sea_bench: {time.monotonic() - started:.0f} s in all; load average now '
          + ' '.join(f'{v:.2f}' for v in os.getloadavg()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
