"""``sea_bag info``: every line as ``ros2 bag info`` prints it, against values found apart.

The expected lines are built here from the mcap library's own reading of the files (the
Statistics record: message counts per channel, first and last log time), from
metadata.yaml read with PyYAML, and from the layout of rosbag2's
``format_bag_metadata.cpp`` written out line by line (19-column labels, ``%b %e %Y``
local dates through :mod:`datetime`). Bags: ``test/data/fig9_head`` (recorded), one of
``synthetic_bags`` (sea_bagfile's writer), a hand-made one with a start in 2023 and a
service's events, files cut short, and each bad input.
"""

import datetime
import io
import os
import pathlib
import shutil
import struct
import sys
import time

import pytest
import yaml
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.records import Chunk, Message

from sea_bag import cli

HERE = pathlib.Path(__file__).resolve().parent
HEAD = HERE / 'data' / 'fig9_head'
HEAD_FILE = HEAD / 'fig9_head_0.mcap'
PAD = ' ' * 19


def _run(capsys, *argv):
    """(exit code, stdout, stderr) of ``sea_bag info ARGV`` in this process."""
    code = cli.main(['info', *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _when(ns):
    """rosbag2's Start/End text, through datetime (local time, as localtime_r)."""
    seconds, rest = divmod(ns, 1_000_000_000)
    local = datetime.datetime.fromtimestamp(seconds)
    return f'{local.strftime("%b %e %Y %H:%M:%S")}.{rest:09d} ({seconds}.{rest:09d})'


def _size(total):
    for power, unit in ((4, 'TiB'), (3, 'GiB'), (2, 'MiB'), (1, 'KiB')):
        if total >= 1024 ** power:
            return f'{total / 1024 ** power:.1f} {unit}'
    return f'{total} B'


def _summary(path):
    with open(path, 'rb') as handle:
        return make_reader(handle).get_summary()


def _expected(files, size, distro, start, end, count, topics, services=None):
    """The text of ``ros2 bag info``: ``topics`` as (name, type, count, format)."""
    lines = ['', 'Files:             ' + files[0], *[PAD + name for name in files[1:]],
             f'Bag size:          {size}', 'Storage id:        mcap',
             f'ROS Distro:        {distro}',
             f'Duration:          {(end - start) // 10**9}.{(end - start) % 10**9:09d}s',
             f'Start:             {_when(start)}', f'End:               {_when(end)}',
             f'Messages:          {count}']
    rows = [f'Topic: {n} | Type: {t} | Count: {c} | Serialization Format: {f}'
            for n, t, c, f in topics]
    lines += ['Topic information: ' + rows[0], *[PAD + row for row in rows[1:]]]
    services = services or []
    lines.append(f'Service:           {len(services)}')
    rows = [f'Service: {n} | Type: {t} | Event Count: {c} | Serialization Format: {f}'
            for n, t, c, f in services]
    if rows:
        lines += ['Service information: ' + rows[0], *[' ' * 21 + row for row in rows[1:]], '']
    else:
        lines.append('Service information: ')
    return '\n'.join(lines) + '\n'


def _yaml_info(folder):
    with open(os.path.join(folder, 'metadata.yaml'), encoding='utf-8') as stream:
        return yaml.safe_load(stream)['rosbag2_bagfile_information']


def _expected_from_yaml(folder):
    """What rosbag2 prints for a bag folder: metadata.yaml, and the size of the folder."""
    info = _yaml_info(folder)
    start = info['starting_time']['nanoseconds_since_epoch']
    topics = [(t['topic_metadata']['name'], t['topic_metadata']['type'], t['message_count'],
               t['topic_metadata']['serialization_format'])
              for t in info['topics_with_message_count']]
    total = sum(os.path.getsize(os.path.join(folder, name)) for name in os.listdir(folder))
    return _expected(info['relative_file_paths'], _size(total), info['ros_distro'], start,
                     start + info['duration']['nanoseconds'], info['message_count'], topics)


def test_a_recorded_bag_prints_as_ros2_bag_info(capsys):
    code, out, err = _run(capsys, HEAD)
    assert (code, err) == (0, '')
    assert out == _expected_from_yaml(HEAD)
    # metadata.yaml and the file's summary agree: the lines hold what the file holds.
    summary = _summary(HEAD_FILE)
    stats = summary.statistics
    info = _yaml_info(HEAD)
    counts = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count'] if t['message_count']} == counts
    assert info['message_count'] == stats.message_count == 264
    assert info['starting_time']['nanoseconds_since_epoch'] == stats.message_start_time
    assert info['duration']['nanoseconds'] == stats.message_end_time - stats.message_start_time
    assert 'Bag size:          113.8 KiB\n' in out      # 106856 + 9695 bytes
    assert out.splitlines()[5] == 'Duration:          13.999800000s'


def test_metadata_yaml_names_its_folder(capsys):
    assert _run(capsys, HEAD / 'metadata.yaml') == _run(capsys, HEAD)


def test_a_bare_mcap_file_prints_its_summary(capsys):
    """rosbag2_storage_mcap: the file as given, its size, counts from its Statistics."""
    code, out, err = _run(capsys, HEAD_FILE)
    assert (code, err) == (0, '')
    summary = _summary(HEAD_FILE)
    stats = summary.statistics
    topics = [(ch.topic, summary.schemas[ch.schema_id].name,
               stats.channel_message_counts.get(cid, 0), ch.message_encoding)
              for cid, ch in sorted(summary.channels.items())]
    assert out == _expected([str(HEAD_FILE)], _size(os.path.getsize(HEAD_FILE)), 'jazzy',
                            stats.message_start_time, stats.message_end_time,
                            stats.message_count, topics)
    assert '/impedance_reference | Type: sea_msgs/msg/ImpedanceReference | Count: 0 |' in out


def test_topic_names_only(capsys):
    code, out, err = _run(capsys, HEAD, '-t')
    assert (code, err) == (0, '')
    assert out.splitlines() == [t['topic_metadata']['name']
                                for t in _yaml_info(HEAD)['topics_with_message_count']]
    assert _run(capsys, HEAD, '--topic-name')[1] == out


def test_verbose_without_services_and_both_flags(capsys):
    """--verbose prints the same lines here (no service); -t with -v warns, then -v."""
    plain = _run(capsys, HEAD)[1]
    assert _run(capsys, HEAD, '-v') == (0, plain, '')
    code, out, err = _run(capsys, HEAD, '-t', '--verbose')
    assert (code, err) == (0, '')
    assert out == ("Warning! You have set both the '-t' and '-v' parameters. The '-t' "
                   "parameter will be ignored.\n" + plain)


def test_storage_mcap_is_known(capsys):
    assert _run(capsys, HEAD, '-s', 'mcap') == _run(capsys, HEAD, '--storage', 'mcap')
    assert _run(capsys, HEAD, '-s', 'mcap')[0] == 0


def test_a_synthetic_bag(tmp_path, capsys):
    from synthetic_bags import TOPICS, synthetic_bag
    folder = synthetic_bag(str(tmp_path / 'run'), duration=0.02)
    code, out, err = _run(capsys, folder)
    assert (code, err) == (0, '')
    assert out == _expected_from_yaml(folder)
    summary = _summary(os.path.join(folder, 'run_0.mcap'))
    stats = summary.statistics
    for cid, channel in summary.channels.items():
        line = (f'Topic: {channel.topic} | Type: {TOPICS[channel.topic]} | '
                f'Count: {stats.channel_message_counts[cid]} | Serialization Format: cdr')
        assert line in out
    assert f'Messages:          {stats.message_count}\n' in out
    assert f'End:               {_when(stats.message_end_time)}\n' in out



@pytest.mark.parametrize('size, text', [
    (0, '0 B'), (1023, '1023 B'), (1024, '1.0 KiB'), (1536, '1.5 KiB'),
    (1024 ** 2 - 1, '1024.0 KiB'),          # the unit is chosen before rounding
    (1024 ** 2, '1.0 MiB'), (3 * 1024 ** 3 // 2, '1.5 GiB'), (5 * 1024 ** 5, '5120.0 TiB')])
def test_sizes_as_format_file_size(size, text):
    from sea_bag.info import format_file_size
    assert format_file_size(size) == text


def test_seconds_as_time_in_sec():
    from sea_bag.info import format_seconds
    assert format_seconds(0) == '0.000000000'
    assert format_seconds(13_999_800_000) == '13.999800000'
    assert format_seconds(7) == '0.000000007'


# -- a bag with a start in 2023, two files and a service's events ------------------------------

START = 1_700_000_000_123_456_789          # 2023-11-14 22:13:20.123456789 UTC
SERVICE_TOPIC = '/sea_control_node/set_gains/_service_event'
SERVICE_TYPE = 'sea_msgs/srv/SetGains_Event'
#: (event type, client byte, sequence number): REQUEST_SENT 0, REQUEST_RECEIVED 1,
#: RESPONSE_SENT 2, RESPONSE_RECEIVED 3. Client 7's request 1 is seen twice (sent and
#: received): one request.
EVENTS = [(0, 7, 1), (1, 7, 1), (2, 7, 1), (0, 9, 1), (0, 7, 2)]


def _event(event_type, client, sequence):
    """CDR (little-endian) of a service_msgs ServiceEvent: its info, no request/response."""
    body = struct.pack('<B3xiI', event_type, 12, 34) + bytes([client] * 16)
    body += b'\x00' * 4 + struct.pack('<q', sequence) + struct.pack('<II', 0, 0)
    return b'\x00\x01\x00\x00' + body


def _stamped_bag(folder, second_file=True):
    """A bag (BagWriter) of /joint_states (6 messages, 10 ms apart from START) and the
    service events; a second storage file copied in and listed in metadata.yaml."""
    from sea_bagfile.definitions import MessageDefinition
    from sea_bagfile.writer import BagWriter
    writer = BagWriter(str(folder))
    writer.add_topic('/joint_states', MessageDefinition('sensor_msgs/msg/JointState', 'ros2msg',
                                                        'float64[] position\n', ()), [], '')
    writer.add_topic(SERVICE_TOPIC, MessageDefinition(SERVICE_TYPE, 'ros2msg', '', ()), [], '')
    for k in range(6):
        writer.write('/joint_states', START + k * 10_000_000, START,
                     b'\x00\x01\x00\x00' + struct.pack('<Id', 1, k))
    for k, event in enumerate(EVENTS):
        writer.write(SERVICE_TOPIC, START + 5_000_000 + k, START, _event(*event))
    writer.close()
    if second_file:
        name = os.path.basename(folder)
        shutil.copy(os.path.join(folder, f'{name}_0.mcap'), os.path.join(folder, 'extra.mcap'))
        path = os.path.join(folder, 'metadata.yaml')
        text = pathlib.Path(path).read_text(encoding='utf-8')
        text = text.replace(f'  relative_file_paths:\n    - {name}_0.mcap\n',
                            f'  relative_file_paths:\n    - {name}_0.mcap\n    - extra.mcap\n')
        pathlib.Path(path).write_text(text, encoding='utf-8')
    return str(folder)


@pytest.fixture
def new_york(monkeypatch):
    """Local time five hours behind UTC in November (dates are local, as localtime_r)."""
    monkeypatch.setenv('TZ', 'America/New_York')
    time.tzset()
    yield
    monkeypatch.undo()
    time.tzset()


def test_dates_are_local_and_services_are_counted_apart(tmp_path, capsys, new_york):
    folder = _stamped_bag(tmp_path / 'stamped')
    code, out, err = _run(capsys, folder)
    assert (code, err) == (0, '')
    end = START + 50_000_000
    total = sum(os.path.getsize(os.path.join(folder, n)) for n in os.listdir(folder))
    assert out == _expected(
        ['stamped_0.mcap', 'extra.mcap'], _size(total), 'jazzy', START, end, 6,
        [('/joint_states', 'sensor_msgs/msg/JointState', 6, 'cdr')],
        [('/sea_control_node/set_gains', 'sea_msgs/srv/SetGains', len(EVENTS), 'cdr')])
    assert 'Start:             Nov 14 2023 17:13:20.123456789 (1700000000.123456789)\n' in out
    assert 'End:               Nov 14 2023 17:13:20.173456789 (1700000000.173456789)\n' in out
    assert 'Files:             stamped_0.mcap\n' + PAD + 'extra.mcap\n' in out
    assert _run(capsys, folder, '-t')[1] == '/joint_states\n'


def test_verbose_counts_requests_and_responses(tmp_path, capsys):
    """format_service_info: per file, distinct (client, sequence) requests and responses."""
    folder = _stamped_bag(tmp_path / 'stamped')
    code, out, err = _run(capsys, folder, '-v')
    assert (code, err) == (0, '')
    requests = len({(c, s) for e, c, s in EVENTS if e in (0, 1)})
    responses = len({(c, s) for e, c, s in EVENTS if e in (2, 3)})
    assert (requests, responses) == (3, 1)
    row = (f'Service: /sea_control_node/set_gains | Type: sea_msgs/srv/SetGains | '
           f'Request Count: {requests} | Response Count: {responses} | '
           'Serialization Format: cdr')
    head = _run(capsys, folder)[1].split('Service:           1\n')[0]
    # Each file's services (rosbag2_py/_info.cpp reads the files one by one).
    assert out == head + 'Service:           2\nService information: ' + row + '\n' + \
        ' ' * 21 + row + '\n\n'


# -- files cut short ---------------------------------------------------------------------------


def _complete_chunks(data, size):
    """Per topic, the messages of the chunks of ``data`` that end before byte ``size``,
    through the full file's chunk indexes (mcap's reader), and their log times."""
    summary = make_reader(io.BytesIO(data)).get_summary()
    counts, times = {}, []
    for index in summary.chunk_indexes:
        if index.chunk_start_offset + index.chunk_length > size:
            continue
        stream = io.BytesIO(data[index.chunk_start_offset:
                                 index.chunk_start_offset + index.chunk_length])
        chunk = next(StreamReader(stream, skip_magic=True, emit_chunks=True).records)
        assert isinstance(chunk, Chunk)
        for message in breakup_chunk(chunk):
            if isinstance(message, Message):
                topic = summary.channels[message.channel_id].topic
                counts[topic] = counts.get(topic, 0) + 1
                times.append(message.log_time)
    return summary, counts, times


def test_a_bag_whose_recorder_was_killed(tmp_path, capsys):
    """No metadata.yaml, the file cut in its fourth chunk: shown as far as it reads."""
    data = HEAD_FILE.read_bytes()
    folder = tmp_path / 'killed'
    folder.mkdir()
    size = int(0.6 * len(data))
    (folder / 'killed_0.mcap').write_bytes(data[:size])
    summary, counts, times = _complete_chunks(data, size)
    assert 0 < len(times) < summary.statistics.message_count
    code, out, err = _run(capsys, folder)
    assert code == 0
    topics = [(ch.topic, summary.schemas[ch.schema_id].name, counts.get(ch.topic, 0), 'cdr')
              for _, ch in sorted(summary.channels.items())]
    assert out == _expected(['killed_0.mcap'], _size(size), 'jazzy', min(times), max(times),
                            len(times), topics)
    assert err.count('\n') == 1 and 'no metadata.yaml' in err and 'cut short' in err
    assert f'{len(times)} messages' in err


def test_a_cut_bare_file(tmp_path, capsys):
    data = HEAD_FILE.read_bytes()
    size = int(0.8 * len(data))
    path = tmp_path / 'cut.mcap'
    path.write_bytes(data[:size])
    summary, counts, times = _complete_chunks(data, size)
    code, out, err = _run(capsys, path)
    assert code == 0
    topics = [(ch.topic, summary.schemas[ch.schema_id].name, counts.get(ch.topic, 0), 'cdr')
              for _, ch in sorted(summary.channels.items())]
    assert out == _expected([str(path)], _size(size), 'jazzy', min(times), max(times),
                            len(times), topics)
    assert err.count('\n') == 1 and 'cut short' in err


def test_a_closed_file_without_metadata_yaml(tmp_path, capsys):
    """The file was finished, metadata.yaml never written: its summary, and a note."""
    folder = tmp_path / 'half'
    folder.mkdir()
    shutil.copy(HEAD_FILE, folder / 'half_0.mcap')
    code, out, err = _run(capsys, folder)
    assert code == 0
    bare = _run(capsys, HEAD_FILE)[1]
    assert out == bare.replace(str(HEAD_FILE), 'half_0.mcap')
    assert err.count('\n') == 1 and 'no metadata.yaml' in err



def test_split_files_without_metadata_yaml_are_read_in_their_order(tmp_path, capsys):
    """``run_2.mcap`` before ``run_10.mcap``; topics merged by name, counts added."""
    folder = tmp_path / 'run'
    folder.mkdir()
    for name in ('run_10.mcap', 'run_2.mcap'):
        shutil.copy(HEAD_FILE, folder / name)
    code, out, err = _run(capsys, folder)
    assert code == 0 and err.count('\n') == 1
    stats = _summary(HEAD_FILE).statistics
    lines = out.splitlines()
    assert lines[1:3] == ['Files:             run_2.mcap', PAD + 'run_10.mcap']
    assert f'Messages:          {2 * stats.message_count}' in lines
    assert 'Topic: /rosout | Type: rcl_interfaces/msg/Log | Count: 40 | ' \
        'Serialization Format: cdr' in out

def test_a_listed_file_cut_short_is_noted(tmp_path, capsys):
    folder = tmp_path / 'bag'
    shutil.copytree(HEAD, folder)
    path = folder / 'fig9_head_0.mcap'
    path.write_bytes(path.read_bytes()[:5000])
    code, out, err = _run(capsys, folder)
    assert code == 0
    assert out == _expected_from_yaml(folder)
    assert err.count('\n') == 1 and 'fig9_head_0.mcap is cut short' in err


# -- bad input ---------------------------------------------------------------------------------


def _bad_yaml(folder, text):
    folder.mkdir()
    (folder / 'metadata.yaml').write_text(text, encoding='utf-8')
    return folder


@pytest.mark.parametrize('make, argv, match', [
    (lambda tmp: tmp / 'nowhere', (), "bag path '.*nowhere' does not exist"),
    (lambda tmp: tmp, (), 'is not a bag: it holds neither metadata.yaml nor an .mcap file'),
    (lambda tmp: _bad_yaml(tmp / 'b', 'rosbag2_bagfile_information: [unclosed\n'), (),
     'metadata.yaml.* does not parse'),
    (lambda tmp: _bad_yaml(tmp / 'b', 'just: text\n'), (),
     'does not parse: no "rosbag2_bagfile_information" map'),
    (lambda tmp: _bad_yaml(tmp / 'b', HEAD.joinpath('metadata.yaml').read_text().replace(
        '  duration:\n    nanoseconds: 13999800000\n', '')), (),
     "does not parse: no 'duration'"),
    (lambda tmp: _bad_yaml(tmp / 'b', HEAD.joinpath('metadata.yaml').read_text().replace(
        'message_count: 264', 'message_count: many')), (),
     "'message_count' is 'many', not an integer"),
    (lambda tmp: _bad_yaml(tmp / 'b', HEAD.joinpath('metadata.yaml').read_text().replace(
        'storage_identifier: mcap', 'storage_identifier: sqlite3')), (),
     "storage id 'sqlite3' is not known here"),
    (lambda tmp: HEAD, ('-s', 'sqlite3'), "storage id 'sqlite3' is not known here"),
    (lambda tmp: pathlib.Path(__file__), (), 'is not an MCAP file'),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, make, argv, match):
    import re
    code, out, err = _run(capsys, make(tmp_path), *argv)
    assert (code, out) == (2, '')
    assert err.count('\n') == 1 and err.startswith('sea_bag info: error: '), err
    assert re.search(match, err), err
    assert 'Traceback' not in err


def test_the_command_line(capsys, monkeypatch):
    assert cli.main([]) == 2
    assert 'info' in capsys.readouterr().err
    monkeypatch.setitem(cli.VERBS, 'nosuch', 'a verb without its module')
    assert cli.main(['nosuch', 'x']) == 2
    assert capsys.readouterr().err == \
        'sea_bag nosuch: error: this verb is not installed (no module sea_bag.nosuch)\n'
    with pytest.raises(SystemExit) as leave:
        cli.main(['info'])           # no bag: argparse's usage error
    assert leave.value.code == 2
    assert 'bag_path' in capsys.readouterr().err


@pytest.mark.process
def test_the_installed_entry_point_prints_the_same_without_rclpy(capsys):
    """``ros2 run sea_bag sea_bag info`` (the console script); the info verb loads no rclpy."""
    import subprocess
    root = HERE.parent
    script = root / 'install' / 'sea_bag' / 'lib' / 'sea_bag' / 'sea_bag'
    done = subprocess.run([str(script), 'info', str(HEAD)], capture_output=True, text=True,
                          timeout=60, check=False)
    assert (done.returncode, done.stderr) == (0, '')
    assert done.stdout == _run(capsys, HEAD)[1]
    probe = ('import sys; from sea_bag import cli; cli.main(["info", sys.argv[1]]); '
             'sys.exit("rclpy" in sys.modules)')
    done = subprocess.run([sys.executable, '-c', probe, str(HEAD)], capture_output=True,
                          text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
