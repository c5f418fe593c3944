"""sea_bench: the stack's speed on this machine, as numbers (a benchmark, not a test).

- the controller's compute time per tick (sea_core, median and p99) and the simulated
  actuator's per step;
- closed-loop steps per second in lockstep at 5 kHz between the two processes, with each
  executor the nodes can spin on;
- the share of late commands in realtime mode at 1 kHz and at 5 kHz over 30 s.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray

from sea_core.actuator import EnvironmentConfig, NonIdealities, SimulatedActuator
from sea_core.controller import DobImpedanceController
from sea_core.params import ControllerConfig, PlantParameters
from sea_ros_common import interfaces as io

from .client import wait_for
from .processes import NodeProcess
from .session import LockstepSession

__all__ = ['main']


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


def lockstep_rate(params_file: str, log_dir: str, executor: str, duration: float) -> str:
    """Steps per second of a lockstep run, as a third subscriber of joint_states sees it."""
    with LockstepSession(params_file, duration, log_dir, tag=f'lockstep_{executor}',
                         controller_args=['-p', f'executor:={executor}'],
                         sim_args=['-p', f'executor:={executor}']) as run:
        run.publish_reference(0.1, 0.05)
        run.start_simulator()
        run.wait_until(0.0, timeout=120.0)
        first = time.monotonic()
        codes = run.wait_done()
        last = time.monotonic()
        count = len(run.states)
    if codes != {'sim': 0, 'controller': 0}:
        raise RuntimeError(f'exit codes {codes}')
    return (f'lockstep 5 kHz, {executor:15s} {count / (last - first):7.0f} steps/s '
            f'({count} steps in {last - first:.1f} s)')


def realtime_late(params_file: str, log_dir: str, rate_hz: float, duration: float) -> str:
    """Share of late commands of a realtime run, from the simulator's final diagnostics."""
    from .client import client_node
    final = {}
    with client_node() as client:
        def on_diagnostics(msg):
            for status in msg.status:
                if 'sea_plant_sim_node' in status.name:
                    final.update({kv.key: kv.value for kv in status.values})
        client.node.create_subscription(DiagnosticArray, io.DIAGNOSTICS, on_diagnostics, 50)
        args = ['--params-file', params_file]
        with NodeProcess('sea_control_node', 'sea_control_node', args, log_dir,
                         tag=f'realtime_{rate_hz:g}_controller') as controller, \
                NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                            args + ['-p', 'time_mode:=realtime', '-p', f'rate_hz:={rate_hz}',
                                    '-p', f'duration:={duration}'], log_dir,
                            tag=f'realtime_{rate_hz:g}_sim') as sim:
            sim.wait(timeout=duration + 120.0)
            wait_for(lambda: final.get('steps') == str(int(round(duration * rate_hz))), 10.0,
                     'the simulator\'s final diagnostics')
            controller.stop()
    steps = int(final['steps'])
    late = int(final['late_commands'])
    return (f'realtime {rate_hz:5.0f} Hz, {duration:g} s: {late:6d} late of {steps} steps '
            f'({100.0 * late / steps:.2f} %)')


def main(argv=None) -> int:
    """Command line of ``sea_bench``."""
    parser = argparse.ArgumentParser(prog='sea_bench', description=__doc__.splitlines()[0])
    parser.add_argument('--params-file', required=True,
                        help='parameter file for both nodes (e.g. config/valkyrie_hip.yaml)')
    parser.add_argument('--realtime-seconds', type=float, default=30.0,
                        help='length of each realtime run (default: %(default)s s)')
    parser.add_argument('--lockstep-seconds', type=float, default=4.0,
                        help='simulated time of each lockstep run (default: %(default)s s)')
    args = parser.parse_args(argv)
    if not os.path.isfile(args.params_file):
        print(f'sea_bench: error: parameter file {args.params_file!r} does not exist',
              file=sys.stderr)
        return 2
    print(f'sea_bench on {platform.node()}: {os.cpu_count()} cores, '
          f'{platform.processor() or platform.machine()}, Python {platform.python_version()}')
    for line in compute_times():
        print(line, flush=True)
    with tempfile.TemporaryDirectory(prefix='sea_bench_') as log_dir:
        for executor in ('events', 'single_threaded'):
            print(lockstep_rate(args.params_file, log_dir, executor, args.lockstep_seconds),
                  flush=True)
        for rate in (1000.0, 5000.0):
            print(realtime_late(args.params_file, log_dir, rate, args.realtime_seconds),
                  flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
