"""A recorded run served to Foxglove (sea_bringup.foxglove_playback): the clock and the
choice of messages without a process; the server as a process with an independent client
(Python ``websockets``, subprotocol ``foxglove.sdk.v1``; the binary frames as the SDK's
protocol defines them: foxglove/foxglove-sdk, rust/foxglove/src/protocol) that subscribes,
decodes the messages with mcap-ros2-support over the advertised schema, and plays, pauses,
seeks and changes the speed."""

from __future__ import annotations

import asyncio
import json
import os
import select
import signal
import struct
import subprocess
import time

import numpy as np
import pytest

from sea_bringup.foxglove_playback import (EVENT_TYPES, MAX_SPEED, MIN_SPEED, BagPlayer,
                                           BagTracks, PlaybackClock, PlaybackError, TopicTrack,
                                           load_bag)
from synthetic_bags import PERIOD_NS, synthetic_bag

S = 1_000_000_000


# -- without a process ------------------------------------------------------------------------

def test_clock_runs_at_speed_stands_when_paused_and_ends():
    clock = PlaybackClock(10 * S, 13 * S)
    assert clock.status == clock.PAUSED and clock.time(100.0) == 10 * S
    clock.play(100.0)
    assert clock.time(100.5) == 10 * S + S // 2
    clock.set_speed(4.0, 101.0)                    # 1 s in at speed 1, then 4x
    assert clock.time(101.25) == 12 * S
    clock.pause(101.25)
    assert clock.time(500.0) == 12 * S             # paused: stands
    clock.play(600.0)
    assert not clock.check_end(600.2)
    assert clock.check_end(600.3) and clock.status == clock.ENDED
    assert clock.time(700.0) == 13 * S             # never past the end
    assert clock.play(701.0) is True               # play at the end starts over
    assert clock.time(701.0) == 10 * S and clock.status == clock.PLAYING


def test_clock_seek_clamps_to_the_span_and_speed_to_its_range():
    clock = PlaybackClock(0, 2 * S)
    assert clock.seek(5 * S, 0.0) == 2 * S and clock.seek(-S, 0.0) == 0
    assert clock.seek(S, 0.0) == S and clock.time(3.0) == S      # paused after a seek
    clock.set_speed(1e6, 0.0)
    assert clock.speed == MAX_SPEED
    clock.set_speed(0.0, 0.0)
    assert clock.speed == MIN_SPEED
    clock.set_speed(float('nan'), 0.0)
    assert clock.speed == MIN_SPEED
    with pytest.raises(ValueError, match='ends before it starts'):
        PlaybackClock(2, 1)


def _tracks(*times_per_topic, types=()):
    tracks = []
    for number, times in enumerate(times_per_topic):
        times = np.asarray(times, dtype=np.int64)
        buffer = np.arange(times.size, dtype=np.uint8)
        tracks.append(TopicTrack(
            topic=f'/t{number}', schema_name=dict(enumerate(types)).get(number, 'x/msg/X'),
            schema_encoding='ros2msg',
            schema_data=b'', message_encoding='cdr', log_times=times, buffers=[buffer],
            file_index=np.zeros(times.size, dtype=np.int64),
            starts=np.arange(times.size, dtype=np.int64),
            lengths=np.ones(times.size, dtype=np.int64)))
    return BagTracks('bag', tracks, 0, 100, [])


def test_player_sends_the_latest_per_topic_or_every_message():
    bag = _tracks([0, 10, 20, 30, 40], [5, 35])
    latest = BagPlayer(bag)
    assert latest.due(0) == [(0, 0)]
    assert latest.due(25) == [(1, 0), (0, 2)]       # 10 dropped; in log-time order
    assert latest.due(25) == []                      # nothing twice
    every = BagPlayer(bag, every_message=True)
    assert every.due(25) == [(0, 0), (1, 0), (0, 1), (0, 2)]
    assert every.due(40) == [(0, 3), (1, 1), (0, 4)]
    every.rewind(22)                                 # a seek back: the latest at or before
    assert every.due(22) == [(1, 0), (0, 2)]
    latest.rewind(25, [1])                           # a new subscriber of topic 1 only
    assert latest.due(25) == [(1, 0)]
    assert bag.tracks[0].data(3) == b'\x03'


