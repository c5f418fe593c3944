"""A recorded run served to the Foxglove app over its WebSocket protocol, to scrub through.

``sea_foxglove --bag BAG`` (or ``python -m sea_bringup.foxglove_playback BAG``) serves a bag
of the stack (a rosbag2 MCAP folder, or an .mcap file) on the machine where it lives, for a
browser elsewhere: one channel per topic with the bag's own encoding (``cdr``) and schema
(``ros2msg``, every nested definition), messages sent with their log times, the server time
broadcast as the playback time, and the PlaybackControl capability of the Foxglove SDK
(play, pause, seek, speed) over the bag's span (``playback_time_range``). No ROS: the bag is
read with :mod:`sea_bagfile.reader` (also a file a crash cut short, up to its last complete
chunk, with a warning).

What is sent: a 5 kHz loop is more than a browser draws, so by default each topic of the loop
is sent at a display rate (``--rate-hz``, 100 per topic of wall time): every tick the latest
message of each topic at or before the playback time, if it was not sent yet. The event topics
(:data:`EVENT_TYPES`: parameter events, diagnostics, logs, references) go message for message,
as the live bridge relays them. At speed 1 a plot then
shows one sample in 50 of a 5 kHz topic; slowed down (speed 0.1) it shows 1 kHz of log time;
``python -m sea_bringup.foxglove_playback --bag BAG --rate-hz 0`` sends every message (the
bridge's ``--rate-hz`` takes rates > 0 only). Each channel says so in its metadata (``sea.sent``).

After a seek (the app clears its panels) and when a client subscribes, the latest message of
each topic at or before the playback time is sent again, so the panels show the state there
also while paused. Playback starts paused at the bag's start; play at the end starts over.
The protocol as the SDK implements it (foxglove/foxglove-sdk, rust/foxglove/src/protocol:
client binary opcode 3 a playback control request, server binary opcode 5 the playback
state, 2 the time); the loop follows the SDK's example
python/foxglove-sdk-examples/ws-playback-control-mcap.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from sea_bagfile.reader import BagError, first_line, locate_bag, read_file

__all__ = ['PlaybackError', 'TopicTrack', 'BagTracks', 'load_bag', 'PlaybackClock',
           'BagPlayer', 'serve_bag', 'add_arguments', 'main', 'MIN_SPEED', 'MAX_SPEED',
           'EVENT_TYPES']

#: Playback speeds the clock takes [-], as the SDK's example clamps them.
MIN_SPEED = 0.01
MAX_SPEED = 100.0
DEFAULT_RATE_HZ = 100.0
#: Message types sent message for message at any rate: few, and each matters (two nodes
#: declare their parameters at the same sim time); the live bridge's event topics
#: (sea_bringup.foxglove_bridge.STACK_TOPICS with ``every``).
EVENT_TYPES = frozenset({'rcl_interfaces/msg/ParameterEvent', 'rcl_interfaces/msg/Log',
                         'diagnostic_msgs/msg/DiagnosticArray',
                         'sea_msgs/msg/ImpedanceReference'})
#: Tick of the loop with ``rate_hz`` 0 (every message) [s].
_EVERY_MESSAGE_TICK = 0.002


class PlaybackError(ValueError):
    """The bag cannot be served (missing, not MCAP, no message). One line naming the path."""


@dataclass
class TopicTrack:
    """The messages of one topic of a bag, sorted by log time.

    Attributes
    ----------
    topic, schema_name, schema_encoding, message_encoding : str
    schema_data : bytes
        The schema as the bag stores it (for ``ros2msg``, the .msg text with every nested
        definition).
    log_times : ndarray of int64, shape (n,)
        Log time [ns] of each message, non-decreasing.
    buffers : list of ndarray of uint8
        The bytes of the bag's files that hold this topic's messages.
    file_index, starts, lengths : ndarray of int64, shape (n,)
        Where message k is: ``buffers[file_index[k]][starts[k]:starts[k] + lengths[k]]``.
    """

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    log_times: np.ndarray
    buffers: list
    file_index: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray

    def __len__(self) -> int:
        return int(self.log_times.size)

    def data(self, index: int) -> bytes:
        """The serialized bytes of message ``index``."""
        start = int(self.starts[index])
        return self.buffers[int(self.file_index[index])][
            start:start + int(self.lengths[index])].tobytes()

    def count_until(self, log_time: int) -> int:
        """Number of messages with a log time at or before ``log_time`` [ns]."""
        return int(np.searchsorted(self.log_times, log_time, side='right'))


@dataclass
class BagTracks:
    """What :func:`load_bag` read: the topics and the span of their messages.

    Attributes
    ----------
    path : str
    tracks : list of TopicTrack
        By topic name, sorted.
    start, end : int
        Log time [ns] of the first and the last message.
    warnings : list of str
        One line each (a file cut short, no metadata.yaml).
    """

    path: str
    tracks: list
    start: int
    end: int
    warnings: list

    @property
    def message_count(self) -> int:
        return sum(len(track) for track in self.tracks)


def load_bag(path: str) -> BagTracks:
    """Read every message of a bag (its files mapped, not copied), by topic and log time.

    Raises
    ------
    PlaybackError
        If the bag is missing or not MCAP (:class:`sea_bagfile.reader.BagError`), or holds
        no message (also a file cut short before its first complete chunk).
    """
    try:
        files = locate_bag(path)
        contents = [read_file(name) for name in files.files]
    except BagError as error:
        raise PlaybackError(str(error)) from None
    warnings = list(files.warnings)
    parts: dict[str, list] = {}
    heads: dict[str, tuple] = {}
    buffers = []
    for content in contents:
        warnings.extend(content.warnings)
        if content.cut or not content.complete:
            what = content.damage or 'the recorder did not close it'
            warnings.append(f'{content.path!r} was cut short ({what}): served up to its last '
                            'complete chunk')
        for payload in content.payloads.values():
            if not len(payload):
                continue
            channel, schema = payload.channel, payload.schema
            buffers.append(payload.buffer)
            heads.setdefault(channel.topic, (
                schema.name if schema else '', schema.encoding if schema else '',
                bytes(schema.data) if schema else b'', channel.message_encoding))
            parts.setdefault(channel.topic, []).append(
                (len(buffers) - 1, payload.starts, payload.lengths, payload.log_times))
    if not parts:
        raise PlaybackError(f'{path!r} holds no message to serve')
    tracks = []
    for topic in sorted(parts):
        pieces = parts[topic]
        log_times = np.concatenate([p[3] for p in pieces]).astype(np.int64)
        order = np.argsort(log_times, kind='stable')
        name, encoding, data, message_encoding = heads[topic]
        tracks.append(TopicTrack(
            topic=topic, schema_name=name, schema_encoding=encoding, schema_data=data,
            message_encoding=message_encoding, log_times=log_times[order], buffers=buffers,
            file_index=np.concatenate([np.full(p[1].size, p[0], dtype=np.int64)
                                       for p in pieces])[order],
            starts=np.concatenate([p[1] for p in pieces]).astype(np.int64)[order],
            lengths=np.concatenate([p[2] for p in pieces]).astype(np.int64)[order]))
    start = min(int(track.log_times[0]) for track in tracks)
    end = max(int(track.log_times[-1]) for track in tracks)
    return BagTracks(os.path.abspath(path), tracks, start, end, warnings)


def clamp_speed(speed: float, current: float = 1.0) -> float:
    """A requested playback speed within [MIN_SPEED, MAX_SPEED]; ``current`` if not a number."""
    speed = float(speed)
    if math.isnan(speed):
        return current
    return min(max(speed, MIN_SPEED), MAX_SPEED)


class PlaybackClock:
    """Playback time [ns] of a bag against a monotonic wall clock [s], no I/O.

    The playback time runs at ``speed`` x wall time while playing, stands while paused or
    ended, and stays within [start, end]. Every method takes the wall time ``now`` [s] so that
    tests drive it by hand.

    Parameters
    ----------
    start, end : int
        The bag's span [ns].
    """

    PAUSED, PLAYING, ENDED = 'paused', 'playing', 'ended'

    def __init__(self, start: int, end: int):
        if end < start:
            raise ValueError(f'playback span ends before it starts: start={start} ns, '
                             f'end={end} ns')
        self.start, self.end = int(start), int(end)
        self.status = self.PAUSED
        self.speed = 1.0
        self._anchor_time = self.start        # playback time at _anchor_wall [ns]
        self._anchor_wall = 0.0

    def time(self, now: float) -> int:
        """Playback time [ns] at wall time ``now`` [s]."""
        if self.status != self.PLAYING:
            return self._anchor_time
        elapsed = max(0.0, now - self._anchor_wall) * self.speed
        return min(self.end, self._anchor_time + int(round(elapsed * 1e9)))

    def _anchor(self, now: float) -> None:
        self._anchor_time, self._anchor_wall = self.time(now), now

    def play(self, now: float) -> bool:
        """Play on; from the start if ended. Returns True when that was a seek (restart)."""
        restarted = self.status == self.ENDED
        if restarted:
            self._anchor_time = self.start
        elif self.status == self.PLAYING:
            return False
        self._anchor_wall = now
        self.status = self.PLAYING
        return restarted

    def pause(self, now: float) -> None:
        if self.status == self.PLAYING:
            self._anchor(now)
            self.status = self.PAUSED

    def seek(self, log_time: int, now: float) -> int:
        """Jump to ``log_time`` [ns] (clamped to the span); ended becomes paused. Returns it."""
        self._anchor_time = min(max(int(log_time), self.start), self.end)
        self._anchor_wall = now
        if self.status == self.ENDED:
            self.status = self.PAUSED
        return self._anchor_time

    def set_speed(self, speed: float, now: float) -> None:
        """Change the speed [-] (clamped) without a jump of the playback time."""
        speed = clamp_speed(speed, self.speed)
        if speed != self.speed:
            self._anchor(now)
            self.speed = speed

    def check_end(self, now: float) -> bool:
        """Mark playback ended once the time reaches the end; True on that transition."""
        if self.status == self.PLAYING and self.time(now) >= self.end:
            self._anchor(now)
            self.status = self.ENDED
            return True
        return False


class BagPlayer:
    """Which messages are due: per topic, what was sent so far, against the playback time.

    Parameters
    ----------
    bag : BagTracks
    every_message : bool
        Send every message due (True) or only the latest of each topic per tick (False; the
        topics of :data:`EVENT_TYPES` still every message).
    """

    def __init__(self, bag: BagTracks, every_message: bool = False):
        self.bag = bag
        self.every = [every_message or track.schema_name in EVENT_TYPES
                      for track in bag.tracks]
        self.sent = [0] * len(bag.tracks)      # messages of each track before this are done

    def rewind(self, log_time: int, tracks=None) -> None:
        """Send again the latest message at or before ``log_time`` [ns] (of ``tracks``: by
        index, None for all) at the next :meth:`due`."""
        for index in range(len(self.bag.tracks)) if tracks is None else tracks:
            self.sent[index] = max(0, self.bag.tracks[index].count_until(log_time) - 1)

    def due(self, log_time: int):
        """(track index, message index) pairs to send for playback time ``log_time`` [ns],
        in log-time order; marks them sent."""
        out = []
        for index, track in enumerate(self.bag.tracks):
            until = track.count_until(log_time)
            if until > self.sent[index]:
                first = self.sent[index] if self.every[index] else until - 1
                out.extend((int(track.log_times[k]), index, k) for k in range(first, until))
                self.sent[index] = until
        out.sort()
        return [(index, k) for _, index, k in out]


def _sent_note(rate_hz: float, schema_name: str) -> str:
    if rate_hz <= 0 or schema_name in EVENT_TYPES:
        return 'every message'
    return (f'at most {rate_hz:g} per s of wall time: the latest message at or before the '
            'playback time, the others dropped')


def serve_bag(path: str, host: str = '127.0.0.1', port: int = 8765,
              rate_hz: float = DEFAULT_RATE_HZ, stop: threading.Event | None = None,
              announce=print) -> int:
    """Serve the bag at ``path`` over the Foxglove WebSocket protocol until ``stop`` is set.

    Parameters
    ----------
    path : str
        Bag folder, its metadata.yaml, or an .mcap file.
    host : str
        Address to bind; 127.0.0.1 keeps it on this machine (the protocol has no
        authentication).
    port : int
        TCP port; 0 picks a free one (the line announced names it).
    rate_hz : float
        Messages per topic and second of wall time at most [Hz]; 0 sends every message.
    stop : threading.Event or None
        Set to end serving (None: until SIGINT or SIGTERM, handled here).
    announce : callable
        Called with each line for the user (the address, warnings).

    Returns
    -------
    int
        0 once stopped.

    Raises
    ------
    PlaybackError
        If the bag cannot be served; ValueError for a bad host, port or rate.
    """
    import foxglove
    from foxglove.websocket import (Capability, PlaybackCommand, PlaybackState,
                                    PlaybackStatus)
    if not (0 <= int(port) <= 65535):
        raise ValueError(f'port {port} is not a TCP port (0 to 65535)')
    if not (math.isfinite(rate_hz) and rate_hz >= 0):
        raise ValueError(f'rate_hz {rate_hz} is not a finite rate >= 0 [Hz]')
    bag = load_bag(path)
    for line in bag.warnings:
        announce(f'warning: {line}')
    clock = PlaybackClock(bag.start, bag.end)
    player = BagPlayer(bag, every_message=rate_hz <= 0)
    lock = threading.Lock()
    subscribed: list[int] = []                  # channel ids, appended by the server's thread
    context = foxglove.Context()
    channels = [foxglove.Channel(
        track.topic, schema=foxglove.Schema(name=track.schema_name,
                                            encoding=track.schema_encoding,
                                            data=track.schema_data),
        message_encoding=track.message_encoding, context=context,
        metadata={'sea.source': 'recorded bag', 'sea.messages': str(len(track)),
                  'sea.sent': _sent_note(rate_hz, track.schema_name)})
        for track in bag.tracks]
    track_of = {channel.id(): index for index, channel in enumerate(channels)}
    statuses = {PlaybackClock.PAUSED: PlaybackStatus.Paused,
                PlaybackClock.PLAYING: PlaybackStatus.Playing,
                PlaybackClock.ENDED: PlaybackStatus.Ended}

    def state(did_seek: bool, request_id):
        now = time.monotonic()
        return PlaybackState(status=statuses[clock.status], current_time=clock.time(now),
                             playback_speed=clock.speed, did_seek=did_seek,
                             request_id=request_id)

    class Listener:
        """The server's callbacks (its threads): playback requests and subscriptions."""

        def on_subscribe(self, client, channel):   # noqa: ARG002 - the SDK's signature
            # Not under the lock: the tick sends the latest message to the new subscriber.
            subscribed.append(channel.id)

        def on_playback_control_request(self, request):
            with lock:
                now = time.monotonic()
                did_seek = False
                if request.seek_time is not None:
                    player.rewind(clock.seek(request.seek_time, now))
                    did_seek = True
                clock.set_speed(request.playback_speed, now)
                if request.playback_command == PlaybackCommand.Play:
                    if clock.play(now):
                        player.rewind(clock.start)
                        did_seek = True
                elif request.playback_command == PlaybackCommand.Pause:
                    clock.pause(now)
                return state(did_seek, request.request_id)

    server = foxglove.start_server(
        name=f'sea_foxglove {os.path.basename(bag.path.rstrip(os.sep))}', host=host,
        port=int(port), capabilities=[Capability.PlaybackControl, Capability.Time],
        server_listener=Listener(), context=context,
        playback_time_range=(bag.start, bag.end))
    own_stop = stop is None
    stop = threading.Event() if stop is None else stop
    previous = {}
    if own_stop:
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda *_: stop.set())
    announce(f'serving {bag.path} ({bag.message_count} messages on {len(bag.tracks)} topics, '
             f'{(bag.end - bag.start) / 1e9:.3f} s) on ws://{host}:{server.port} '
             f'(paused at the start; the loop\'s topics: {_sent_note(rate_hz, "")})')
    tick = 1.0 / rate_hz if rate_hz > 0 else _EVERY_MESSAGE_TICK
    last_time = None
    try:
        while not stop.is_set():
            started = time.monotonic()
            with lock:
                ended = clock.check_end(started)
                playback_time = clock.time(started)
                while subscribed:
                    index = track_of.get(subscribed.pop())
                    if index is not None:
                        player.rewind(playback_time, [index])
                for index, k in player.due(playback_time):
                    channels[index].log(bag.tracks[index].data(k),
                                        log_time=int(bag.tracks[index].log_times[k]))
                if playback_time != last_time:
                    server.broadcast_time(playback_time)
                    last_time = playback_time
                if ended:
                    server.broadcast_playback_state(state(False, None))
            stop.wait(max(0.0, tick - (time.monotonic() - started)))
    finally:
        server.stop()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0


