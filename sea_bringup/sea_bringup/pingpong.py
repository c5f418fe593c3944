"""sea_pingpong: the bare rclpy ping-pong, the yardstick of the stack's lockstep rate.

Two processes, one ``std_msgs/Float64`` each way (:class:`Pong` echoes, :class:`Ping`
measures round trips), on rclpy's ``SingleThreadedExecutor`` with the QoS of the stack's
loop topics. A lockstep step is one such round trip between the simulator and the
controller, with bigger messages and the control work on top: its rate over this one shows
what the stack adds to rclpy's own.

``sea_pingpong --role pong &  sea_pingpong --role ping --seconds 10``
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Float64

from sea_ros_common.interfaces import LOOP_QOS
from sea_ros_common.runner import StopSignals

__all__ = ['main', 'PING_TOPIC', 'PONG_TOPIC']

PROGRAM = 'sea_pingpong'
PING_TOPIC = 'sea_ping'     # ping -> pong
PONG_TOPIC = 'sea_pong'     # pong -> ping, the same value back
#: [s] Resend period of the first message, until the pong's reader has matched ours too
#: (a reliable, volatile writer does not keep what it sent before that).
RESEND_PERIOD = 0.1
#: Round trips before the measured ones (the first go through DDS's slow paths).
WARMUP_ROUND_TRIPS = 100


class Pong(Node):
    """``--role pong``: echoes every message it gets on ``sea_ping`` at once on ``sea_pong``."""

    def __init__(self):
        super().__init__('sea_pong')
        self._pub = self.create_publisher(Float64, PONG_TOPIC, LOOP_QOS)
        self.create_subscription(Float64, PING_TOPIC, self._on_ping, LOOP_QOS)

    def _on_ping(self, msg: Float64) -> None:
        self._pub.publish(msg)


class Ping(Node):
    """Sends a numbered message and the next one when its echo is back (``--role ping``).

    It waits until both topics have matched, then runs back-to-back round trips (the next
    message leaves from the callback of the previous echo) for ``--seconds`` or ``--count``
    of them; :func:`main` prints one line and a JSON line (``round_trips``, ``seconds``,
    ``round_trips_per_s``, ``median_us``, ``p99_us``).

    Parameters
    ----------
    seconds : float or None
        Length of the measurement [s] (after the warm-up).
    count : int or None
        Number of measured round trips (instead of ``seconds``).
    """

    def __init__(self, seconds: float | None, count: int | None):
        super().__init__('sea_ping')
        self._pub = self.create_publisher(Float64, PING_TOPIC, LOOP_QOS)
        self._sub = self.create_subscription(Float64, PONG_TOPIC, self._on_pong, LOOP_QOS)
        self._seconds, self._count = seconds, count
        self._number = 0            # of the message in flight (its data)
        self._sent_at = 0           # [ns] perf_counter_ns at its publish
        self.last_echo = 0.0        # [s] monotonic time of the newest echo
        self.round_trips = []       # [ns] of the measured round trips
        self.started = self.ended = None    # [ns] of the measured window
        self.done = False

    def matched(self) -> bool:
        """True once each side's reader is seen from here."""
        return self._pub.get_subscription_count() > 0 and self._sub.get_publisher_count() > 0

    def send(self) -> None:
        """Publish the next number."""
        self._number += 1
        self._sent_at = time.perf_counter_ns()
        self._pub.publish(Float64(data=float(self._number)))

    def _on_pong(self, msg: Float64) -> None:
        now = time.perf_counter_ns()
        if msg.data != self._number:    # an echo of a resent first message
            return
        self.last_echo = time.monotonic()
        if self.started is not None:
            self.round_trips.append(now - self._sent_at)
        elif self._number >= WARMUP_ROUND_TRIPS:
            self.started = now
        if self.started is not None and (
                (self._count is not None and len(self.round_trips) >= self._count)
                or (self._seconds is not None and now - self.started >= self._seconds * 1e9)):
            self.ended, self.done = now, True
            return
        self.send()

    def summary(self) -> dict:
        """``round_trips``, ``seconds``, ``round_trips_per_s``, ``median_us``, ``p99_us``."""
        seconds = (self.ended - self.started) * 1e-9
        times = np.asarray(self.round_trips) * 1e-3
        return {'round_trips': len(times), 'seconds': seconds,
                'round_trips_per_s': len(times) / seconds,
                'median_us': float(np.median(times)), 'p99_us': float(np.percentile(times, 99))}


