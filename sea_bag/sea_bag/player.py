"""The player of ``sea_bag play``: the ``rosbag2_player`` node, its services and the paced loop.

- :class:`Playback` is the loop, free of ROS: it publishes the messages of a
  :class:`sea_bag.play.Plan` through plain callables at their due times, keeps the bag's
  clock (rate, pause, seek: rosbag2's ``TimeControllerClock``) and the lag statistics
  (:class:`LagStats`); the services reach it through :meth:`Playback.command`.
- :class:`PlayerNode` is the node: one publisher per topic with its recorded offer, the
  services of rosbag2's player (``~/pause``, ``~/resume``, ``~/toggle_paused``: std_srvs
  Empty; ``~/is_paused``, ``~/get_rate``, ``~/set_rate``, ``~/play_next``, ``~/seek``:
  sea_msgs with rosbag2_interfaces' names and fields), ``/clock`` with ``--clock``, the
  progress line.
- :func:`run` spins the node's services in a thread of their own and plays in the main
  thread.

The loop is lean because 35,000 messages/s leave some 28 us each, most of it rclpy's
publish: the bytes, the publish method and the bag time of every message are lists made before
the first publish; a message due now goes out with one subtraction, one multiplication and
one clock read; waiting for the next is a timed wait on an event (no spinning), which a
service request cuts short; commands are taken between messages, in the loop's thread, so
the loop keeps all its state to itself.
"""

from __future__ import annotations

import array
import bisect
import collections
import ctypes
import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Empty

from sea_msgs.srv import GetRate, IsPaused, PlayNext, Seek, SetRate
from sea_ros_common.runner import StopSignals

from .play import NODE_NAME, message_class

__all__ = ['LagStats', 'Playback', 'PlayerNode', 'qos_profile', 'run']

#: [s] Longest single wait: a signal or a command is seen at least this often.
_MAX_WAIT = 0.05
#: [s] How long a service waits for the loop to take its command.
_COMMAND_TIMEOUT = 5.0
#: [Hz] Progress line updates (on a terminal).
_PROGRESS_HZ = 10.0


