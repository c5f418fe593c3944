"""``main()`` of a SEA node: init, spin, and a clean stop on Ctrl-C or SIGTERM.

rclpy's own signal handler shuts the context down before ``finally`` runs, and a node can then
no longer publish its last, safe command. Worse, it acts from a thread of its own (rclpy's
deferred signal handler, ``rclpy/src/rclpy/signal_handler.cpp``) while the main thread goes
on: it triggers the executors' signal guard conditions, walking their list without a lock,
then shuts every context down (``rcl_shutdown``). A main thread that meanwhile builds its next
wait set on that context fails (``RCLError: ... the given context is not valid``, exit 1), and
one that already tears down can crash (``executor.shutdown()`` frees the guard condition and
the list the other thread walks: SIGSEGV, exit -11, as ``sea_pingpong --role pong``, which
kept rclpy's handlers, once did in ``make bench``). So every process of the stack installs
:class:`StopSignals` instead, which only asks the spin loop to end: the thread that spins is
the one that stops the node (which still publishes its zero current), destroys it and shuts
rclpy down, and the process exits 0 without a traceback.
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

__all__ = ['run_node', 'StopSignals', 'EXECUTOR_SPEC']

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


class StopSignals:
    """SIGINT and SIGTERM counted, not acted on, while in the ``with`` block.

    Use with ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)`` (see the
    module's docstring: rclpy's own handlers act from another thread). Calling the object gives
    the number of signals received so far; the spin loop ends on the first. The handlers that
    were installed before come back at the end of the block.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.count = 0
        self._previous = {}

    def _received(self, signum, frame):   # noqa: ARG002 - signal handler signature
        self.count += 1

    def __call__(self) -> int:
        return self.count

    def __enter__(self) -> 'StopSignals':
        self._previous = {sig: signal.signal(sig, self._received) for sig in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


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
    with StopSignals() as signals:
        return _spin(factory, program, drain, signals)


def _spin(factory, program: str, drain, signals: StopSignals) -> int:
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
        while not signals() and rclpy.ok() and not getattr(node, 'finished', False):
            # Short timeout so a signal is seen promptly even when nothing arrives.
            executor.spin_once(timeout_sec=0.05)
        if drain is not None:
            drain(executor, node, signals)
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