def test_player_sends_every_event_message_as_the_live_bridge_relays_events():
    from sea_bringup.foxglove_bridge import STACK_TOPICS
    assert EVENT_TYPES == {spec.type_name for spec in STACK_TOPICS if spec.every}
    bag = _tracks([0, 10, 20], [0, 0, 10], types=('x/msg/X', 'rcl_interfaces/msg/ParameterEvent'))
    player = BagPlayer(bag)
    assert player.due(0) == [(0, 0), (1, 0), (1, 1)]    # both declarations at time 0
    assert player.due(20) == [(1, 2), (0, 2)]


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return synthetic_bag(str(tmp_path_factory.mktemp('playback') / 'run' / 'bag'),
                         duration=3.0)


def test_load_bag_reads_every_topic_by_log_time(bag):
    tracks = load_bag(bag)
    topics = {track.topic: track for track in tracks.tracks}
    assert set(topics) == {'/joint_states', '/controller_state', '/impedance_reference',
                           '/external_torque', '/parameter_events'}
    assert tracks.start == 0 and tracks.end == 3 * S
    state = topics['/controller_state']
    assert len(state) == 3 * S // PERIOD_NS + 1
    assert np.all(np.diff(state.log_times) >= 0)
    assert state.schema_encoding == 'ros2msg' and state.message_encoding == 'cdr'
    assert b'MSG: std_msgs/Header' in state.schema_data


def test_load_bag_merges_the_files_of_a_folder_by_log_time(tmp_path, bag):
    """A folder of two .mcap files and no metadata.yaml (a recorder that did not close it):
    both read, each topic's messages in one log-time order, with the warning."""
    import shutil
    folder = tmp_path / 'two'
    folder.mkdir()
    for name in ('a_0.mcap', 'a_1.mcap'):
        shutil.copy(os.path.join(bag, 'bag_0.mcap'), folder / name)
    one, two = load_bag(bag), load_bag(str(folder))
    assert two.message_count == 2 * one.message_count
    assert any('no metadata.yaml' in line for line in two.warnings), two.warnings
    state = next(track for track in two.tracks if track.topic == '/controller_state')
    assert np.all(np.diff(state.log_times) >= 0)
    assert state.data(0) == state.data(1)          # the same message of either file


def test_load_bag_refuses_missing_and_empty(tmp_path):
    with pytest.raises(PlaybackError, match='does not exist'):
        load_bag(str(tmp_path / 'nothing'))
    (tmp_path / 'x.mcap').write_bytes(b'not an mcap file')
    with pytest.raises(PlaybackError, match='not an MCAP file'):
        load_bag(str(tmp_path / 'x.mcap'))


# -- the server as a process, an independent client --------------------------------------------

def _command(*args):
    """``ros2 run sea_bringup sea_foxglove *args``, as ros2 run finds it."""
    from sea_bringup.processes import executable
    return [executable('sea_bringup', 'sea_foxglove'), *args]


def _start(bag_path, *args):
    proc = subprocess.Popen(_command('--bag', str(bag_path), '--port', '0', *args),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 1.0)
        if ready:
            line = proc.stdout.readline()
            if 'ws://' in line:
                return proc, int(line.rsplit('ws://', 1)[1].split()[0].rsplit(':', 1)[1])
            if not line:
                break
    _stop(proc)
    raise AssertionError(f'no address announced: {proc.stderr.read()}')


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode


def _control(command: int, speed: float, seek_ns: int | None, request_id: str) -> bytes:
    """A playback control request: opcode 3, command (0 play, 1 pause), speed f32, had_seek,
    seek time u64, request id (u32 length + UTF-8)."""
    rid = request_id.encode()
    return struct.pack('<BBfBQI', 3, command, speed, seek_ns is not None, seek_ns or 0,
                       len(rid)) + rid


