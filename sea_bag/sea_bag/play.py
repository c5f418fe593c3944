"""``sea_bag play``: a bag's messages published onto their topics, as ``ros2 bag play`` does.

``ros2 run sea_bag sea_bag play BAG [options]`` with the option names of ``ros2 bag play``
on Jazzy (ros2/rosbag2, branch jazzy, ``ros2bag/ros2bag/verb/play.py``) for what they mean
there. The serialized bytes go out as recorded (no decode and re-encode), each topic with the
QoS its publishers offered when it was recorded, at the times of the recording (log times),
scaled by ``--rate``.

This module is the verb and everything that needs no ROS graph: the options and their checks,
the bag read and the plan of which messages go when (:func:`make_plan`), so that a bad input is
a one-line error (exit 2) before anything is published. :mod:`sea_bag.player` holds the
``rosbag2_player`` node, its services and the paced loop.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import re
import sys
from dataclasses import dataclass, field

import numpy as np
import yaml

__all__ = ['PlayError', 'PlayOptions', 'PlayTopic', 'Plan', 'DEFAULT_CLOCK_HZ', 'PLAY_DEPTH',
           'add_arguments', 'main', 'options_from_args', 'parse_remaps', 'expand_name',
           'parse_qos_overrides', 'allow_topic', 'offer_for_topic', 'play_window',
           'read_bag', 'make_plan', 'message_class']

PROGRAM = 'sea_bag play'
#: [Hz] ``--clock`` without a value, as ros2 bag play.
DEFAULT_CLOCK_HZ = 40.0
#: Node name of the player, as rosbag2's (its services are ``/rosbag2_player/...``).
NODE_NAME = 'rosbag2_player'
#: History depth the player offers on a topic without an override. rosbag2 offers keep-last
#: 10 (its ``Rosbag2QoS::default_history``: the graph does not announce a publisher's history,
#: so bags hold ``unknown``); at the stack's 35,000 messages/s that is 2 ms of a reliable
#: reader's lag before DDS drops for it, so the player keeps as many as the stack's loop
#: publishers (``sea_ros_common.interfaces.LOOP_QOS``). History is local to the publisher: it
#: does not change which readers match.
PLAY_DEPTH = 1000
#: RMW_DURATION_INFINITE [ns] (as bags write "no deadline" and the like).
INFINITE_NS = 2 ** 63 - 1

_POLICIES = {
    'history': ('keep_last', 'keep_all', 'system_default'),
    'reliability': ('reliable', 'best_effort', 'system_default', 'best_available'),
    'durability': ('volatile', 'transient_local', 'system_default', 'best_available'),
    'liveliness': ('automatic', 'manual_by_topic', 'system_default', 'best_available'),
}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_VALUES = ('depth', 'avoid_ros_namespace_conventions')
#: rmw's default profile (``rmw_qos_profile_default``): what a key left out of an override
#: file, or rosbag2's default offer, takes.
_DEFAULT_OFFER = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
                  'durability': 'volatile', 'deadline': 0, 'lifespan': 0,
                  'liveliness': 'system_default', 'liveliness_lease_duration': 0,
                  'avoid_ros_namespace_conventions': False}
# A name as rcl accepts it, once made absolute: tokens of letters, digits, _ between slashes.
_TOPIC_NAME = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')


class PlayError(ValueError):
    """A bad input of ``sea_bag play``: one line, exit 2, nothing published."""


# -- options --------------------------------------------------------------------------------------

def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text} is not in the valid range (> 0.0)')
    return value


def _non_negative_float(text: str) -> float:
    value = float(text)
    if not value >= 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text} is not in the valid range (>= 0.0)')
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``ros2 bag play``'s options that apply to the stack's bags (names and defaults of
    ros2bag's ``PlayVerb``), and ``--report``."""
    parser.add_argument('bag_path', help='bag to open: a bag folder, its metadata.yaml or an '
                        '.mcap file')
    parser.add_argument('-s', '--storage', default='',
                        help='storage implementation of the bag (only mcap here; default: '
                        'detected)')
    parser.add_argument('-r', '--rate', type=_positive_float, default=1.0,
                        help='rate at which to play back messages, > 0 (default: %(default)s)')
    parser.add_argument('--topics', nargs='+', default=[], metavar='topic',
                        help='space-delimited list of topics to play (each must be in the '
                        'bag)')
    parser.add_argument('-e', '--regex', default='',
                        help='play only topics that match this regular expression (whole name)')
    parser.add_argument('-x', '--exclude-regex', default='',
                        help='regular expression of topics not to play (whole name)')
    parser.add_argument('--exclude-topics', nargs='+', default=[], metavar='topic',
                        help='space-delimited list of topics not to play')
    parser.add_argument('--qos-profile-overrides-path', metavar='FILE',
                        help='YAML file of QoS profiles by topic, overriding the recorded '
                        'offers (the format of ros2 bag play)')
    parser.add_argument('-l', '--loop', action='store_true',
                        help='start again at the beginning on reaching the end, indefinitely')
    parser.add_argument('-m', '--remap', nargs='+', default=[], metavar='old:=new',
                        help='topics to publish under another name: "old1:=new1 old2:=new2"')
    parser.add_argument('--clock', type=_positive_float, nargs='?', const=DEFAULT_CLOCK_HZ,
                        default=0.0, metavar='HZ',
                        help='publish /clock from the bag\'s time at this frequency [Hz] '
                        f'(no value: {DEFAULT_CLOCK_HZ:g}; default: off); a /clock in the bag '
                        'is then not played')
    parser.add_argument('-d', '--delay', type=_non_negative_float, default=0.0,
                        help='sleep before play (each loop) [s] (default: %(default)s)')
    parser.add_argument('--playback-duration', type=float, default=-1.0,
                        help='playback duration [s] from the start (with --start-offset); '
                        'negative: to the end (default: %(default)s)')
    until = parser.add_mutually_exclusive_group()
    until.add_argument('--playback-until-sec', type=float, default=-1.0,
                       help='play until this bag time [s since the epoch]; negative: off '
                       '(default: %(default)s); with --playback-duration the later of both')
    until.add_argument('--playback-until-nsec', type=int, default=-1,
                       help='the same in nanoseconds (default: %(default)s)')
    parser.add_argument('-p', '--start-paused', action='store_true',
                        help='start paused (~/resume, ~/toggle_paused or ~/play_next go on)')
    parser.add_argument('--start-offset', type=_non_negative_float, default=0.0,
                        help='start this many seconds into the bag (default: %(default)s)')
    parser.add_argument('--wait-for-all-acked', type=int, default=-1, metavar='TIMEOUT',
                        help='at the end, wait until every reliable reader acknowledged every '
                        'message, at most TIMEOUT ms (0: no limit; default: -1, no wait)')
    parser.add_argument('--report', action='store_true',
                        help='print, at exit, the messages played, the rate sustained and how '
                        'late the publishes were behind their due times (p50, p99, max)')
    parser.add_argument('--ros-args', nargs=argparse.REMAINDER, default=None,
                        dest='ros_args', help='ROS arguments of the player node')


