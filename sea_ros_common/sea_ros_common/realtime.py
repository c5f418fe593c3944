"""What a node's control thread asks of the operating system: its core and its scheduler.

Both are levers measured in docs/performance.md (the loop's tick and jitter); both are optional. A
process that may not use ``SCHED_FIFO`` (no CAP_SYS_NICE, ``ulimit -r`` 0) or name a core gets
a one-line warning and goes on with the default scheduler: never a failure, as ros2_control's
controller_manager does for its update thread.
"""

from __future__ import annotations

import ctypes
import os

from sea_core.params import ParameterSpec

__all__ = ['REALTIME_TABLE', 'configure_thread']

_PR_SET_TIMERSLACK = 29     # prctl(2), linux/prctl.h

#: Rows both nodes declare for their control thread.
REALTIME_TABLE = (
    ParameterSpec('realtime_priority', int, default=0, unit='-', low=0, high=99, read_only=True,
                  description='SCHED_FIFO priority of the control thread (the simulator\'s in '
                  'realtime mode only; 0: the default scheduler); where the process may not, a '
                  'warning and the default scheduler'),
    ParameterSpec('cpu_core', int, default=-1, unit='-', low=-1, high=1023, read_only=True,
                  description='pin the control thread to this CPU core (the simulator\'s in '
                  'realtime mode only; -1: any core)'),
)


def configure_thread(priority: int, core: int) -> list[str]:
    """Pin the calling thread to ``core`` and give it SCHED_FIFO ``priority``.

    Linux applies both per thread when the target id is 0, so the executor's thread keeps
    the default scheduler. The thread's timer slack is always set to 1 ns (no privilege
    needed): the default 50 us slack let a timed wait end some 90 us late at the median here,
    40 us with it.

    Parameters
    ----------
    priority : int
        SCHED_FIFO priority, 1-99; 0 leaves the scheduler alone.
    core : int
        CPU index; -1 leaves the affinity alone.

    Returns
    -------
    list of str
        One-line warnings for what could not be done (empty when all was done).
    """
    warnings = []
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0)
    except (OSError, AttributeError):
        pass        # not Linux: the default slack
    if core >= 0:
        try:
            os.sched_setaffinity(0, {core})
        except (OSError, ValueError) as error:
            available = sorted(os.sched_getaffinity(0))
            warnings.append(f'cpu_core = {core}: cannot pin the control thread ({error}); '
                            f'it runs on any of cores {available}')
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError) as error:
            warnings.append(f'realtime_priority = {priority}: SCHED_FIFO not permitted '
                            f'({error}); the control thread keeps the default scheduler '
                            '(grant CAP_SYS_NICE or an rtprio limit to use it)')
    return warnings
