"""The many_joints section: the banks' tick and step times per joint count, in-process, then the
two nodes with N copies of the params file's joint (lockstep rate, realtime late fraction)."""

from __future__ import annotations

import os
import time

import numpy as np
import yaml

from sea_core.actuator import EnvironmentConfig, NonIdealities
from sea_core.actuator_bank import ActuatorBank
from sea_core.controller_bank import ControllerBank
from sea_core.params import (ControllerConfig, PlantParameters, joint_prefixes,
                             load_parameter_file)

from sea_control_node.node import PER_JOINT_NAMES as CONTROL_PER_JOINT
from sea_core.simulator import JOINT_TABLES as SIM_JOINT_TABLES

from .compute import _percentiles
from .loops import _failed, lockstep_run, realtime_run

__all__ = ['PER_JOINT', 'JOINT_COUNTS', 'many_joints', 'joints_params_file',
           'many_joints_loops']


#: Each node's per-joint parameters (plain names), which joints_params_file copies per joint.
PER_JOINT = {'sea_control_node': CONTROL_PER_JOINT,
             'sea_plant_sim_node': tuple(prefix + spec.name for table, prefix in SIM_JOINT_TABLES
                                         for spec in table)}
#: The joint counts of the many_joints section (a limb, a Valkyrie, and beyond).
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