@dataclass(frozen=True)
class PlayOptions:
    """The checked options of one ``sea_bag play``.

    Attributes
    ----------
    rate : float > 0
        Bag time per wall time.
    topics, exclude_topics : tuple of str
        Absolute topic names (``--topics``; ``--exclude-topics``, with ``/clock`` when the
        player publishes its own).
    regex, exclude_regex : str
        Whole-name regular expressions ("" for none).
    remap : dict of str to str
        Bag topic -> published topic, absolute names.
    loop, start_paused, report : bool
    clock_hz : float >= 0
        [Hz] /clock publishing; 0: off.
    delay, start_offset : float >= 0
        [s]
    playback_duration : float
        [s]; negative: to the end.
    playback_until : int
        [ns] bag time; negative: off.
    qos_overrides : dict of str to dict
        Topic -> profile as :func:`parse_qos_overrides` returns it.
    wait_for_all_acked : int
        [ms] at the end; negative: no wait, 0: no limit.
    ros_args : tuple of str
    """

    rate: float = 1.0
    topics: tuple = ()
    exclude_topics: tuple = ()
    regex: str = ''
    exclude_regex: str = ''
    remap: dict = field(default_factory=dict)
    loop: bool = False
    clock_hz: float = 0.0
    delay: float = 0.0
    start_offset: float = 0.0
    playback_duration: float = -1.0
    playback_until: int = -1
    start_paused: bool = False
    qos_overrides: dict = field(default_factory=dict)
    wait_for_all_acked: int = -1
    report: bool = False
    ros_args: tuple = ()


