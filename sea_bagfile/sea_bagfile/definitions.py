"""Message definitions and type hashes of ROS 2 types, read from the installed interfaces.

What rosbag2 on Jazzy stores as an MCAP Schema for a topic type (its
``LocalMessageDefinitionSource``), rebuilt from the same files (:func:`message_definition`),
the RIHS01 type hash (:func:`type_hash`), and the one parser of .msg text
(:func:`msg_fields`, :func:`parse_definition`: a schema's field lines, by type). Only
``ament_index_python`` is needed: no rclpy, no message import.
"""

from __future__ import annotations

import functools
import json
import os
import re
from dataclasses import dataclass

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

__all__ = ['MessageDefinition', 'DefinitionNotFoundError', 'DefinitionError', 'Field',
           'message_definition', 'type_hash', 'split_type', 'msg_fields', 'normal_type',
           'parse_definition', 'DELIMITER']

#: The separator line rosbag2 puts before each appended definition.
DELIMITER = '=' * 80

#: .msg primitives (rosbag2's list, plus wstring, which rosbag2 would look up as a type).
PRIMITIVES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                        'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})

# A field's type: a name (pkg/Type, pkg/msg/Type or a primitive), an optional string bound
# (string<=10) and an optional array suffix ([], [3], [<=3]).
_TYPE_TOKEN = re.compile(r'^([A-Za-z][\w/]*)(?:<=\d+)?(?:\[(<=)?(\d*)\])?$')
# The line before each appended definition of a schema: a line of '='.
_SECTION = re.compile(r'^=+\s*$', re.MULTILINE)
_IDL_INCLUDE = re.compile(r'^#include\s+["<]([A-Za-z0-9_/]+)\.idl[">]', re.MULTILINE)
_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')


class DefinitionNotFoundError(LookupError):
    """No interface file for a type (package not installed, or no such file)."""


class DefinitionError(ValueError):
    """A .msg field line that cannot be read."""


@dataclass(frozen=True)
class Field:
    """One field of a .msg: ``kind`` (a primitive, ``string``, or a message type; as the
    line spells it from :func:`msg_fields`, as ``pkg/Type`` from :func:`parse_definition`),
    ``name``, and ``count`` (None: a single value; -1: a sequence, bounded or not; n: a
    fixed array of n)."""

    kind: str
    name: str
    count: int | None = None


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


def msg_fields(text: str) -> list[Field]:
    """The fields of one .msg text, in order; comments, blank lines and constants skipped.

    Raises
    ------
    DefinitionError
        If a line is neither (its type cannot be read).
    """
    fields = []
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        parts = line.split(None, 2)
        if len(parts) < 2 or '=' in parts[1] or (len(parts) > 2 and parts[2].startswith('=')):
            continue        # a constant
        match = _TYPE_TOKEN.match(parts[0])
        if not match:
            raise DefinitionError(f'cannot read the field line {line!r}')
        kind, bounded, size = match.groups()
        count = None
        if '[' in parts[0]:
            count = -1 if bounded or not size else int(size)
        fields.append(Field(kind, parts[1].split('#', 1)[0], count))
    return fields


def normal_type(kind: str, package: str) -> str:
    """``pkg/Type`` of a field's type as a .msg of ``package`` spells it (a bare ``Header``
    is ``std_msgs/Header``, as rosidl reads it); a primitive as it is."""
    if kind in PRIMITIVES:
        return kind
    parts = kind.split('/')
    if len(parts) == 1:
        return 'std_msgs/Header' if kind == 'Header' else f'{package}/{kind}'
    return f'{parts[0]}/{parts[-1]}'


def parse_definition(type_name: str, text: str) -> dict[str, list[Field]]:
    """The fields of a ros2msg schema (``pkg/msg/Type`` and its ``MSG:`` sections), by type.

    Keys are ``pkg/Type``, and so are the fields' message types; the root type is
    ``normal_type(type_name, '')``.

    Raises
    ------
    DefinitionError
        If a field line cannot be read.
    """
    def normal(fields, package):
        return [Field(normal_type(f.kind, package), f.name, f.count) for f in fields]

    root = normal_type(type_name, '')
    sections = _SECTION.split(text)
    types = {root: normal(msg_fields(sections[0]), root.split('/')[0])}
    for section in sections[1:]:
        body = section.lstrip('\n')
        head, _, rest = body.partition('\n')
        if not head.startswith('MSG:'):
            continue
        name = normal_type(head[4:].strip(), '')
        types[name] = normal(msg_fields(rest), name.split('/')[0])
    return types


def _msg_dependencies(text: str, package: str) -> list[str]:
    # Named as the field spells it, a bare name with its package prefixed (rosbag2's rule,
    # not rosidl's: a bare Header would be <package>/Header here).
    found = {field.kind if '/' in field.kind else f'{package}/{field.kind}'
             for field in msg_fields(text) if field.kind not in PRIMITIVES}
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
    except (DefinitionNotFoundError, DefinitionError):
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
