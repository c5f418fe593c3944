"""rosbag2 (Jazzy, metadata version 9) bag metadata: QoS profiles, metadata.yaml, its YAML text.

Field names, order and value forms are those rosbag2_storage writes on Jazzy
(ros2/rosbag2, branch jazzy: ``rosbag2_storage/include/rosbag2_storage/yaml.hpp``, ``qos.cpp``),
so that ``ros2 bag info|play`` and other tools read the bags as their own: QoS profiles
(:func:`qos_dict`, :func:`qos_yaml_string`), metadata.yaml (:func:`bag_metadata`) and the
YAML text in yaml-cpp's block layout (:func:`to_yaml`).
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

import yaml

__all__ = ['METADATA_VERSION', 'ROS_DISTRO', 'INFINITE_NS', 'qos_dict', 'qos_yaml_string',
           'TopicSummary', 'bag_metadata', 'metadata_yaml', 'serialized_metadata', 'to_yaml']

METADATA_VERSION = 9
#: The distribution whose bag format this writes.
ROS_DISTRO = 'jazzy'
#: RMW_DURATION_INFINITE in nanoseconds (what the graph reports for "no deadline").
INFINITE_NS = 2 ** 63 - 1


def _policy(value) -> str:
    """rmw's string of an rclpy QoS policy enum (``HistoryPolicy.KEEP_LAST`` -> keep_last)."""
    short = getattr(value, 'short_key', None)
    return short if isinstance(short, str) else str(value).lower()


def _duration(value) -> dict[str, int]:
    nanoseconds = value if isinstance(value, int) else int(value.nanoseconds)
    nanoseconds = min(max(nanoseconds, 0), INFINITE_NS)
    return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}