def expand_name(name: str, what: str) -> str:
    """An absolute topic name as the player node (in ``/``) resolves ``name``.

    Raises
    ------
    PlayError
        If it is not a valid topic name.
    """
    full = name if name.startswith('/') else '/' + (
        f'{NODE_NAME}/{name[2:]}' if name.startswith('~/') else name)
    if not _TOPIC_NAME.match(full):
        raise PlayError(f'{what}: {name!r} is not a valid topic name (letters, digits and _ '
                        'between slashes, not starting with a digit)')
    return full


def parse_remaps(rules) -> dict[str, str]:
    """``{old: new}`` of ``-m old:=new ...`` (absolute names).

    Raises
    ------
    PlayError
        If a rule is not ``old:=new`` with two valid topic names.
    """
    remap = {}
    for rule in rules:
        old, sep, new = rule.partition(':=')
        if not sep or not old or not new or ':=' in new:
            raise PlayError(f'--remap {rule!r} is not of the form old:=new')
        remap[expand_name(old, f'--remap {rule!r}')] = expand_name(new, f'--remap {rule!r}')
    return remap


def _duration_ns(value, where: str) -> int:
    if value is None or value == {}:
        return 0
    if not isinstance(value, dict) or 'sec' not in value or 'nsec' not in value:
        raise PlayError(f'{where}: time overrides must include both seconds (sec) and '
                        f'nanoseconds (nsec), not {value!r}')
    try:
        ns = int(value['sec']) * 1_000_000_000 + int(value['nsec'])
    except (TypeError, ValueError):
        raise PlayError(f'{where}: sec and nsec must be integers, not {value!r}') from None
    if ns < 0:
        raise PlayError(f'{where}: {value!r} may not be a negative value')
    return ns


def _profile(mapping, where: str, defaults: dict) -> dict:
    """A QoS profile map (ros2bag's keys) checked, missing keys from ``defaults``."""
    if not isinstance(mapping, dict):
        raise PlayError(f'{where}: a QoS profile must be a mapping of policies, not '
                        f'{mapping!r}')
    profile = dict(defaults)
    for key, value in mapping.items():
        if key in _DURATIONS:
            profile[key] = _duration_ns(value, f'{where}.{key}')
        elif key in _POLICIES:
            text = str(value).lower()
            if text == 'unknown':
                text = 'system_default'
            if text not in _POLICIES[key]:
                raise PlayError(f'{where}.{key}: {value!r} is not one of '
                                f'{", ".join(_POLICIES[key])}')
            profile[key] = text
        elif key == 'depth':
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise PlayError(f'{where}.depth: {value!r} must be an integer >= 0')
            profile[key] = value
        elif key == 'avoid_ros_namespace_conventions':
            if not isinstance(value, bool):
                raise PlayError(f'{where}.{key}: {value!r} must be true or false')
            profile[key] = value
        else:
            raise PlayError(f'{where}: unexpected key {key!r} for a QoS profile (keys: '
                            f'{", ".join([*_POLICIES, *_VALUES, *_DURATIONS])})')
    return profile


