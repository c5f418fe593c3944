"""sea_bag play (package sea_bag): ros2 bag play's options, services, QoS and pacing.

Fast half: the options and their checks, the plan of which messages go when
(:func:`sea_bag.play.make_plan`, ROS-free), the offered QoS, the bad inputs (one line, exit
2, before rclpy is initialised: conftest fails a fast test that initialises it), and the paced
loop :class:`sea_bag.player.Playback` with plain callables instead of publishers (lower
bounds of time only: a publish is never early; speed is the bench's). Process half: the player
as ``ros2 run sea_bag sea_bag play`` starts it, driven through its services with rclpy
clients of the same types, its topics read by subscribers in this process, and the round trip
through sea_record.

The bags are the bench's synthesized 5 kHz one-joint lockstep runs
(:func:`sea_bringup.bench.analysis.synthesize_bag`: eight topics, the offered QoS as sea_record
stores them, references transient-local at log time 0).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import threading
import time

import pytest
import yaml

from ros_harness import CONFIG
from sea_bag import cli
from sea_bag import play as bag_play
from sea_bag.play import PlayError, PlayOptions
from sea_bag.player import LagStats, Playback

STEP_NS = 200_000           # 5 kHz
TOPICS = ['/clock', '/controller_state', '/external_torque', '/impedance_reference',
          '/joint_states', '/motor_current_command', '/sea_plant_sim_node/ground_truth',
          '/spring_torque']


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """0.2 s of the synthesized lockstep run: 1000 steps of 7 topics, 6 references."""
    from sea_bringup.bench.analysis import synthesize_bag
    folder = str(tmp_path_factory.mktemp('play') / 'run')
    synthesize_bag(folder, CONFIG, 0.2)
    return folder


def _args(*argv):
    parser = argparse.ArgumentParser()
    bag_play.add_arguments(parser)
    return parser.parse_args(list(argv))


def _options(*argv):
    return bag_play.options_from_args(_args('BAG', *argv))


# -- options ------------------------------------------------------------------------------------

def test_defaults_are_those_of_ros2_bag_play():
    options = _options()
    assert (options.rate, options.clock_hz, options.delay, options.start_offset,
            options.playback_duration, options.playback_until, options.loop,
            options.start_paused, options.wait_for_all_acked) == \
        (1.0, 0.0, 0.0, 0.0, -1.0, -1, False, False, -1)


def test_clock_without_a_value_is_40_hz_and_excludes_the_bags_clock():
    assert _options('--clock').clock_hz == 40.0
    options = _options('--clock', '100', '--exclude-topics', 'spring_torque')
    assert options.clock_hz == 100.0
    assert options.exclude_topics == ('/spring_torque', '/clock')
    assert _options().exclude_topics == ()


@pytest.mark.parametrize('argv', [['-r', '0'], ['--rate', '-1'], ['-d', '-0.5'],
                                  ['--start-offset', '-1'], ['--clock', '0'],
                                  ['--playback-until-sec', '1', '--playback-until-nsec', '2']])
def test_out_of_range_options_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        _args('BAG', *argv)
    assert exit_info.value.code == 2


def test_names_resolve_as_in_the_player_node():
    options = _options('--topics', 'joint_states', '/clock', '~/own', '-m',
                       'joint_states:=/other/joint_states', '/clock:=sim_clock')
    assert options.topics == ('/joint_states', '/clock', '/rosbag2_player/own')
    assert options.remap == {'/joint_states': '/other/joint_states', '/clock': '/sim_clock'}


@pytest.mark.parametrize('rule', ['joint_states', 'a:=', ':=b', 'a:=b:=c', '1a:=b', 'a:=b c',
                                  'a//b:=c'])
def test_a_malformed_remap_is_refused(rule):
    with pytest.raises(PlayError, match='--remap'):
        bag_play.parse_remaps([rule])


def test_until_in_seconds_or_nanoseconds():
    assert _options('--playback-until-sec', '1.5').playback_until == 1_500_000_000
    assert _options('--playback-until-nsec', '7').playback_until == 7


def test_bad_regex_is_refused():
    with pytest.raises(PlayError, match='--regex'):
        _options('-e', '(')
    with pytest.raises(PlayError, match='--exclude-regex'):
        _options('-x', '[')


# -- QoS ------------------------------------------------------------------------------------------

INFINITE = {'sec': 9223372036, 'nsec': 854775807}


def _recorded(durability='volatile', reliability='reliable'):
    return {'history': 'unknown', 'depth': 0, 'reliability': reliability,
            'durability': durability, 'deadline': INFINITE, 'lifespan': INFINITE,
            'liveliness': 'automatic', 'liveliness_lease_duration': INFINITE,
            'avoid_ros_namespace_conventions': False}


def test_the_recorded_offer_is_offered_with_a_deep_history():
    offer, warning = bag_play.offer_for_topic('/x', [_recorded('transient_local')] * 2)
    assert warning is None
    assert offer == {'history': 'keep_last', 'depth': bag_play.PLAY_DEPTH,
                     'reliability': 'reliable', 'durability': 'transient_local',
                     'deadline': 0, 'lifespan': 0, 'liveliness': 'automatic',
                     'liveliness_lease_duration': 0, 'avoid_ros_namespace_conventions': False}


def test_mixed_or_no_recorded_offers_give_the_default_profile():
    offer, warning = bag_play.offer_for_topic(
        '/x', [_recorded('transient_local'), _recorded('volatile')])
    assert 'different QoS profiles' in warning
    assert (offer['reliability'], offer['durability'], offer['depth']) == \
        ('reliable', 'volatile', bag_play.PLAY_DEPTH)
    assert bag_play.offer_for_topic('/x', [])[0] == offer
    # Only history and lifespan may differ (rosbag2's all_profiles_effectively_same).
    other = dict(_recorded(), history='keep_last', depth=7, lifespan={'sec': 1, 'nsec': 0})
    assert bag_play.offer_for_topic('/x', [_recorded(), other])[1] is None


def test_an_override_wins_over_the_recorded_offer():
    overrides = bag_play.parse_qos_overrides(
        {'/x': {'history': 'keep_last', 'depth': 3, 'reliability': 'best_effort',
                'deadline': {'sec': 1, 'nsec': 5}}})
    offer, _ = bag_play.offer_for_topic('/x', [_recorded()], overrides['/x'])
    assert (offer['depth'], offer['reliability'], offer['durability'], offer['deadline']) == \
        (3, 'best_effort', 'volatile', 1_000_000_005)


def test_an_offer_makes_an_rclpy_profile():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    from sea_bag.player import qos_profile
    offer, _ = bag_play.offer_for_topic('/x', [_recorded('transient_local')])
    profile = qos_profile(offer)
    assert (profile.history, profile.depth, profile.reliability, profile.durability) == \
        (HistoryPolicy.KEEP_LAST, bag_play.PLAY_DEPTH, ReliabilityPolicy.RELIABLE,
         DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.mark.parametrize('document, match', [
    (['/x'], 'mapping of topic names'),
    ({'/x': {'history': 'keep_last', 'depth': 1, 'colour': 'red'}}, "unexpected key 'colour'"),
    ({'/x': {'depth': -1}}, 'depth'),
    ({'/x': {'depth': 1, 'reliability': 'sometimes'}}, 'reliability'),
    ({'/x': {'depth': 1, 'deadline': {'sec': 1}}}, 'sec.*nsec'),
    ({'/x': {'reliability': 'reliable'}}, 'history and/or depth'),
    ({'/x': {'history': 'keep_last'}}, 'without a depth'),
    ({'/x': 'reliable'}, 'mapping of policies'),
])
def test_a_malformed_qos_override_is_refused(document, match):
    with pytest.raises(PlayError, match=match):
        bag_play.parse_qos_overrides(document, 'qos.yaml')


# -- which topics, which messages ----------------------------------------------------------------

@pytest.mark.parametrize('argv, played', [
    ([], TOPICS),
    (['--topics', '/clock', 'joint_states'], ['/clock', '/joint_states']),
    (['-e', '/.*_torque'], ['/external_torque', '/spring_torque']),
    (['--topics', '/clock', '-e', '/.*_torque'], ['/clock', '/external_torque', '/spring_torque']),
    (['--exclude-topics', '/clock', '-x', '.*state.*'],
     ['/external_torque', '/impedance_reference', '/motor_current_command',
      '/sea_plant_sim_node/ground_truth', '/spring_torque']),
    (['-e', '/.*_torque', '-x', '/spring.*'], ['/external_torque']),
    (['--topics', '/clock', '--exclude-topics', '/clock', '/spring_torque'], []),
    (['-e', 'torque'], []),         # the whole name must match, as std::regex_match
])
def test_topic_selection_is_rosbag2s_allow_topic(argv, played):
    options = _options(*argv)
    assert [name for name in TOPICS if bag_play.allow_topic(name, options)] == played


def test_the_plan_holds_every_message_in_log_time_order(bag):
    from sea_bagfile.reader import locate_bag, read_file
    plan = bag_play.make_plan(bag, PlayOptions())
    assert [t.name for t in plan.topics] == TOPICS
    assert len(plan.times) == len(plan.data) == len(plan.topic_of) == 7006
    assert plan.times == sorted(plan.times)
    assert (plan.start, plan.end) == (0, 999 * STEP_NS)
    contents = read_file(locate_bag(bag).files[0])
    by_topic = {p.channel.topic: list(p) for p in contents.payloads.values()}
    for index, topic in enumerate(plan.topics):
        assert topic.count == len(by_topic[topic.name])
        assert [d for d, k in zip(plan.data, plan.topic_of) if k == index] == \
            by_topic[topic.name]
    # Each step in the recorder's order (the simulator's clock first), the references first.
    names = [plan.topics[k].name for k in plan.topic_of]
    assert names[:6] == ['/impedance_reference'] * 6
    assert names[6:13] == ['/clock', '/joint_states', '/spring_torque', '/external_torque',
                           '/sea_plant_sim_node/ground_truth', '/motor_current_command',
                           '/controller_state']
    transient = {t.name for t in plan.topics if t.qos['durability'] == 'transient_local'}
    assert transient == {'/impedance_reference'}


@pytest.mark.parametrize('argv, first, last', [
    (['--start-offset', '0.05'], 250, 999),
    (['--playback-duration', '0.1'], 0, 500),
    (['--start-offset', '0.05', '--playback-duration', '0.1'], 250, 750),
    (['--playback-until-nsec', str(400 * STEP_NS)], 0, 400),
    (['--playback-duration', '0.02', '--playback-until-nsec', str(400 * STEP_NS)], 0, 400),
    (['--playback-duration', '0.1', '--playback-until-nsec', str(10 * STEP_NS)], 0, 500),
])
def test_offset_duration_and_until_cut_the_plan(bag, argv, first, last):
    plan = bag_play.make_plan(bag, _options(*argv))
    steps = sorted({t // STEP_NS for t in plan.times})
    assert (steps[0], steps[-1]) == (first, last)
    assert len(plan.times) == 7 * (last - first + 1) + (6 if first == 0 else 0)


def test_a_playback_duration_of_zero_plays_nothing(bag):
    assert bag_play.make_plan(bag, _options('--playback-duration', '0')).times == []


def test_remap_and_override_name_the_published_topic_and_offer(bag, tmp_path):
    path = tmp_path / 'qos.yaml'
    path.write_text('/joint_states:\n  history: keep_last\n  depth: 5\n'
                    '  reliability: best_effort\n/nowhere:\n  depth: 1\n')
    plan = bag_play.make_plan(bag, _options('-m', '/joint_states:=/left/joint_states',
                                            'absent:=/b', '--qos-profile-overrides-path',
                                            str(path)))
    joint = next(t for t in plan.topics if t.name == '/joint_states')
    assert joint.publish_name == '/left/joint_states'
    assert (joint.qos['depth'], joint.qos['reliability']) == (5, 'best_effort')
    assert any('/absent is not a played topic' in w for w in plan.warnings)
    assert any('/nowhere is not a played topic' in w for w in plan.warnings)


def test_a_type_not_installed_is_skipped_with_a_warning_unless_asked_for(bag):
    def installed(type_name):
        return None if type_name == 'sea_msgs/msg/PlantGroundTruth' else \
            bag_play.message_class(type_name)
    plan = bag_play.make_plan(bag, PlayOptions(), installed=installed)
    assert '/sea_plant_sim_node/ground_truth' not in [t.name for t in plan.topics]
    assert plan.skipped == ['/sea_plant_sim_node/ground_truth [sea_msgs/msg/PlantGroundTruth]: '
                            'its type is not installed here; not played']
    assert len(plan.times) == 7006 - 1000
    with pytest.raises(PlayError, match='ground_truth has type sea_msgs/msg/PlantGroundTruth'):
        bag_play.make_plan(bag, _options('--topics', '/sea_plant_sim_node/ground_truth',
                                         '/clock'), installed=installed)


# -- bad input: one line, exit 2, nothing initialised ---------------------------------------------

def _cut_copy(bag, tmp_path):
    folder = tmp_path / 'cut'
    shutil.copytree(bag, folder)
    name = folder / 'run_0.mcap'
    data = name.read_bytes()
    name.write_bytes(data[:len(data) // 2])
    return str(folder)


@pytest.mark.parametrize('case, match', [
    ('missing', 'does not exist'),
    ('cut', 'is cut short'),
    ('unknown topic', '--topics: /nowhere not in the bag'),
    ('remap', "--remap 'joint_states' is not of the form old:=new"),
    ('qos key', "unexpected key 'colour'"),
    ('qos yaml', 'not valid YAML'),
    ('qos file', 'No such file'),
    ('storage', "--storage 'sqlite3': no such storage"),
    ('metadata storage', "storage 'sqlite3' is not supported"),
])
def test_bad_input_is_one_line_exit_2_before_anything_starts(bag, tmp_path, capsys, case,
                                                             match):
    qos = tmp_path / 'qos.yaml'
    qos.write_text({'qos key': '/clock: {depth: 1, colour: red}\n',
                    'qos yaml': '/clock: {depth: [\n'}.get(case, '{}\n'))
    path, extra = bag, []
    if case == 'missing':
        path = str(tmp_path / 'nothing')
    elif case == 'cut':
        path = _cut_copy(bag, tmp_path)
    elif case == 'metadata storage':
        path = str(tmp_path / 'sqlite')
        shutil.copytree(bag, path)
        meta = os.path.join(path, 'metadata.yaml')
        text = open(meta, encoding='utf-8').read().replace('storage_identifier: mcap',
                                                           'storage_identifier: sqlite3')
        open(meta, 'w', encoding='utf-8').write(text)
    extra = {'unknown topic': ['--topics', '/clock', '/nowhere'],
             'remap': ['-m', 'joint_states'],
             'qos key': ['--qos-profile-overrides-path', str(qos)],
             'qos yaml': ['--qos-profile-overrides-path', str(qos)],
             'qos file': ['--qos-profile-overrides-path', str(tmp_path / 'none.yaml')],
             'storage': ['-s', 'sqlite3']}.get(case, [])
    assert cli.main(['play', path, *extra]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('sea_bag play: error: '), err
    assert match in err, err


# -- the paced loop, with callables instead of publishers -----------------------------------------

class _Sink:
    def __init__(self):
        self.got = []

    def __call__(self, data):
        self.got.append((time.monotonic_ns(), data))


def _playback(count=20, step_ms=5, **kwargs):
    sink = _Sink()
    times = [k * step_ms * 1_000_000 for k in range(count)]
    playback = Playback(times, [sink] * count, list(range(count)), 0, times[-1], **kwargs)
    return playback, sink, times


def _in_thread(playback):
    thread = threading.Thread(target=playback.run)
    thread.start()
    return thread


def test_every_message_goes_in_order_and_never_before_it_is_due():
    for rate in (1.0, 4.0):
        playback, sink, times = _playback(rate=rate)
        started = time.monotonic_ns()
        playback.run()
        assert [d for _, d in sink.got] == list(range(20))
        for (at, _), due in zip(sink.got, times):
            assert at - started >= due / rate - 1e6     # the anchor is taken after `started`
        assert playback.stats.count == 20 and playback.stats.min_ns >= 0
        assert playback.stats.seconds >= times[-1] / rate / 1e9


def test_delay_comes_before_each_loop_and_stop_ends_it():
    playback, sink, _ = _playback(count=5, step_ms=1, loop=True, delay=0.05)
    started = time.perf_counter()
    thread = _in_thread(playback)
    while len(sink.got) < 12:
        time.sleep(0.005)
    playback.stop()
    thread.join(5)
    assert not thread.is_alive() and playback.finished
    assert playback.passes >= 2
    assert [d for _, d in sink.got[:10]] == [0, 1, 2, 3, 4] * 2
    assert time.perf_counter() - started >= 0.1          # two delays of 50 ms at least
    assert sink.got[5][0] - sink.got[4][0] >= 50e6


def test_start_paused_play_next_seek_and_resume():
    playback, sink, times = _playback(count=40, step_ms=2, start_paused=True)
    thread = _in_thread(playback)
    time.sleep(0.05)
    assert sink.got == [] and playback.is_paused()
    assert playback.command('play_next') and playback.command('play_next')
    assert [d for _, d in sink.got] == [0, 1]
    assert playback.now() == times[1]               # the clock jumped to the message
    assert playback.command('seek', times[30])
    assert playback.now() == times[30]
    assert not playback.command('seek', times[-1] + 1)    # past the end
    assert not playback.command('set_rate', 0.0)
    assert playback.command('set_rate', 2.0) and playback.get_rate() == 2.0
    assert playback.command('toggle_paused') and not playback.is_paused()
    thread.join(5)
    assert [d for _, d in sink.got] == [0, 1, *range(30, 40)]
    assert not playback.command('pause')        # the loop has ended
    assert playback.stats.count == 10 and playback.played_next == 2


def test_pause_holds_the_clock_and_resume_goes_on_from_there():
    playback, sink, times = _playback(count=30, step_ms=10)
    thread = _in_thread(playback)
    while len(sink.got) < 5:
        time.sleep(0.002)
    assert playback.command('pause')
    held = playback.now()
    count = len(sink.got)
    time.sleep(0.1)
    assert len(sink.got) == count and playback.now() == held
    resumed = time.monotonic_ns()
    assert playback.command('resume')
    thread.join(5)
    assert [d for _, d in sink.got] == list(range(30))
    # After the resume each message waits for its time from the held clock.
    for at, index in sink.got[count:]:
        assert at - resumed >= (times[index] - held) - 1e6


def test_lag_statistics_percentiles():
    stats = LagStats()
    stats.add([0, 1_500, 2_500, 3_000_000])
    stats.add([10_000] * 96)
    assert stats.count == 100 and stats.max_ns == 3_000_000 and stats.min_ns == 0
    assert stats.percentile_us(0.5) == 11 and stats.percentile_us(0.99) == 11
    assert stats.percentile_us(1.0) == 3000      # never above the largest


# -- the player as a process ----------------------------------------------------------------------

PLAYER = '/rosbag2_player'


@pytest.fixture
def ros_node():
    """A node of this test in a context of its own, and its executor."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('play_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _player(tmp_path, bag, *argv, tag='sea_bag_play'):
    from sea_bringup.processes import NodeProcess
    return NodeProcess('sea_bag', 'sea_bag', [], str(tmp_path), tag=tag,
                       arguments=['play', bag, *argv])


