"""``main()`` of a SEA node: init, spin, and a clean stop on Ctrl-C or SIGTERM.

rclpy's own signal handler shuts the context down before ``finally`` runs, and a node can then
no longer publish its last, safe command. So the nodes install their own SIGINT/SIGTERM
handlers, which only ask the spin loop to end; the node's ``stop()`` then still publishes
(zero current), and the process exits 0 without a traceback.
"""

from __future__ import annotations

import gc
import signal
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sea_core.params import ChoiceSpec, SeaParameterError

__all__ = ['run_node', 'EXECUTOR_SPEC']

#: Table row of a node without a control thread (the recorder): which rclpy executor spins
#: it. The two control nodes always take the EventsExecutor: their loop runs in a HotPath
#: thread, and rclpy's Python SingleThreadedExecutor beside such a thread slowed the lockstep
#: loop from about 1,800 to 36 steps/s here.
EXECUTOR_SPEC = ChoiceSpec('executor', str, default='events', unit='-', read_only=True,
                           description='rclpy executor: events '
                           '(rclpy.experimental.EventsExecutor, about twice the lockstep rate '
                           'here) or single_threaded (rclpy\'s SingleThreadedExecutor)',
                           choices=('events', 'single_threaded'))


def _executor(node: Node):
    kind = (node.get_parameter(EXECUTOR_SPEC.name).value
            if node.has_parameter(EXECUTOR_SPEC.name) else EXECUTOR_SPEC.default)
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(factory: Callable[[], Node], program: str, args=None,
             drain: Callable | None = None) -> int:
    """Build the node with ``factory`` and spin it until a signal or shutdown.

    Parameters
    ----------
    factory : callable
        Returns the node; may raise ``SeaParameterError`` for bad startup parameters.
    program : str
        Name used in the one-line error message.
    args : list of str, optional
        Command-line arguments (``--ros-args ...``); ``sys.argv`` when None.
    drain : callable, optional
        ``drain(executor, node, signals)``, called once the spin loop has ended and before
        the node is stopped, to go on spinning a while (the recorder takes what is already
        delivered); ``signals()`` is the number of SIGINT/SIGTERM received so far.

    Returns
    -------
    int
        0 after a clean stop, 2 when the parameters were refused at startup.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = {'signals': 0}

    def request_stop(signum, frame):   # noqa: ARG001 - signal handler signature
        stop['signals'] += 1

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        try:
            node = factory()
        except SeaParameterError as error:
            print(f'{program}: error: {error}', file=sys.stderr)
            return 2
        executor = _executor(node)
        executor.add_node(node)
        # What startup built (rclpy, numpy, scipy: ~125,000 objects) lives as long as the
        # process: out of the collector's sight, so a full collection in the loop walks only
        # what the loop made (34 ms -> well under 1 ms here).
        gc.collect()
        gc.freeze()
        # A node may end by itself (the simulator after its duration): ``node.finished``.
        while not stop['signals'] and rclpy.ok() and not getattr(node, 'finished', False):
            # Short timeout so a signal is seen promptly even when nothing arrives.
            executor.spin_once(timeout_sec=0.05)
        if drain is not None:
            drain(executor, node, lambda: stop['signals'])
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            stop_node = getattr(node, 'stop', None)
            if stop_node is not None and rclpy.ok():
                stop_node()
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