def parse_qos_overrides(document, path: str = 'QoS overrides') -> dict[str, dict]:
    """Topic -> profile of a ``--qos-profile-overrides-path`` file (its parsed YAML).

    The format of ``ros2 bag play`` (ros2bag ``convert_yaml_to_qos_profile``): a mapping of
    topic names to maps of ``history``, ``depth``, ``reliability``, ``durability``,
    ``deadline``, ``lifespan``, ``liveliness``, ``liveliness_lease_duration`` (``{sec,
    nsec}``) and ``avoid_ros_namespace_conventions``; keys left out take rmw's default
    profile. Durations come back in nanoseconds (0: unspecified).

    Raises
    ------
    PlayError
        For anything else: not a mapping, an unknown key or policy, a negative value.
    """
    if document is None:
        return {}
    if not isinstance(document, dict):
        raise PlayError(f'{path}: expected a mapping of topic names to QoS profiles, not '
                        f'{type(document).__name__}')
    overrides = {}
    for topic, mapping in document.items():
        name = expand_name(str(topic), path)
        overrides[name] = _profile(mapping, f'{path}: {topic}', _DEFAULT_OFFER)
        # rclpy's QoSProfile (which ros2 bag play builds from the map) wants one of them.
        if 'history' not in mapping and 'depth' not in mapping:
            raise PlayError(f'{path}: {topic}: history and/or depth settings are required')
        if mapping.get('history') == 'keep_last' and 'depth' not in mapping:
            raise PlayError(f'{path}: {topic}: history keep_last without a depth')
    return overrides


def options_from_args(args) -> PlayOptions:
    """The checked :class:`PlayOptions` of the parsed arguments.

    Raises
    ------
    PlayError
        A malformed remap, regular expression, topic name or QoS override file.
    """
    for option in ('regex', 'exclude_regex'):
        try:
            re.compile(getattr(args, option))
        except re.error as error:
            raise PlayError(f'--{option.replace("_", "-")} {getattr(args, option)!r}: not a '
                            f'regular expression ({error})') from None
    topics = tuple(dict.fromkeys(expand_name(t, '--topics') for t in args.topics))
    exclude = [expand_name(t, '--exclude-topics') for t in args.exclude_topics]
    if args.clock > 0 and '/clock' not in exclude:
        exclude.append('/clock')        # ros2 bag play: the bag's own /clock is not played
    overrides = {}
    path = args.qos_profile_overrides_path
    if path:
        try:
            with open(path, encoding='utf-8') as stream:
                document = yaml.safe_load(stream)
        except OSError as error:
            raise PlayError(f'--qos-profile-overrides-path {path!r}: {error.strerror}') \
                from None
        except yaml.YAMLError as error:
            first = str(error).splitlines()[0] if str(error) else 'invalid YAML'
            raise PlayError(f'--qos-profile-overrides-path {path!r}: not valid YAML '
                            f'({first})') from None
        overrides = parse_qos_overrides(document, path)
    if args.playback_until_nsec >= 0:
        until = int(args.playback_until_nsec)
    elif args.playback_until_sec >= 0:
        until = int(round(args.playback_until_sec * 1e9))
    else:
        until = -1
    if args.wait_for_all_acked < -1:
        raise PlayError(f'--wait-for-all-acked {args.wait_for_all_acked}: must be >= 0 (or -1)')
    return PlayOptions(
        rate=args.rate, topics=topics, exclude_topics=tuple(exclude), regex=args.regex,
        exclude_regex=args.exclude_regex, remap=parse_remaps(args.remap), loop=args.loop,
        clock_hz=args.clock, delay=args.delay, start_offset=args.start_offset,
        playback_duration=args.playback_duration, playback_until=until,
        start_paused=args.start_paused, qos_overrides=overrides,
        wait_for_all_acked=args.wait_for_all_acked, report=args.report,
        ros_args=tuple(args.ros_args or ()))


# -- which topics, which messages, when ------------------------------------------------------------

def allow_topic(name: str, options: PlayOptions) -> bool:
    """Whether topic ``name`` is played: rosbag2's ``allow_topic`` (player.cpp, Jazzy).

    Excluded (``--exclude-topics``, ``--exclude-regex``) first; then, when ``--topics`` or
    ``--regex`` is given, a topic named in ``--topics`` is played, and otherwise one that the
    regular expression matches whole.
    """
    if name in options.exclude_topics:
        return False
    if options.exclude_regex and re.fullmatch(options.exclude_regex, name):
        return False
    if options.topics or options.regex:
        if name in options.topics:
            return True
        return bool(options.regex) and re.fullmatch(options.regex, name) is not None
    return True