def _spin_until(executor, condition, timeout=30.0, what='a condition'):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'timed out after {timeout} s waiting for {what}'
        executor.spin_once(timeout_sec=0.01)


def _call(ros_node, srv_type, name, timeout=20.0, **fields):
    node, executor = ros_node
    client = node.create_client(srv_type, PLAYER + '/' + name)
    try:
        assert client.wait_for_service(timeout_sec=timeout), f'no service {name}'
        future = client.call_async(srv_type.Request(**fields))
        _spin_until(executor, future.done, timeout, f'{name} to answer')
        return future.result()
    finally:
        node.destroy_client(client)


class _Received:
    """The serialized messages a subscription got, with their receive times [ns]."""

    def __init__(self, node, topic, type_name, qos=None):
        from sea_bag.play import message_class
        from sea_ros_common import interfaces as io
        self.data, self.at = [], []
        self.subscription = node.create_subscription(
            message_class(type_name), topic, self._on_message, qos or io.LOOP_QOS, raw=True)

    def _on_message(self, data):
        self.at.append(time.monotonic_ns())
        self.data.append(data)


def _bag_messages(bag):
    from sea_bagfile.reader import locate_bag, read_file
    contents = read_file(locate_bag(bag).files[0])
    return {p.channel.topic: list(p) for p in contents.payloads.values()}