class Client:
    """The frames the server sent, decoded: messages, times and playback states."""

    def __init__(self, ws):
        self.ws = ws
        self.channels = {}
        self.subscriptions = {}
        self.messages = []         # (wall time, topic, log time, payload)
        self.times = []            # (wall time, server time [ns])
        self.states = []           # dicts

    async def pump(self, duration: float):
        end = time.monotonic() + duration
        while (left := end - time.monotonic()) > 0:
            try:
                frame = await asyncio.wait_for(self.ws.recv(), timeout=left)
            except asyncio.TimeoutError:
                return
            self.take(frame)

    def take(self, frame):
        now = time.monotonic()
        if isinstance(frame, str):
            message = json.loads(frame)
            if message['op'] == 'advertise':
                for channel in message['channels']:
                    self.channels[channel['id']] = channel
            elif message['op'] == 'serverInfo':
                self.info = message
            return
        opcode = frame[0]
        if opcode == 1:
            sub, log_time = struct.unpack_from('<IQ', frame, 1)
            self.messages.append((now, self.channels[self.subscriptions[sub]]['topic'],
                                  log_time, bytes(frame[13:])))
        elif opcode == 2:
            self.times.append((now, struct.unpack_from('<Q', frame, 1)[0]))
        elif opcode == 5:
            status, current, speed, did_seek, length = struct.unpack_from('<BQfBI', frame, 1)
            self.states.append({'status': status, 'current_time': current, 'speed': speed,
                                'did_seek': bool(did_seek),
                                'request_id': bytes(frame[19:19 + length]).decode()})

    async def request(self, command, speed, seek_ns, request_id):
        await self.ws.send(_control(command, speed, seek_ns, request_id))
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            await self.pump(0.05)
            for state in self.states:
                if state['request_id'] == request_id:
                    return state
        raise AssertionError(f'no playback state answered request {request_id!r}')

    def clear(self):
        self.messages.clear()
        self.times.clear()


def _time_rate(times):
    """d(server time)/d(wall time) over the time frames (first to last) [-]."""
    (w0, t0), (w1, t1) = times[0], times[-1]
    return (t1 - t0) / 1e9 / (w1 - w0)


PLAY, PAUSE = 0, 1
PLAYING, PAUSED, ENDED = 0, 1, 3


