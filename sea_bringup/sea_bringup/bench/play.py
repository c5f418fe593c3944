"""The play section: how well ``sea_bag play`` keeps the recorded times of a 5 kHz run.

The bag is the analysis section's synthesized one-joint lockstep run
(:func:`.analysis.synthesize_bag`: seven topics a step at 5 kHz, some 35,000 messages/s,
and the references). It is played by ``sea_bag play`` as a process, at each rate, and measured
twice:

- by the player itself (``--report``): how late each publish was behind its due time, the
  percentiles and the maximum, and the messages per second over the playback's wall time;
- independently, by a subscriber in this process (rclpy's EventsExecutor, its own thread) on
  ``/joint_states``: each message's receive time (``CLOCK_MONOTONIC``) against its due time
  from the player's clock anchor, so DDS's delivery and the subscriber's own delay are in it;
  and how many of the bag's joint states arrived.
"""

from __future__ import annotations

import os
import re
import threading
import time

import numpy as np

from .analysis import synthesize_bag

__all__ = ['PLAY_RATES', 'play_speed', 'parse_report']

#: The rates played.
PLAY_RATES = (1.0, 10.0)
_REPORT = re.compile(
    r'played (?P<messages>\d+) messages in (?P<seconds>[\d.]+) s of playback, '
    r'(?P<rate>[\d.]+) messages/s; lag behind the due time: p50 (?P<p50>[\d.]+) us, p99 '
    r'(?P<p99>[\d.]+) us, max (?P<max>[\d.]+) us .*clock anchor: monotonic (?P<wall>\d+) ns = '
    r'bag time (?P<bag>\d+) ns')


def parse_report(output: str) -> dict:
    """The numbers of ``sea_bag play --report``'s line (``sea_bag.player.LagStats.line``).

    Raises
    ------
    RuntimeError
        If the output has no such line.
    """
    match = _REPORT.search(output)
    if match is None:
        tail = ' | '.join(output.strip().splitlines()[-3:])
        raise RuntimeError(f'sea_bag play printed no report line: {tail}')
    values = match.groupdict()
    return {'messages': int(values['messages']), 'seconds': float(values['seconds']),
            'messages_per_s': float(values['rate']), 'p50': float(values['p50']),
            'p99': float(values['p99']), 'max': float(values['max']),
            'anchor_wall_ns': int(values['wall']), 'anchor_bag_ns': int(values['bag'])}


class _Subscriber:
    """/joint_states received in this process: receive times [ns, CLOCK_MONOTONIC] and
    stamps, the resume call to the player."""

    def __init__(self):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Empty

        from sea_ros_common import interfaces as io
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('sea_bench_play_reader', context=self.context)
        self.received, self.stamps = [], []
        self.subscription = self.node.create_subscription(
            JointState, '/joint_states', self._on_message, io.LOOP_QOS, raw=True)
        self.resume = self.node.create_client(Empty, '/rosbag2_player/resume')
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def _on_message(self, data: bytes) -> None:
        self.received.append(time.monotonic_ns())
        self.stamps.append(data)

    def call_resume(self, timeout: float = 30.0) -> None:
        from std_srvs.srv import Empty
        if not self.resume.wait_for_service(timeout_sec=timeout):
            raise RuntimeError('no /rosbag2_player/resume service')
        done = threading.Event()
        self.resume.call_async(Empty.Request()).add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            raise RuntimeError('/rosbag2_player/resume did not answer')

    def close(self) -> None:
        import rclpy
        self._running = False
        self.thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _percentiles(lags_ns: np.ndarray) -> dict:
    if not lags_ns.size:
        return {'p50': float('nan'), 'p99': float('nan'), 'max': float('nan')}
    return {'p50': float(np.percentile(lags_ns, 50)) / 1e3,
            'p99': float(np.percentile(lags_ns, 99)) / 1e3, 'max': float(lags_ns.max()) / 1e3}


