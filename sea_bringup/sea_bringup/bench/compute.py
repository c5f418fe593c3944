"""The compute section: per-call times of the controller tick and the actuator step, in-process."""

from __future__ import annotations

import time

import numpy as np

from sea_core.actuator import EnvironmentConfig, NonIdealities, SimulatedActuator
from sea_core.controller import DobImpedanceController
from sea_core.params import ControllerConfig, PlantParameters

__all__ = ['compute_times']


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