def play_window(starting_time: int, options: PlayOptions) -> tuple[int, int]:
    """``(start, until)`` [ns of bag time]: the messages with ``start <= t <= until`` play.

    ``start`` is the bag's starting time plus ``--start-offset``; ``until`` is the later of
    ``start + --playback-duration`` and ``--playback-until-*`` when either is given (a
    duration of 0 plays nothing), else no bound (``2**63 - 1``): rosbag2's
    ``configure_play_until_timestamp``.
    """
    start = int(starting_time) + int(round(options.start_offset * 1e9))
    duration, until = options.playback_duration, options.playback_until
    if duration < 0 and until < 0:
        return start, INFINITE_NS
    from_duration = -1
    if duration == 0:
        from_duration = -1 if until >= 0 else start - 1
    elif duration > 0:
        from_duration = start + int(round(duration * 1e9))
    return start, max(from_duration, until)


def offer_for_topic(name: str, recorded: list, override: dict | None = None) \
        -> tuple[dict, str | None]:
    """The QoS the player offers on a topic, and a warning line or None.

    rosbag2's ``publisher_qos_for_topic`` (``Rosbag2QoS::adapt_offer_to_recorded_offers``):
    an override wins; else, when every recorded publisher offered the same reliability,
    durability, deadline, liveliness and lease, that profile; else (mixed, or none recorded)
    rmw's default. The history is keep-last :data:`PLAY_DEPTH` (keep-all when recorded so)
    where rosbag2 keeps 10. Infinite durations become unspecified (0): DDS's default, the same
    offer.

    Parameters
    ----------
    recorded : list of dict
        The topic's ``offered_qos_profiles`` (rosbag2's keys).
    override : dict, optional
        From :func:`parse_qos_overrides`.

    Returns
    -------
    dict
        Keys of :func:`parse_qos_overrides`' profiles; durations [ns].
    """
    if override is not None:
        return dict(override), None
    warning = None
    profiles = []
    for index, mapping in enumerate(recorded or []):
        try:
            profiles.append(_profile(mapping, f'{name}: recorded offer {index}',
                                     _DEFAULT_OFFER))
        except PlayError as error:
            warning = f'{error}; offering the default profile'
            profiles = []
            break
    keys = ('reliability', 'durability', 'deadline', 'liveliness', 'liveliness_lease_duration')
    if profiles and all(all(p[k] == profiles[0][k] for k in keys) for p in profiles):
        offer = dict(profiles[0])
    else:
        if profiles:
            warning = (f'{name}: its {len(profiles)} recorded publishers offered different QoS '
                       'profiles; offering the default profile (as rosbag2 does)')
        offer = dict(_DEFAULT_OFFER)
    if offer['history'] != 'keep_all':
        offer['history'], offer['depth'] = 'keep_last', PLAY_DEPTH
    for key in _DURATIONS:
        if offer[key] >= INFINITE_NS:
            offer[key] = 0
    return offer, warning


@dataclass
class PlayTopic:
    """A topic of the bag that plays.

    Attributes
    ----------
    name, publish_name : str
        In the bag; published as (after ``--remap``).
    type_name : str
        ``pkg/msg/Type``.
    qos : dict
        :func:`offer_for_topic`'s offer.
    count : int
        Messages of it in the plan.
    """

    name: str
    publish_name: str
    type_name: str
    qos: dict
    count: int = 0


@dataclass
class BagContents:
    """A bag read for playing: its topics and the serialized messages of the chosen ones."""

    path: str
    topics: dict                 # name -> (type name, recorded offered QoS profiles)
    starting_time: int           # [ns] the bag's first log time (metadata's starting_time)
    end_time: int                # [ns] its last
    times: np.ndarray            # int64 [ns], the chosen messages' log times, file order
    topic_names: list            # per message
    data: list                   # per message: bytes


def _channel_qos(channel) -> list | None:
    text = channel.metadata.get('offered_qos_profiles')
    if text is None:
        return None
    try:
        value = yaml.safe_load(text) if text.strip() else []
    except yaml.YAMLError:
        return None
    return value if isinstance(value, list) else None


