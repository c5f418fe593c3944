"""CPU time of the node processes over a run's steps (``/proc/<pid>/stat``)."""

from __future__ import annotations

__all__ = []


def _cpu_seconds(processes: dict) -> dict:
    """``{name: CPU time so far [s]}`` of each (running or ended, unreaped) process."""
    return {name: process.cpu_seconds() for name, process in processes.items()}


def _cpu_per_step(before: dict, after: dict, steps: int) -> dict:
    """``{name: CPU time per step [us]}`` over a window of ``steps`` steps."""
    return {name: 1e6 * (after[name] - before[name]) / max(steps, 1) for name in after}


def _cpu_line(per_step: dict) -> str:
    return '  CPU per step: ' + ', '.join(f'{name} {value:.0f} us'
                                          for name, value in per_step.items())