def _ping(node: Ping, executor, match_timeout: float, answer_timeout: float,
          stopped=lambda: False) -> dict:
    """The round trips, until ``node.done``; ``KeyboardInterrupt`` once ``stopped()``."""
    def spin_once(timeout_sec):
        if stopped():
            raise KeyboardInterrupt
        executor.spin_once(timeout_sec=timeout_sec)
    deadline = time.monotonic() + match_timeout
    while not node.matched():
        if time.monotonic() > deadline:
            raise TimeoutError(f'no {PONG_TOPIC} publisher and {PING_TOPIC} reader after '
                               f'{match_timeout:g} s (is sea_pingpong --role pong running, '
                               'with the same ROS_DOMAIN_ID?)')
        spin_once(0.05)
    # The first message again until an echo comes back.
    while not node.last_echo:
        if time.monotonic() > deadline:
            raise TimeoutError(f'no echo within {match_timeout:g} s')
        node.send()
        resend = time.monotonic() + RESEND_PERIOD
        while not node.last_echo and time.monotonic() < resend:
            spin_once(RESEND_PERIOD)
    while not node.done:
        spin_once(0.05)
        if time.monotonic() - node.last_echo > answer_timeout:
            raise TimeoutError(f'the pong stopped answering ({answer_timeout:g} s without '
                               'an echo)')
    return node.summary()


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f'{text!r} must be > 0')
        return value
    return parse


def main(argv=None) -> int:
    """Command line of ``sea_pingpong`` (``--ros-args ...`` go to rclpy).

    Both roles spin on rclpy's ``SingleThreadedExecutor``, with the QoS of the stack's loop
    topics (``sea_ros_common.interfaces.LOOP_QOS``: reliable, keep-last 1000, volatile).
    Discovery follows the environment, as for every process of the stack
    (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` keeps it on this machine).
    """
    argv = list(sys.argv if argv is None else [PROGRAM, *argv])
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.splitlines()[0])
    parser.add_argument('--role', required=True, choices=('ping', 'pong'),
                        help='ping: measure round trips; pong: echo until stopped')
    length = parser.add_mutually_exclusive_group()
    length.add_argument('--seconds', type=_positive(float),
                        help='ping: length of the measurement (default: 5 s)')
    length.add_argument('--count', type=_positive(int),
                        help='ping: number of measured round trips (instead of --seconds)')
    parser.add_argument('--match-timeout', type=_positive(float), default=60.0,
                        help='ping: wait this long for the pong (default: %(default)s s)')
    args = parser.parse_args(remove_ros_args(argv)[1:])
    if args.role == 'pong' and (args.seconds or args.count):
        parser.error('--seconds and --count are options of --role ping')
    if args.seconds is None and args.count is None:
        args.seconds = 5.0
    # Signals only end the spin loop (sea_ros_common.runner.StopSignals): rclpy's own
    # handlers act from a thread of their own, and once crashed the pong as it was stopped.
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    with StopSignals() as stopped:
        executor = SingleThreadedExecutor()
        node = Pong() if args.role == 'pong' else Ping(args.seconds, args.count)
        executor.add_node(node)
        try:
            if args.role == 'pong':
                while not stopped() and rclpy.ok():
                    executor.spin_once(timeout_sec=0.05)
                return 0
            result = _ping(node, executor, args.match_timeout, answer_timeout=5.0,
                           stopped=stopped)
        except (KeyboardInterrupt, ExternalShutdownException):
            return 0 if args.role == 'pong' else 130
        except TimeoutError as error:
            print(f'{PROGRAM}: error: {error}', file=sys.stderr)
            return 1
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    print(f'ping-pong (two processes, Float64 each way): {result["round_trips_per_s"]:.0f} '
          f'round trips/s, median {result["median_us"]:.0f} us, p99 {result["p99_us"]:.0f} us '
          f'({result["round_trips"]} round trips in {result["seconds"]:.1f} s)')
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