@pytest.mark.process
def test_playback_serves_the_bag_and_follows_play_pause_seek_speed(bag):
    from mcap_ros2._dynamic import generate_dynamic
    from websockets.asyncio.client import connect
    tracks = load_bag(bag)
    proc, port = _start(bag)

    async def session():
        async with connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],
                           max_size=None) as ws:
            client = Client(ws)
            await client.pump(1.0)
            info = client.info
            assert {'playbackControl', 'time'} <= set(info['capabilities']), info
            assert info['dataStartTime'] == {'sec': 0, 'nsec': 0}, info
            assert info['dataEndTime'] == {'sec': 3, 'nsec': 0}, info
            by_topic = {c['topic']: c for c in client.channels.values()}
            assert set(by_topic) == {track.topic for track in tracks.tracks}
            for track in tracks.tracks:
                channel = by_topic[track.topic]
                assert (channel['encoding'], channel['schemaEncoding'],
                        channel['schemaName']) == ('cdr', 'ros2msg', track.schema_name)
                assert channel['schema'] == track.schema_data.decode()
            subs = [{'id': n, 'channelId': cid} for n, cid in enumerate(client.channels)]
            client.subscriptions = {s['id']: s['channelId'] for s in subs}
            await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

            # Paused at the start: the first message of each topic there, time standing.
            await client.pump(1.0)
            assert {topic for _, topic, _, _ in client.messages} == set(by_topic)
            assert all(log_time == 0 for _, _, log_time, _ in client.messages)
            assert {t for _, t in client.times} <= {0}
            schema = by_topic['/controller_state']
            decode = generate_dynamic(schema['schemaName'], schema['schema'])
            state = next(decode[schema['schemaName']](payload)
                         for _, topic, _, payload in client.messages
                         if topic == '/controller_state')
            assert list(state.name) == ['sea_joint'] and state.time_step == pytest.approx(2e-4)

            # Play at speed 1: the time runs at wall time; at most ~100 messages/s a topic.
            client.clear()
            answer = await client.request(PLAY, 1.0, None, 'play-1')
            assert answer['status'] == PLAYING and not answer['did_seek']
            await client.pump(0.8)
            assert len(client.times) > 10
            assert 0.6 < _time_rate(client.times) < 1.4, client.times[::10]
            played = [m for m in client.messages if m[1] == '/joint_states']
            span = client.times[-1][0] - client.times[0][0]
            assert 10 < len(played) <= 100 * span * 1.5 + 5, (len(played), span)
            log_times = [m[2] for m in played]
            assert log_times == sorted(log_times)

            # Pause: nothing after the paused time any more, the time stands.
            answer = await client.request(PAUSE, 1.0, None, 'pause')
            assert answer['status'] == PAUSED
            stood = answer['current_time']
            await client.pump(0.2)
            client.clear()
            await client.pump(0.6)
            assert all(log_time <= stood for _, _, log_time, _ in client.messages)
            assert {t for _, t in client.times} <= {stood}

            # Seek (paused) to 2 s: the latest message at or before it, no later one.
            client.clear()
            answer = await client.request(PAUSE, 1.0, 2 * S, 'seek')
            assert answer['did_seek'] and answer['current_time'] == 2 * S
            await client.pump(0.5)
            near = [log_time for _, topic, log_time, _ in client.messages
                    if topic == '/joint_states']
            assert near and all(2 * S - PERIOD_NS <= t <= 2 * S for t in near), near
            assert client.times and client.times[-1][1] == 2 * S

            # Speed 4 from 2 s: four times wall time, then the end (1 s of bag in 0.25 s).
            client.clear()
            answer = await client.request(PLAY, 4.0, None, 'fast')
            assert answer['speed'] == pytest.approx(4.0)
            await client.pump(0.15)
            rate = _time_rate([t for t in client.times if t[1] < 3 * S])
            assert 2.5 < rate < 5.5, rate
            await client.pump(1.0)
            assert any(s['status'] == ENDED for s in client.states), client.states
            assert client.times[-1][1] == 3 * S
            assert all(2 * S <= m[2] <= 3 * S for m in client.messages)

    try:
        asyncio.run(asyncio.wait_for(session(), timeout=90))
    finally:
        assert _stop(proc) == 0, proc.stderr.read()


@pytest.mark.process
def test_playback_bad_bags_one_line_exit_2(tmp_path, bag):
    (tmp_path / 'junk.mcap').write_bytes(b'\0' * 64)
    with open(os.path.join(bag, 'bag_0.mcap'), 'rb') as handle:
        head = handle.read(200)                     # the magic and the header, no chunk
    (tmp_path / 'cut_early.mcap').write_bytes(head)
    for target, expected in [(tmp_path / 'missing', 'does not exist'),
                             (tmp_path / 'junk.mcap', 'not an MCAP file'),
                             (tmp_path / 'cut_early.mcap', 'holds no message')]:
        done = subprocess.run(_command('--bag', str(target), '--port', '0'),
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, (target, done.stdout, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and expected in lines[0], done.stderr
    done = subprocess.run(_command('--bag', bag, '--port', '70000'),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr


@pytest.mark.process
def test_playback_serves_a_cut_bag_up_to_its_last_complete_chunk(tmp_path, bag):
    data = open(os.path.join(bag, 'bag_0.mcap'), 'rb').read()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) * 2 // 3])
    proc, _ = _start(cut)
    assert _stop(proc) == 0
    warnings = proc.stderr.read()
    assert 'was cut short' in warnings, warnings