def read_bag(path: str, storage: str = '', wanted=None) -> BagContents:
    """Read a bag folder or .mcap file for playing.

    ``wanted(topics) -> iterable of names`` picks, from ``{name: type}`` of every topic of
    the bag, those whose messages are read (None: all).

    Raises
    ------
    PlayError
        A missing bag, a storage other than mcap, a file cut short or damaged (a bag whose
        recorder was killed: ``mcap recover`` makes a complete file of it).
    """
    from sea_bagfile.reader import BagError, check_mcap, first_line, locate_bag, read_file
    if storage not in ('', 'mcap'):
        raise PlayError(f'--storage {storage!r}: no such storage here (only mcap)')
    try:
        bag = locate_bag(path)
        for name in bag.files:
            size, complete = check_mcap(name)
            if not complete:
                raise PlayError(f'{name!r} is cut short ({size} bytes, no MCAP footer: its '
                                'recorder did not close it); `mcap recover` makes a complete '
                                'file of it')
    except BagError as error:
        raise PlayError(str(error)) from None
    for line in bag.warnings:
        print(f'{PROGRAM}: warning: {line}', file=sys.stderr)
    from_metadata = {}
    for entry in (bag.metadata or {}).get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if isinstance(meta, dict) and meta.get('name'):
            from_metadata[meta['name']] = (str(meta.get('type', '')),
                                           meta.get('offered_qos_profiles') or [])
    topics: dict = {}
    heads = []
    for name in bag.files:
        try:
            head = read_file(name, topics=())
        except BagError as error:
            raise PlayError(str(error)) from None
        heads.append(head)
        for channel in head.channels.values():
            recorded = _channel_qos(channel)
            known = from_metadata.get(channel.topic, ('', []))
            topics.setdefault(channel.topic, (head.type_of(channel) or known[0],
                                              recorded if recorded is not None else known[1]))
    chosen = set(topics if wanted is None else wanted({n: t for n, (t, _) in topics.items()}))
    times, names, data, positions, firsts, lasts = [], [], [], [], [], []
    for file_index, name in enumerate(bag.files):
        contents = read_file(name, topics=sorted(chosen))
        if contents.cut or contents.damage:
            raise PlayError(f'{name!r} is damaged: {contents.damage or "cut short"}')
        for payloads in contents.payloads.values():
            times.append(payloads.log_times)
            positions.append(payloads.starts + (file_index << 48))
            names += [payloads.channel.topic] * len(payloads)
            data += list(payloads)
        try:
            from mcap.reader import make_reader
            with open(name, 'rb') as stream:
                summary = make_reader(stream).get_summary()
            stats = summary.statistics if summary is not None else None
        except Exception as error:      # noqa: BLE001 - any unreadable summary is one line
            raise PlayError(f'{name!r}: its summary cannot be read ({first_line(error)})') \
                from None
        if stats is not None and stats.message_count:
            firsts.append(stats.message_start_time)
            lasts.append(stats.message_end_time)
    all_times = np.concatenate(times) if times else np.zeros(0, dtype=np.int64)
    where = np.concatenate(positions) if positions else np.zeros(0, dtype=np.int64)
    order = np.lexsort((where, all_times))     # log time, ties in file order
    info = bag.metadata or {}
    start = (info.get('starting_time') or {}).get('nanoseconds_since_epoch')
    if start is None:
        start = min(firsts) if firsts else int(all_times.min()) if all_times.size else 0
    duration = (info.get('duration') or {}).get('nanoseconds')
    end = int(start) + int(duration) if duration is not None else (
        max(lasts) if lasts else int(all_times.max()) if all_times.size else int(start))
    return BagContents(path, topics, int(start), int(end), all_times[order],
                       [names[k] for k in order.tolist()], [data[k] for k in order.tolist()])


def message_class(type_name: str):
    """The installed message class of ``pkg/msg/Type``, or None when it is not installed."""
    from sea_bagfile.definitions import split_type
    try:
        package, namespace, name = split_type(type_name)
        return getattr(importlib.import_module(f'{package}.{namespace}'), name)
    except (ImportError, AttributeError, ValueError):
        return None


