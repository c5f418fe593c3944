"""Message definitions and type hashes of ROS 2 types, read from the installed interfaces.

What rosbag2 on Jazzy stores as an MCAP Schema for a topic type (its
``LocalMessageDefinitionSource``), rebuilt from the same files (:func:`message_definition`),
and the RIHS01 type hash (:func:`type_hash`). Only ``ament_index_python`` is needed: no
rclpy, no message import.
"""

from __future__ import annotations

import functools
import json
import os
import re
from dataclasses import dataclass

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

__all__ = ['MessageDefinition', 'DefinitionNotFoundError', 'message_definition', 'type_hash',
           'split_type', 'stamp_offset', 'DELIMITER']

#: The separator line rosbag2 puts before each appended definition.
DELIMITER = '=' * 80

#: .msg primitives (rosbag2's list, plus wstring, which rosbag2 would look up as a type).
PRIMITIVES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                        'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})

# The type of a field or constant line: first word, before an optional array suffix, followed
# by white space. Comment lines start with '#' and never match.
_MSG_FIELD_TYPE = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:\[[^\]]*\])?\s+', re.MULTILINE)
_IDL_INCLUDE = re.compile(r'^#include\s+["<]([A-Za-z0-9_/]+)\.idl[">]', re.MULTILINE)
_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')


class DefinitionNotFoundError(LookupError):
    """No interface file for a type (package not installed, or no such file)."""


@dataclass(frozen=True)
class MessageDefinition:
    """A complete message definition, as stored in an MCAP Schema record.

    Attributes
    ----------
    type_name : str
        ``pkg/msg/Type``.
    encoding : str
        ``ros2msg``, ``ros2idl``, or ``unknown`` (no definition found; ``text`` empty).
    text : str
        The concatenated definitions.
    dependencies : tuple of str
        The appended types in order (as the delimiters name them).
    """

    type_name: str
    encoding: str
    text: str
    dependencies: tuple[str, ...]


def split_type(type_name: str) -> tuple[str, str, str]:
    """``(package, namespace, Type)`` of ``pkg/msg/Type`` or ``pkg/Type`` (namespace ``msg``).

    Raises
    ------
    ValueError
        If the name is neither form.
    """
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise ValueError(f'type name {type_name!r} is not pkg/msg/Type or pkg/Type')
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


def _interface_path(type_name: str, extension: str) -> str:
    package, namespace, name = split_type(type_name)
    try:
        share = get_package_share_directory(package)
    except PackageNotFoundError:
        raise DefinitionNotFoundError(f'{type_name}: package {package!r} not found') from None
    return os.path.join(share, namespace, name + extension)


@functools.lru_cache(maxsize=None)
def _read(type_name: str, extension: str) -> str:
    path = _interface_path(type_name, extension)
    try:
        with open(path, encoding='utf-8') as handle:
            return handle.read()
    except FileNotFoundError:
        raise DefinitionNotFoundError(f'{type_name}: no {path}') from None


def _msg_dependencies(text: str, package: str) -> list[str]:
    found = set()
    for kind in _MSG_FIELD_TYPE.findall(text):
        if kind in PRIMITIVES:
            continue
        found.add(kind if '/' in kind else f'{package}/{kind}')
    return sorted(found)


def _idl_dependencies(text: str) -> list[str]:
    return sorted(set(_IDL_INCLUDE.findall(text)))


def _concatenate(root: str, extension: str, tag: str, dependencies_of) -> tuple[str, list[str]]:
    seen: set[str] = set()
    order: list[str] = []

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f'definition of {root} nests deeper than 50 levels')
        text = _read(type_name, extension)
        result = text
        for dependency in dependencies_of(text, split_type(type_name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                order.append(dependency)
                result += f'\n{DELIMITER}\n{tag}: {dependency}\n' + append(dependency, depth - 1)
        return result

    return append(root, 50), order


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> MessageDefinition:
    """The complete definition of ``type_name`` (``pkg/msg/Type``), as rosbag2 builds it.

    Falls back to the .idl files when a .msg is missing, and to an empty ``unknown``
    definition when neither is found.

    - encoding ``ros2msg``: the type's own ``share/<pkg>/msg/<Type>.msg`` text first,
      verbatim; then every type it uses, once each, depth-first, the dependencies of one
      definition in sorted order. Each is appended as a newline, a line of 80 ``=``,
      ``MSG: <pkg>/<Type>`` (the name as the field spells it, a bare same-package name with
      its package prefixed) and that type's .msg text. Primitive types are skipped.
    - encoding ``ros2idl`` when some .msg file is missing: the same with the ``.idl`` files,
      ``IDL: <pkg>/msg/<Type>`` delimiters (the root included) and the dependencies taken
      from the ``#include`` lines.
    """
    try:
        text, order = _concatenate(type_name, '.msg', 'MSG', _msg_dependencies)
        return MessageDefinition(type_name, 'ros2msg', text, tuple(order))
    except DefinitionNotFoundError:
        pass
    try:
        text, order = _concatenate(type_name, '.idl', 'IDL',
                                   lambda text, package: _idl_dependencies(text))
        return MessageDefinition(type_name, 'ros2idl',
                                 f'{DELIMITER}\nIDL: {type_name}\n' + text, tuple(order))
    except (DefinitionNotFoundError, ValueError):
        return MessageDefinition(type_name, 'unknown', '', ())


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """``RIHS01_<64 hex>`` of ``type_name`` from rosidl's .json file, or "" if there is none.

    The file is ``share/<pkg>/msg/<Type>.json``, which rosidl writes next to the .msg
    (``type_hashes``).
    """
    try:
        path = _interface_path(type_name, '.json')
        with open(path, encoding='utf-8') as handle:
            hashes = json.load(handle).get('type_hashes', [])
    except (DefinitionNotFoundError, ValueError, OSError):
        return ''
    package, namespace, name = split_type(type_name)
    full = f'{package}/{namespace}/{name}'
    for entry in hashes:
        if entry.get('type_name') == full:
            return str(entry.get('hash_string', ''))
    return ''


def _first_field_type(type_name: str) -> str | None:
    try:
        text = _read(type_name, '.msg')
    except (DefinitionNotFoundError, ValueError):
        return None
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or '=' in line:
            continue        # a constant, not a field
        kind = parts[0]
        if kind in PRIMITIVES or '[' in kind or '<' in kind:
            return kind
        return kind if '/' in kind else f'{split_type(type_name)[0]}/{kind}'
    return None


@functools.lru_cache(maxsize=None)
def stamp_offset(type_name: str) -> int | None:
    """Byte offset of a leading ``builtin_interfaces/Time`` in the CDR of ``type_name``.

    4 (just after the encapsulation header) when the first field is a Time or, recursively,
    a message whose first field is one (``std_msgs/Header``: every ``*Stamped`` type,
    ``JointState``, the sea_msgs types, ``rosgraph_msgs/Clock``, ``rcl_interfaces/Log``);
    None otherwise. The recorder reads the stamp from there without decoding the message.
    """
    kind = type_name
    for _ in range(10):
        first = _first_field_type(kind)
        if first is None:
            return None
        if first in ('builtin_interfaces/Time', 'builtin_interfaces/msg/Time'):
            return 4
        if first in PRIMITIVES or '[' in first or '<' in first:
            return None
        kind = first
    return None