def _stamps(data):
    from sea_bagfile.stamps import stamp_ns
    return [stamp_ns(d) for d in data]


def _wait_exit(ros_node, player, timeout=60.0):
    _spin_until(ros_node[1], lambda: not player.is_running(), timeout, 'the player to end')
    return player.stop()


@pytest.mark.process
def test_services_pause_rate_play_next_seek_and_resume(bag, tmp_path, ros_node):
    from builtin_interfaces.msg import Time
    from std_srvs.srv import Empty

    from sea_msgs.srv import GetRate, IsPaused, PlayNext, Seek, SetRate
    node, executor = ros_node
    joints = _Received(node, '/joint_states', 'sensor_msgs/msg/JointState')
    with _player(tmp_path, bag, '-p', '--wait-for-all-acked', '10000') as player:
        assert _call(ros_node, IsPaused, 'is_paused').paused is True
        assert _call(ros_node, GetRate, 'get_rate').rate == 1.0
        assert _call(ros_node, SetRate, 'set_rate', rate=0.0).success is False
        assert _call(ros_node, SetRate, 'set_rate', rate=-1.0).success is False
        assert _call(ros_node, SetRate, 'set_rate', rate=0.25).success is True
        assert _call(ros_node, GetRate, 'get_rate').rate == 0.25
        _spin_until(executor, lambda: joints.subscription.get_publisher_count() > 0)
        # The first message of the plan: a reference (log time 0).
        assert _call(ros_node, PlayNext, 'play_next').success is True
        assert _call(ros_node, IsPaused, 'is_paused').paused is True
        assert _call(ros_node, Seek, 'seek', time=Time(sec=0, nanosec=500 * STEP_NS)).success
        assert _call(ros_node, Seek, 'seek', time=Time(sec=5)).success is False
        assert joints.data == []
        _call(ros_node, Empty, 'toggle_paused')
        _spin_until(executor, lambda: len(joints.data) >= 50, 30, '50 joint states')
        _call(ros_node, Empty, 'pause')
        assert _call(ros_node, IsPaused, 'is_paused').paused is True
        # What was sent before the pause may still come in (a while); nothing after it.
        settled = time.monotonic() + 0.5
        _spin_until(executor, lambda: time.monotonic() > settled)
        held = len(joints.data)
        deadline = time.monotonic() + 0.5
        _spin_until(executor, lambda: time.monotonic() > deadline)
        assert len(joints.data) == held < 500
        assert _call(ros_node, PlayNext, 'play_next').success is True
        _call(ros_node, Empty, 'resume')
        assert _wait_exit(ros_node, player) == 0
    _spin_until(executor, lambda: len(joints.data) >= 500, 10, 'the last joint states')
    assert _stamps(joints.data) == [k * STEP_NS for k in range(500, 1000)]
    assert joints.data == _bag_messages(bag)['/joint_states'][500:]