def add_arguments(parser: argparse.ArgumentParser, bag_flag: bool = True) -> None:
    """The playback's arguments (``--bag`` itself unless ``bag_flag`` is False)."""
    if bag_flag:
        parser.add_argument('--bag', metavar='BAG', required=True,
                            help='bag folder, its metadata.yaml, or an .mcap file to serve')
    parser.add_argument('--host', default='127.0.0.1',
                        help='address to bind (default 127.0.0.1; the protocol has no '
                             'authentication)')
    parser.add_argument('--port', type=int, default=8765,
                        help='TCP port (default 8765; 0 picks a free one)')
    parser.add_argument('--rate-hz', type=float, default=DEFAULT_RATE_HZ,
                        help='messages per topic and second of wall time at most '
                             f'(default {DEFAULT_RATE_HZ:g}; 0 sends every message)')


def run(args, prog: str = 'sea_foxglove') -> int:
    """Serve ``args.bag`` (parsed by :func:`add_arguments`): 0 when stopped, 2 on bad input
    (one line on stderr)."""
    def announce(line: str) -> None:
        stream = sys.stderr if line.startswith('warning:') else sys.stdout
        print(f'{prog}: {line}', file=stream, flush=True)
    try:
        return serve_bag(args.bag, host=args.host, port=args.port, rate_hz=args.rate_hz,
                         announce=announce)
    except (PlaybackError, ValueError) as error:
        print(f'{prog}: error: {error}', file=sys.stderr)
        return 2
    except (OSError, RuntimeError) as error:    # the port taken, a bad address
        print(f'{prog}: error: cannot serve on {args.host}:{args.port}: '
              f'{first_line(error)}', file=sys.stderr)
        return 2


def main(argv=None) -> int:
    """``python -m sea_bringup.foxglove_playback --bag BAG [--host H] [--port P]``."""
    parser = argparse.ArgumentParser(prog='sea_foxglove',
                                     description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    return run(args)


if __name__ == '__main__':
    raise SystemExit(main())