def qos_dict(profile) -> dict[str, Any]:
    """One offered QoS profile (an rclpy ``QoSProfile``) as rosbag2 version 9 writes it.

    A map ``history, depth, reliability, durability, deadline{sec, nsec}, lifespan{sec,
    nsec}, liveliness, liveliness_lease_duration{sec, nsec},
    avoid_ros_namespace_conventions``, the policies as rmw's strings (``keep_last``,
    ``reliable``, ``transient_local``, ``automatic``, ``unknown``, ...), infinite durations
    as ``sec: 9223372036, nsec: 854775807``.
    """
    return {
        'history': _policy(profile.history),
        'depth': int(profile.depth),
        'reliability': _policy(profile.reliability),
        'durability': _policy(profile.durability),
        'deadline': _duration(profile.deadline),
        'lifespan': _duration(profile.lifespan),
        'liveliness': _policy(profile.liveliness),
        'liveliness_lease_duration': _duration(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


# -- YAML in yaml-cpp's block layout -------------------------------------------------------------

def _scalar(value) -> str:
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    text = str(value)
    # Plain when it reads back as the same string, else double-quoted (JSON is valid YAML).
    if text and text.strip() == text and '\n' not in text and ': ' not in text \
            and not text.startswith(('- ', '#', '"', "'", '{', '[', '&', '*', '!', '|', '>',
                                     '%', '@', '`')) and ' #' not in text:
        try:
            if yaml.safe_load(text) == text:
                return text
        except yaml.YAMLError:
            pass
    return '"' + text.replace('\\', '\\\\').replace('"', '\\"') + '"'


def _is_empty_container(value) -> bool:
    return isinstance(value, (dict, list, tuple)) and len(value) == 0


def _map_lines(mapping: Mapping, indent: int) -> list[str]:
    pad = ' ' * indent
    lines = []
    for key, value in mapping.items():
        if isinstance(value, dict) and value:
            lines.append(f'{pad}{key}:')
            lines += _map_lines(value, indent + 2)
        elif isinstance(value, (list, tuple)) and value:
            lines.append(f'{pad}{key}:')
            lines += _seq_lines(value, indent + 2)
        elif _is_empty_container(value):
            lines.append(f'{pad}{key}: ' + ('{}' if isinstance(value, dict) else '[]'))
        else:
            lines.append(f'{pad}{key}: {_scalar(value)}')
    return lines


def _seq_lines(items: Sequence, indent: int) -> list[str]:
    pad = ' ' * indent
    lines = []
    for item in items:
        if isinstance(item, dict) and item:
            inner = _map_lines(item, indent + 2)
            lines.append(pad + '- ' + inner[0][indent + 2:])
            lines += inner[1:]
        elif isinstance(item, (list, tuple)) and item:
            inner = _seq_lines(item, indent + 2)
            lines.append(pad + '- ' + inner[0][indent + 2:])
            lines += inner[1:]
        elif _is_empty_container(item):
            lines.append(pad + '- ' + ('{}' if isinstance(item, dict) else '[]'))
        else:
            lines.append(f'{pad}- {_scalar(item)}')
    return lines


def to_yaml(value, indent: int = 0) -> str:
    """Block-style YAML of nested dicts/lists/scalars, no trailing newline (``YAML::Dump``).

    The text is in yaml-cpp's block layout (what rosbag2's files look like), not PyYAML's.
    """
    if isinstance(value, dict) and value:
        return '\n'.join(_map_lines(value, indent))
    if isinstance(value, (list, tuple)) and value:
        return '\n'.join(_seq_lines(value, indent))
    if _is_empty_container(value):
        return '{}' if isinstance(value, dict) else '[]'
    return _scalar(value)


def qos_yaml_string(profiles: Iterable[Mapping]) -> str:
    """The channel metadata value ``offered_qos_profiles``: the profiles as a YAML string.

    In the MCAP channel metadata the sequence is a YAML *string*; in metadata.yaml (version
    9) it is the YAML sequence itself.
    """
    return to_yaml(list(profiles))


# -- metadata.yaml ------------------------------------------------------------------------------

class TopicSummary:
    """What metadata.yaml says about one topic.

    Parameters
    ----------
    name, type_name : str
        Topic (absolute) and type (``pkg/msg/Type``).
    offered_qos_profiles : list of dict
        :func:`qos_dict` of each publisher seen when the recorder subscribed.
    type_description_hash : str
        ``RIHS01_...`` or "".
    message_count : int >= 0
        Messages written.
    """

    __slots__ = ('name', 'type_name', 'offered_qos_profiles', 'type_description_hash',
                 'message_count')

    def __init__(self, name: str, type_name: str, offered_qos_profiles, type_description_hash,
                 message_count: int = 0):
        self.name = name
        self.type_name = type_name
        self.offered_qos_profiles = list(offered_qos_profiles)
        self.type_description_hash = type_description_hash
        self.message_count = message_count


def bag_metadata(topics: Iterable[TopicSummary], relative_file: str, starting_time: int,
                 duration: int, message_count: int) -> dict:
    """The fields of metadata.yaml (without its top-level key), in rosbag2's order.

    metadata.yaml is ``rosbag2_bagfile_information:`` over version, storage_identifier,
    duration, starting_time, message_count, topics_with_message_count, compression_format,
    compression_mode, relative_file_paths, files, custom_data, ros_distro.

    Parameters
    ----------
    topics : iterable of TopicSummary
    relative_file : str
        The one storage file, relative to the bag folder (``<bag>_0.mcap``).
    starting_time : int >= 0
        Smallest log time [ns].
    duration : int >= 0
        Largest minus smallest log time [ns].
    message_count : int >= 0
        Messages written, all topics.
    """
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(duration)},
        'starting_time': {'nanoseconds_since_epoch': int(starting_time)},
        'message_count': int(message_count),
        'topics_with_message_count': [
            {'topic_metadata': {'name': topic.name, 'type': topic.type_name,
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': list(topic.offered_qos_profiles),
                                'type_description_hash': topic.type_description_hash},
             'message_count': int(topic.message_count)}
            for topic in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [relative_file],
        'files': [{'path': relative_file,
                   'starting_time': {'nanoseconds_since_epoch': int(starting_time)},
                   'duration': {'nanoseconds': int(duration)},
                   'message_count': int(message_count)}],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }


def metadata_yaml(metadata: Mapping) -> str:
    """Text of ``<bag>/metadata.yaml``."""
    return 'rosbag2_bagfile_information:\n' + to_yaml(dict(metadata), indent=2) + '\n'


def serialized_metadata(metadata: Mapping) -> str:
    """Value of the MCAP ``rosbag2`` Metadata record's ``serialized_metadata`` key."""
    return to_yaml(dict(metadata))