@pytest.mark.process
def test_a_transient_local_topic_reaches_a_late_subscriber(bag, tmp_path, ros_node):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from sea_msgs.srv import PlayNext
    node, executor = ros_node
    with _player(tmp_path, bag, '-p') as player:
        for _ in range(6):          # the six references, log time 0
            assert _call(ros_node, PlayNext, 'play_next').success is True
        late = _Received(node, '/impedance_reference', 'sea_msgs/msg/ImpedanceReference',
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
        _spin_until(executor, lambda: len(late.data) >= 6, 30, 'the references')
        assert late.data == _bag_messages(bag)['/impedance_reference']
        assert player.stop() == 0


_REPORT = r'played (\d+) messages in ([\d.]+) s of playback.*\(min (-?\d+) us\)'


def _report(output):
    import re
    match = re.search(_REPORT, output)
    assert match, output
    return int(match.group(1)), float(match.group(2)), int(match.group(3))


@pytest.mark.process
@pytest.mark.parametrize('rate', [0.5, 2.0])
def test_rate_paces_the_playback_never_early(bag, tmp_path, rate):
    with _player(tmp_path, bag, '--rate', str(rate), '--report') as player:
        assert player.wait(60) == 0
        output = player.output()
    count, seconds, min_lag = _report(output)
    assert count == 7006
    # The last message is 999 steps after the first; a loaded machine only makes it later.
    assert seconds >= 999 * STEP_NS / 1e9 / rate
    assert min_lag >= 0
    assert 'Bag Time' not in output            # no progress line when not on a terminal


def _play_and_collect(ros_node, tmp_path, bag, argv, topics, stop_when=None, timeout=60.0,
                      qos=None):
    """Start the player paused, subscribe ``topics`` ({name: type}; QoS ``qos[name]`` or
    the loop's), resume once matched; the messages received by topic and the player's
    output."""
    from std_srvs.srv import Empty
    node, executor = ros_node
    received = {name: _Received(node, name, type_name, (qos or {}).get(name))
                for name, type_name in topics.items()}
    with _player(tmp_path, bag, '-p', '--report', '--wait-for-all-acked', '10000',
                 *argv) as player:
        _spin_until(executor, lambda: all(r.subscription.get_publisher_count() > 0
                                          for r in received.values()), 30, 'the publishers')
        _call(ros_node, Empty, 'resume')
        if stop_when is not None:
            _spin_until(executor, lambda: stop_when(received), timeout, 'enough messages')
            player.send(signal.SIGINT)
        assert _wait_exit(ros_node, player, timeout) == 0
        output = player.output()
    deadline = time.monotonic() + 0.5
    _spin_until(executor, lambda: time.monotonic() > deadline)
    return {name: r.data for name, r in received.items()}, output


JOINT = {'/joint_states': 'sensor_msgs/msg/JointState'}


@pytest.mark.process
def test_remap_publishes_under_the_new_name(bag, tmp_path, ros_node):
    got, _ = _play_and_collect(ros_node, tmp_path, bag,
                               ['-m', '/joint_states:=/played/joint_states', '--rate', '4'],
                               {'/played/joint_states': 'sensor_msgs/msg/JointState'})
    assert got['/played/joint_states'] == _bag_messages(bag)['/joint_states']


@pytest.mark.process
@pytest.mark.parametrize('argv, steps, count', [
    (['--topics', '/joint_states', '/clock'], range(1000), 2000),
    (['-e', '/joint.*', '-x', '.*clock'], range(1000), 1000),
    (['--exclude-topics', '/clock', '/controller_state'], range(1000), 5006),
    (['--start-offset', '0.1'], range(500, 1000), 3500),
    (['--playback-duration', '0.05'], range(251), 1763),
    (['--playback-until-sec', '0.02'], range(101), 713),
])
def test_topic_and_time_options_choose_what_plays(bag, tmp_path, ros_node, argv, steps,
                                                   count):
    got, output = _play_and_collect(ros_node, tmp_path, bag, ['--rate', '4', *argv], JOINT)
    assert _stamps(got['/joint_states']) == [k * STEP_NS for k in steps]
    assert _report(output)[0] == count


@pytest.mark.process
def test_loop_starts_again_until_stopped(bag, tmp_path, ros_node):
    got, output = _play_and_collect(ros_node, tmp_path, bag, ['-l', '--rate', '0.5'], JOINT,
                                    stop_when=lambda r: len(r['/joint_states'].data) > 1500)
    stamps = _stamps(got['/joint_states'])
    assert stamps[:1000] == [k * STEP_NS for k in range(1000)]
    assert stamps[1000:1500] == [k * STEP_NS for k in range(500)]
    assert _report(output)[0] > 7006


@pytest.mark.process
def test_clock_publishes_the_bag_time_and_not_the_bags_clock(bag, tmp_path, ros_node):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    got, output = _play_and_collect(
        ros_node, tmp_path, bag, ['--clock', '50', '--rate', '0.5'],
        {'/clock': 'rosgraph_msgs/msg/Clock', **JOINT},
        qos={'/clock': QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)})
    clock = _stamps(got['/clock'])
    # 0.4 s of playback at 50 Hz: some 20 updates, not the bag's 1000 /clock messages.
    assert 5 <= len(clock) < 200
    assert clock == sorted(clock) and 0 <= clock[0] and clock[-1] <= 999 * STEP_NS
    assert len(got['/joint_states']) == 1000
    assert _report(output)[0] == 7006 - 1000