class LagStats:
    """How late publishes were behind their due times: a histogram in 1 us bins to 100 ms,
    1 ms bins to 100 s (and one bin beyond), the largest and smallest exactly.

    Attributes
    ----------
    count : int
        Messages counted.
    max_ns, min_ns : int
        Largest and smallest lag [ns] (None before the first).
    seconds : float
        Wall time [s] of the paced stretches (pauses and delays left out).
    """

    FINE = 100_000          # 1 us bins: [0, 100 ms)
    COARSE = 99_900         # 1 ms bins: [100 ms, 100 s), then one bin for the rest

    def __init__(self):
        self.bins = np.zeros(self.FINE + self.COARSE + 1, dtype=np.int64)
        self.count = 0
        self.max_ns = None
        self.min_ns = None
        self.seconds = 0.0

    def add(self, lags_ns) -> None:
        """Count the lags [ns] of one stretch of paced publishes."""
        lags = np.asarray(lags_ns, dtype=np.float64)
        if not lags.size:
            return
        us = np.maximum(lags // 1000, 0)
        index = np.where(us < self.FINE, us,
                         self.FINE + np.minimum((us - self.FINE) // 1000, self.COARSE))
        self.bins += np.bincount(index.astype(np.int64), minlength=self.bins.size)
        self.count += int(lags.size)
        high, low = int(lags.max()), int(lags.min())
        self.max_ns = high if self.max_ns is None else max(self.max_ns, high)
        self.min_ns = low if self.min_ns is None else min(self.min_ns, low)

    def percentile_us(self, share: float) -> float:
        """Upper edge [us] of the bin that holds the ``share`` quantile (0 < share <= 1):
        to 1 us below 100 ms, to 1 ms below 100 s; never above the largest lag."""
        if not self.count:
            return float('nan')
        index = int(np.searchsorted(np.cumsum(self.bins), share * self.count))
        if index < self.FINE:
            edge = float(index + 1)
        elif index < self.FINE + self.COARSE:
            edge = float(self.FINE + (index - self.FINE + 1) * 1000)
        else:
            edge = float('inf')         # beyond 100 s
        return min(edge, self.max_ns / 1000.0)

    def summary(self) -> dict:
        """``{'messages', 'messages_per_s', 'p50_us', 'p99_us', 'max_us', 'min_us'}``."""
        return {'messages': self.count,
                'messages_per_s': self.count / self.seconds if self.seconds > 0 else 0.0,
                'p50_us': self.percentile_us(0.5), 'p99_us': self.percentile_us(0.99),
                'max_us': self.max_ns / 1000.0 if self.count else float('nan'),
                'min_us': self.min_ns / 1000.0 if self.count else float('nan')}

    def line(self) -> str:
        """One line: messages, rate sustained and lag percentiles."""
        s = self.summary()
        return (f'played {s["messages"]} messages in {self.seconds:.3f} s of playback, '
                f'{s["messages_per_s"]:.0f} messages/s; lag behind the due time: p50 '
                f'{s["p50_us"]:.0f} us, p99 {s["p99_us"]:.0f} us, max {s["max_us"]:.0f} us '
                f'(min {s["min_us"]:.0f} us)')


class Playback:
    """The paced loop over a plan's messages, with the bag's clock and its controls.

    Bag time runs as ``bag = bag0 + (wall - wall0) * rate`` from an anchor that pause,
    resume, rate changes and seeks move (as rosbag2's ``TimeControllerClock``); message ``i``
    is due at ``wall0 + (times[i] - bag0) / rate`` and is never published before it.

    Parameters
    ----------
    times : list of int
        [ns] bag time of each message, non-decreasing.
    publish : list of callable
        ``publish[i](data[i])`` publishes message ``i``.
    data : list
        The messages (bytes).
    start : int
        [ns] bag time where each pass starts (the plan's window start).
    end : int
        [ns] the bag's last time (``seek`` past it fails).
    rate : float > 0
    start_paused, loop : bool
    delay : float >= 0
        [s] before each pass.
    clock : callable
        Monotonic clock [ns] (``time.monotonic_ns``: CLOCK_MONOTONIC).
    """

    def __init__(self, times, publish, data, start: int, end: int, rate: float = 1.0,
                 start_paused: bool = False, loop: bool = False, delay: float = 0.0,
                 clock=time.monotonic_ns):
        if not rate > 0:
            raise ValueError(f'rate = {rate} must be > 0')
        self.times, self.publish, self.data = times, publish, data
        self.start, self.end = int(start), int(end)
        self.loop, self.delay = loop, float(delay)
        self._clock = clock
        self._lags = array.array('d', bytes(8 * len(times)))
        self.stats = LagStats()
        self.stopped = False            # stop() was called
        self.finished = False           # run() has returned
        self.passes = 0
        self.played_next = 0            # messages of play_next (not paced, not in stats)
        self._commands = collections.deque()
        self._wake = threading.Event()
        self._index = 0
        self._wall0 = clock()
        self._bag0 = self.start
        self._scale = 1.0 / rate        # wall per bag time
        self._paused = bool(start_paused)
        self._paused_at = self.start    # [ns] bag time while paused
        self._stretch = (0, self._wall0)  # (first index, wall time) of the paced stretch
        self._publish_anchor()

    # -- the clock, read from any thread ---------------------------------------------------

    def _publish_anchor(self) -> None:
        # One tuple, replaced whole: another thread reads a consistent anchor.
        self.anchor = (self._wall0, self._bag0, self._scale, self._paused, self._paused_at)

    def now(self) -> int:
        """The bag time [ns] now (from the window's start to the bag's end)."""
        wall0, bag0, scale, paused, paused_at = self.anchor
        if paused:
            return paused_at
        return min(max(int(bag0 + (self._clock() - wall0) / scale), self.start), self.end)

    def anchor_text(self) -> str:
        """The clock's last anchor: the monotonic time (``CLOCK_MONOTONIC``, shared by the
        processes of this machine) at which a bag time was due, for a reader that measures
        lags from its receive times."""
        wall0, bag0, scale, _, _ = self.anchor
        return (f'clock anchor: monotonic {wall0} ns = bag time {bag0} ns at rate '
                f'{1.0 / scale:g}')

    def is_paused(self) -> bool:
        return self.anchor[3]

    def get_rate(self) -> float:
        return 1.0 / self.anchor[2]

    @property
    def index(self) -> int:
        """Index of the next message to publish."""
        return self._index

    # -- controls, from any thread -------------------------------------------------------------

    def command(self, name: str, value=None, timeout: float = _COMMAND_TIMEOUT):
        """Have the loop apply ``pause``, ``resume``, ``toggle_paused``, ``set_rate`` (value:
        the rate), ``play_next`` or ``seek`` (value: bag time [ns]); its result (False when
        the loop has ended or did not take it within ``timeout`` [s])."""
        if self.finished:
            return False
        reply = [threading.Event(), False]
        self._commands.append((name, value, reply))
        self._wake.set()
        if not reply[0].wait(timeout):
            return False
        return reply[1]

    def stop(self) -> None:
        """End the loop soon (from any thread; safe in a signal handler: no lock is taken)."""
        self.stopped = True
        self._commands.append(('stop', None, None))

    # -- the loop, in one thread ----------------------------------------------------------------

    def _flush(self, upto: int) -> None:
        """Count the lags of the paced stretch that ends before index ``upto``."""
        first, wall = self._stretch
        if upto > first:
            self.stats.add(self._lags[first:upto])
            self.stats.seconds += (self._clock() - wall) / 1e9
        self._stretch = (upto, self._clock())

    def _reanchor(self, bag_time: int) -> None:
        self._wall0, self._bag0 = self._clock(), int(bag_time)

    def _apply(self, name: str, value, i: int):
        """One command; returns ``(result, next index)``."""
        now = self._clock()
        if name == 'pause' or (name == 'toggle_paused' and not self._paused):
            if not self._paused:
                self._flush(i)
                self._paused_at = max(int(self._bag0 + (now - self._wall0) / self._scale),
                                      self.start)
                self._paused = True
            return True, i
        if name == 'resume' or name == 'toggle_paused':
            if self._paused:
                self._paused = False
                self._reanchor(self._paused_at)
                self._stretch = (i, self._clock())
            return True, i
        if name == 'set_rate':
            rate = float(value)
            if not rate > 0 or rate == float('inf'):
                return False, i
            if not self._paused:
                self._reanchor(self._bag0 + (now - self._wall0) / self._scale)
            self._scale = 1.0 / rate
            return True, i
        if name == 'play_next':
            if not self._paused or i >= len(self.times):
                return False, i
            self.publish[i](self.data[i])
            self.played_next += 1
            self._paused_at = self.times[i]
            self._stretch = (i + 1, self._stretch[1])
            return True, i + 1
        if name == 'seek':
            target = int(value)
            if target > self.end:
                return False, i
            target = max(target, self.start)
            self._flush(i)
            i = self._first_at_or_after(target)
            self._stretch = (i, self._clock())
            if self._paused:
                self._paused_at = target
            else:
                self._reanchor(target)
            return True, i
        raise ValueError(f'unknown command {name!r}')

    def _first_at_or_after(self, time_ns: int) -> int:
        return bisect.bisect_left(self.times, time_ns)

    def _take_commands(self, i: int, block: bool = True) -> int:
        """Apply the queued commands; while paused (and ``block``), wait here for more.
        Returns the index of the next message."""
        while True:
            self._wake.clear()
            while self._commands:
                name, value, reply = self._commands.popleft()
                if name == 'stop':
                    continue
                try:
                    result, i = self._apply(name, value, i)
                finally:
                    self._publish_anchor()
                reply[1] = result
                reply[0].set()
            if self.stopped or not self._paused or not block:
                return i
            self._wake.wait(_MAX_WAIT)

    def _wait(self, seconds: float) -> None:
        """Wait ``seconds`` [s] (at most _MAX_WAIT), cut short by a command."""
        self._wake.wait(min(seconds, _MAX_WAIT))
        self._wake.clear()

    def _pass(self, i: int) -> int:
        """Publish from index ``i`` to the end of the plan (or a stop); the index reached."""
        times, publish, data, lags = self.times, self.publish, self.data, self._lags
        commands, clock, n = self._commands, self._clock, len(times)
        wall0, bag0, scale = self._wall0, self._bag0, self._scale
        if self._paused:
            i = self._take_commands(i)
            wall0, bag0, scale = self._wall0, self._bag0, self._scale
        if self.stopped:
            n = i
        while i < n:
            if commands:
                i = self._take_commands(i)
                if self.stopped:
                    break
                wall0, bag0, scale = self._wall0, self._bag0, self._scale
                continue
            due = wall0 + (times[i] - bag0) * scale
            now = clock()
            if now < due:
                self._wait((due - now) / 1e9)
                continue
            publish[i](data[i])
            lags[i] = now - due
            i += 1
        self._index = i
        return i

    def run(self) -> None:
        """Play: every pass (``loop``) after ``delay``, until the end or :meth:`stop`."""
        try:
            while not self.stopped:
                if self.delay > 0:
                    deadline = self._clock() + self.delay * 1e9
                    while not self.stopped and self._clock() < deadline:
                        self._take_commands(self._index, block=False)
                        self._wait((deadline - self._clock()) / 1e9)
                self._reanchor(self.start)
                self._paused_at = self.start if self._paused else self._paused_at
                self._publish_anchor()
                i = self._first_at_or_after(self.start)
                self._stretch = (i, self._clock())
                while True:
                    i = self._pass(i)
                    self._flush(i)
                    if self.stopped or not self._paused:
                        break
                    # Paused at the end: stay (as rosbag2 does); a seek may go back.
                    i = self._take_commands(i)
                    if self.stopped or i >= len(self.times):
                        break
                self.passes += 1
                if not self.loop:
                    break
                self._index = 0
        finally:
            self.finished = True
            while self._commands:       # answer what came too late
                _, _, reply = self._commands.popleft()
                if reply is not None:
                    reply[0].set()


# -- ROS ------------------------------------------------------------------------------------------

def qos_profile(offer: dict):
    """The rclpy ``QoSProfile`` of an offer of :func:`sea_bag.play.offer_for_topic`."""
    return QoSProfile(
        history=HistoryPolicy.get_from_short_key(offer['history']),
        depth=int(offer['depth']),
        reliability=ReliabilityPolicy.get_from_short_key(offer['reliability']),
        durability=DurabilityPolicy.get_from_short_key(offer['durability']),
        deadline=Duration(nanoseconds=offer['deadline']),
        lifespan=Duration(nanoseconds=offer['lifespan']),
        liveliness=LivelinessPolicy.get_from_short_key(offer['liveliness']),
        liveliness_lease_duration=Duration(nanoseconds=offer['liveliness_lease_duration']),
        avoid_ros_namespace_conventions=bool(offer['avoid_ros_namespace_conventions']))


def _lower_timer_slack() -> None:
    """Ask Linux for 1 ns of timer slack (50 us by default), so a wait ends when it is due;
    best effort (``prctl(PR_SET_TIMERSLACK)``, this thread)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(29, 1, 0, 0, 0)
    except (OSError, AttributeError):
        pass


class PlayerNode(Node):
    """The ``rosbag2_player`` node: publishers, services, /clock, the progress line."""

    def __init__(self, plan, options, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.plan, self.options = plan, options
        self.publishers_by_topic = {}
        for topic in plan.topics:
            self.publishers_by_topic[topic.name] = self.create_publisher(
                message_class(topic.type_name), topic.publish_name, qos_profile(topic.qos))
        per_topic = [self.publishers_by_topic[t.name].publish for t in plan.topics]
        self.playback = Playback(
            plan.times, [per_topic[k] for k in plan.topic_of], plan.data, plan.start,
            plan.end, rate=options.rate, start_paused=options.start_paused,
            loop=options.loop, delay=options.delay)
        self.create_service(Empty, '~/pause', self._command('pause'))
        self.create_service(Empty, '~/resume', self._command('resume'))
        self.create_service(Empty, '~/toggle_paused', self._command('toggle_paused'))
        self.create_service(IsPaused, '~/is_paused', self._on_is_paused)
        self.create_service(GetRate, '~/get_rate', self._on_get_rate)
        self.create_service(SetRate, '~/set_rate', self._on_set_rate)
        self.create_service(PlayNext, '~/play_next', self._on_play_next)
        self.create_service(Seek, '~/seek', self._on_seek)
        self._clock_publisher = None
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        if options.clock_hz > 0:
            # rclcpp::ClockQoS, as rosbag2's player: keep-last 1, best effort.
            self._clock_publisher = self.create_publisher(
                Clock, '/clock', QoSProfile(depth=1,
                                            reliability=ReliabilityPolicy.BEST_EFFORT))
            self._clock_message = Clock()
            # Wall timers (steady), as rosbag2's: not the node's clock, which with
            # use_sim_time would wait for the very /clock it is to publish.
            self.create_timer(1.0 / options.clock_hz, self._on_clock_timer, clock=steady)
        self._progress = sys.stdout.isatty()
        if self._progress:
            self.create_timer(1.0 / _PROGRESS_HZ, self._on_progress_timer, clock=steady)

    def _command(self, name):
        def on_request(request, response):
            self.playback.command(name)
            return response
        return on_request

    def _on_is_paused(self, request, response):
        response.paused = self.playback.is_paused()
        return response

    def _on_get_rate(self, request, response):
        response.rate = self.playback.get_rate()
        return response

    def _on_set_rate(self, request, response):
        response.success = bool(self.playback.command('set_rate', request.rate))
        return response

    def _on_play_next(self, request, response):
        response.success = bool(self.playback.command('play_next'))
        return response

    def _on_seek(self, request, response):
        time_ns = int(request.time.sec) * 1_000_000_000 + int(request.time.nanosec)
        response.success = bool(self.playback.command('seek', time_ns))
        return response

    def _on_clock_timer(self):
        now = self.playback.now()
        stamp = self._clock_message.clock
        stamp.sec, stamp.nanosec = divmod(now, 1_000_000_000)
        self._clock_publisher.publish(self._clock_message)

    def progress_text(self) -> str:
        playback, plan = self.playback, self.plan
        now = playback.now()
        state = 'PAUSED' if playback.is_paused() else 'RUNNING'
        span = max(plan.end - plan.start, 1)
        return (f'[{state}]  Bag Time {now / 1e9:17.6f}  Duration '
                f'{(now - plan.start) / 1e9:9.3f} / {span / 1e9:.3f} s  Rate '
                f'{playback.get_rate():g}  Message {playback.index} / {len(plan.times)}')

    def _on_progress_timer(self):
        sys.stdout.write('\r' + self.progress_text() + '\x1b[K')
        sys.stdout.flush()

    def wait_for_all_acked(self, timeout_ms: int) -> list[str]:
        """Topics whose reliable readers did not acknowledge everything in time."""
        timeout = Duration(nanoseconds=-1) if timeout_ms == 0 else \
            Duration(nanoseconds=int(timeout_ms) * 1_000_000)
        return [name for name, publisher in self.publishers_by_topic.items()
                if not publisher.wait_for_all_acked(timeout)]



def run(plan, options, program: str = 'sea_bag play', bag_path: str = '') -> int:
    """Build the node, spin its services in a thread, play in this one; the exit code.

    SIGINT and SIGTERM end playback (:class:`sea_ros_common.runner.StopSignals`: counted,
    not acted on from another thread), exit 0.
    """
    class _Signals(StopSignals):
        playback = None

        def _received(self, signum, frame):
            super()._received(signum, frame)
            if self.playback is not None:
                self.playback.stop()

    rclpy.init(args=['sea_bag', '--ros-args', *options.ros_args] if options.ros_args else
               ['sea_bag'], signal_handler_options=SignalHandlerOptions.NO)
    node = None
    spinning = threading.Event()
    thread = None
    with _Signals() as signals:
        try:
            try:
                node = PlayerNode(plan, options)
            except Exception as error:      # noqa: BLE001 - e.g. a publisher rcl refuses
                text = ' '.join(str(error).split())
                print(f'{program}: error: {type(error).__name__}: {text}', file=sys.stderr)
                return 2
            playback = signals.playback = node.playback
            if signals():
                return 0
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            spinning.set()

            def spin():
                while spinning.is_set() and rclpy.ok():
                    executor.spin_once(timeout_sec=_MAX_WAIT)
            thread = threading.Thread(target=spin, name='rosbag2_player services', daemon=True)
            thread.start()
            _lower_timer_slack()
            node.get_logger().info(
                f'playing {len(plan.times)} messages of {len(plan.topics)} topics from '
                f'{bag_path} at rate {options.rate:g}' +
                (' (paused)' if options.start_paused else ''))
            playback.run()
            if options.wait_for_all_acked >= 0 and not playback.stopped:
                late = node.wait_for_all_acked(options.wait_for_all_acked)
                if late:
                    node.get_logger().error('timed out waiting for every message to be '
                                            f'acknowledged on {", ".join(late)}')
            if node._progress:
                sys.stdout.write('\r' + node.progress_text() + '\x1b[K\n')
            if options.report:
                print(f'{program}: {playback.stats.line()}; {playback.anchor_text()}',
                      flush=True)
            return 0
        except KeyboardInterrupt:
            return 0
        finally:
            spinning.clear()
            if thread is not None:
                thread.join()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