@dataclass
class Plan:
    """What plays: the topics and the messages in the order and at the bag times they go.

    Attributes
    ----------
    topics : list of PlayTopic
    times : list of int
        [ns] bag time of each message, non-decreasing.
    topic_of : list of int
        Index into ``topics`` of each message.
    data : list of bytes
        Each message's serialized bytes, as recorded.
    start, until : int
        [ns] the window of :func:`play_window`.
    end : int
        [ns] the bag's last time.
    skipped : list of str
        One line per topic not played because its type is not installed.
    warnings : list of str
    """

    topics: list
    times: list
    topic_of: list
    data: list
    start: int
    until: int
    end: int
    skipped: list = field(default_factory=list)
    warnings: list = field(default_factory=list)


def make_plan(bag_path: str, options: PlayOptions, storage: str = '',
              installed=message_class) -> Plan:
    """Read the bag and decide what plays, checking everything that could stop playback.

    Topics: :func:`allow_topic`, and only those whose type is installed here (a warning line
    for each other one; but a topic named in ``--topics`` must be in the bag and installed).
    Messages: those of the played topics in ``play_window``, in log-time order (ties in file
    order), with their bytes.

    Raises
    ------
    PlayError
        Bad bag (:func:`read_bag`), a ``--topics`` name not in the bag or of a type not
        installed, a remapped name that is not valid.
    """
    skipped: list[str] = []
    chosen: dict[str, str] = {}

    def wanted(types: dict) -> list[str]:
        missing = [name for name in options.topics if name not in types]
        if missing:
            raise PlayError(f'--topics: {", ".join(missing)} not in the bag (its topics: '
                            f'{", ".join(sorted(types)) or "none"})')
        for name in sorted(types):
            if not allow_topic(name, options):
                continue
            type_name = types[name]
            if installed(type_name) is None:
                if name in options.topics:
                    raise PlayError(f'--topics: {name} has type {type_name or "(none)"}, '
                                    'which is not installed here: it cannot be published')
                skipped.append(f'{name} [{type_name or "no schema"}]: its type is not '
                               'installed here; not played')
                continue
            chosen[name] = type_name
        return list(chosen)

    bag = read_bag(bag_path, storage, wanted)
    start, until = play_window(bag.starting_time, options)
    warnings = [f'--remap {old}:={new}: {old} is not a played topic of the bag'
                for old, new in options.remap.items() if old not in chosen]
    warnings += [f'--qos-profile-overrides-path: {name} is not a played topic of the bag'
                 for name in options.qos_overrides if name not in chosen]
    topics, index = [], {}
    for name, type_name in chosen.items():
        qos, warning = offer_for_topic(name, bag.topics[name][1], options.qos_overrides.get(name))
        if warning:
            warnings.append(warning)
        index[name] = len(topics)
        topics.append(PlayTopic(name, options.remap.get(name, name), type_name, qos))
    times = bag.times
    lo = int(np.searchsorted(times, start, side='left'))
    hi = int(np.searchsorted(times, until, side='right'))
    topic_of = [index[name] for name in bag.topic_names[lo:hi]]
    for k in topic_of:
        topics[k].count += 1
    return Plan(topics, times[lo:hi].tolist(), topic_of, bag.data[lo:hi], start, until,
                bag.end_time, skipped, warnings)


# -- the verb ---------------------------------------------------------------------------------------

def main(args) -> int:
    """``sea_bag play``: 0 after playback (or Ctrl-C), 2 for a bad input (one line on stderr,
    nothing published)."""
    try:
        options = options_from_args(args)
        plan = make_plan(args.bag_path, options, args.storage)
    except PlayError as error:
        print(f'{PROGRAM}: error: {error}', file=sys.stderr)
        return 2
    for line in plan.skipped + plan.warnings:
        print(f'{PROGRAM}: warning: {line}', file=sys.stderr)
    if not plan.topics:
        print(f'{PROGRAM}: warning: no topic of {args.bag_path!r} to play', file=sys.stderr)
    from .player import run
    return run(plan, options, program=PROGRAM, bag_path=os.fspath(args.bag_path))