@pytest.mark.process
def test_progress_line_on_a_terminal(bag, tmp_path):
    import pty
    import subprocess

    from sea_bringup.processes import executable
    master, slave = pty.openpty()
    process = subprocess.Popen([executable('sea_bag', 'sea_bag'), 'play', bag, '--rate', '2'],
                               stdout=slave, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    os.close(slave)
    output = b''
    try:
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:         # the terminal closed with the process
                break
            if not chunk:
                break
            output += chunk
    finally:
        assert process.wait(60) == 0
        os.close(master)
    text = output.decode(errors='replace')
    assert '[RUNNING]  Bag Time' in text and 'Message 7006 / 7006' in text


@pytest.mark.process
def test_round_trip_through_sea_record_is_lossless(bag, tmp_path, ros_node):
    """sea_record recording what sea_bag play plays: every message of the bag, byte for byte
    and in order on every topic, and the same offered QoS in its metadata.yaml."""
    from std_srvs.srv import Empty

    from sea_bringup.processes import NodeProcess
    node, executor = ros_node
    copy = str(tmp_path / 'copy')
    recorder = NodeProcess('sea_bag', 'sea_record',
                           ['-p', f'output:={copy}', '-p', f'topics:=[{", ".join(TOPICS)}]'],
                           str(tmp_path), tag='sea_record')
    with recorder, _player(tmp_path, bag, '-p', '--rate', '0.5', '--wait-for-all-acked',
                           '20000') as player:
        def subscribed():
            return all(any(info.node_name == 'sea_recorder'
                           for info in node.get_subscriptions_info_by_topic(topic))
                       for topic in TOPICS)
        _spin_until(executor, subscribed, 60, 'sea_record to subscribe to every topic')
        # The test's graph shows the recorder's readers before the player's own discovery may
        # have matched them (a first message would then reach no one): a moment for it.
        time.sleep(2.0)
        _call(ros_node, Empty, 'resume')
        assert _wait_exit(ros_node, player) == 0
        assert recorder.stop() == 0
    assert _bag_messages(copy) == _bag_messages(bag)

    def offers(folder):
        with open(os.path.join(folder, 'metadata.yaml'), encoding='utf-8') as stream:
            info = yaml.safe_load(stream)['rosbag2_bagfile_information']
        return {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
                for t in info['topics_with_message_count']}
    assert offers(copy) == offers(bag)


def test_the_bench_reads_the_report_line():
    from sea_bringup.bench.play import parse_report
    playback, _, _ = _playback(count=5, step_ms=1)
    playback.run()
    numbers = parse_report('sea_bag play: ' + playback.stats.line() + '; ' +
                           playback.anchor_text() + '\n')
    assert numbers['messages'] == 5 and numbers['anchor_bag_ns'] == 0
    assert numbers['anchor_wall_ns'] == playback.anchor[0]
    assert numbers['p50'] == playback.stats.percentile_us(0.5)
    with pytest.raises(RuntimeError, match='no report line'):
        parse_report('[INFO] something else\n')


def test_lags_beyond_100_ms_land_in_millisecond_bins():
    stats = LagStats()
    stats.add([50_000_000, 250_400_000, 250_600_000, 500e9])
    assert stats.percentile_us(0.25) == 50_001
    assert stats.percentile_us(0.5) == stats.percentile_us(0.75) == 251_000
    assert stats.max_ns == 500e9 and stats.percentile_us(1.0) == 500e6