def _play_once(bag: str, log_dir: str, rate: float) -> tuple[dict, dict]:
    """One playback at ``rate``: the player's numbers and the subscriber's."""
    from sea_bagfile.stamps import stamp_ns

    from ..processes import NodeProcess
    reader = _Subscriber()
    try:
        player = NodeProcess('sea_bag', 'sea_bag', [], log_dir, tag=f'sea_bag_play_{rate:g}',
                             arguments=['play', bag, '--rate', f'{rate:g}', '--report', '-p',
                                        '--wait-for-all-acked', '10000'])
        with player:
            deadline = time.monotonic() + 30.0
            while reader.subscription.get_publisher_count() == 0:
                if time.monotonic() > deadline or not player.is_running():
                    raise RuntimeError('the player\'s /joint_states did not match: '
                                       + ' | '.join(player.output().strip().splitlines()[-3:]))
                time.sleep(0.01)
            reader.call_resume()
            code = player.wait(600)
            output = player.output()
        if code != 0:
            raise RuntimeError(f'sea_bag play --rate {rate:g}: exit code {code}: '
                               + ' | '.join(output.strip().splitlines()[-3:]))
        own = parse_report(output)
        time.sleep(0.5)         # the last deliveries
    finally:
        reader.close()
    count = min(len(reader.received), len(reader.stamps))
    received = np.asarray(reader.received[:count], dtype=np.int64)
    stamps = np.asarray([stamp_ns(d) for d in reader.stamps[:count]], dtype=np.int64)
    due = own['anchor_wall_ns'] + (stamps - own['anchor_bag_ns']) / rate
    seen = {'received': int(received.size), **_percentiles(received - due)}
    return own, seen


def play_speed(params_file: str, work_dir: str, duration: float,
               rates=PLAY_RATES) -> tuple[list[str], dict]:
    """Lag and throughput of ``sea_bag play`` over a synthesized 5 kHz bag of ``duration`` s.

    Returns the lines and the numbers: ``play_lag_us`` ({rate: {p50, p99, max}}, the
    player's own), ``play_messages_per_s`` ({rate: messages/s over the playback's wall
    time}), ``play_subscriber_lag_us`` ({rate: {p50, p99, max, received}}, /joint_states
    at a subscriber) and ``play_messages`` (in the bag); rates as ``"1"``, ``"10"``.
    """
    folder = os.path.join(work_dir, 'play_bag')
    bag = synthesize_bag(folder, params_file, duration)
    joint_states = bag['steps']
    lines = [f'play: sea_bag play of a {duration:g} s, 5 kHz one-joint bag SYNTHESIZED '
             f'OFFLINE (the analysis section\'s: {bag["messages"]} messages on 8 topics, '
             f'{bag["messages"] / duration:.0f} messages/s of bag time; written in '
             f'{bag["seconds"]:.1f} s); the player\'s own lag behind each message\'s due time '
             '(--report) and /joint_states\' at a subscriber in the bench process '
             '(EventsExecutor; receive time against the due time from the player\'s clock '
             'anchor, DDS delivery included)']
    numbers = {'play_messages': bag['messages'], 'play_lag_us': {}, 'play_messages_per_s': {},
               'play_subscriber_lag_us': {}}
    for rate in rates:
        own, seen = _play_once(folder, work_dir, rate)
        key = f'{rate:g}'
        numbers['play_lag_us'][key] = {k: own[k] for k in ('p50', 'p99', 'max')}
        numbers['play_messages_per_s'][key] = own['messages_per_s']
        numbers['play_subscriber_lag_us'][key] = seen
        wanted = bag['messages'] * rate / duration
        lines.append(
            f'  rate {rate:4g}: {own["messages"]} messages in {own["seconds"]:.2f} s, '
            f'{own["messages_per_s"]:8.0f} messages/s (the bag asks {wanted:.0f}/s); lag '
            f'p50 {own["p50"]:.0f} us, p99 {own["p99"]:.0f} us, max {own["max"]:.0f} us; '
            f'subscriber: {seen["received"]} of {joint_states} joint states, lag p50 '
            f'{seen["p50"]:.0f} us, p99 {seen["p99"]:.0f} us, max {seen["max"]:.0f} us')
    return lines, numbers
