"""Where each field of a CDR message lies: offsets from its .msg definition and CDR's rules.

The one layout finder of the stack, without ROS: the columnar reader reads a channel in bulk
through its first message's layout (:mod:`sea_bagfile.columnar`), the recorder reads publish
times at the leading stamp (:func:`stamp_offset`), and ``sea_ros_common.cdr.FixedLayout``
writes the loop's messages in place at the offsets found here (and checks them against
rclpy's serializer when it is built).

CDR as ROS 2 writes it (XCDR1): a 4-byte encapsulation header (its second byte 1 for
little-endian), then the fields in order, each primitive aligned to its size counted from the
end of that header; a string is a uint32 length (with its NUL), the bytes and the NUL; a
sequence a uint32 count, then its elements (an empty one adds no padding); a message of no
fields one uint8 (rosidl's ``structure_needs_at_least_one_member``). The offsets of the
fields after a string or a sequence depend on its length: they are read from a sample
message's bytes; without one, the layout stops at the first such field.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .definitions import DefinitionError, Field, message_definition, normal_type, \
    parse_definition

__all__ = ['LayoutError', 'Slot', 'Layout', 'PRIMITIVE_FORMATS', 'find_layout',
           'message_layout', 'stamp_offset']

#: numpy type codes of the .msg primitives (without byte order).
PRIMITIVE_FORMATS = {
    'bool': '?', 'byte': 'u1', 'char': 'u1', 'int8': 'i1', 'uint8': 'u1', 'int16': 'i2',
    'uint16': 'u2', 'int32': 'i4', 'uint32': 'u4', 'int64': 'i8', 'uint64': 'u8',
    'float32': 'f4', 'float64': 'f8',
}
_SIZES = {kind: np.dtype(code).itemsize for kind, code in PRIMITIVE_FORMATS.items()}
_TIME = 'builtin_interfaces/Time'


class LayoutError(ValueError):
    """A message whose layout cannot be worked out (a type without definition, a wstring, a
    message shorter than its layout, a field not in it)."""


@dataclass(frozen=True)
class Slot:
    """One primitive field, string or primitive array in a message's bytes.

    Attributes
    ----------
    name : str
        Field path: ``header.stamp.sec``, ``position``, ``name[0]``.
    format : str
        numpy type with byte order (``<f8``); ``S<n>`` for a string of n bytes with its NUL.
    offset : int
        Byte offset of the first value in the message (the encapsulation header included).
    count : int or None
        None: one value (or one string); n: an array of n values.
    """

    name: str
    format: str
    offset: int
    count: int | None = None

    @property
    def numpy_format(self):
        """The format as a numpy structured dtype takes it (``('<f8', (n,))`` for an array)."""
        return self.format if self.count is None else (self.format, (self.count,))


@dataclass(frozen=True)
class Layout:
    """The offsets of every field of one message.

    Attributes
    ----------
    slots : tuple of Slot
        Every primitive, string and primitive array, in the order of the bytes.
    lengths : tuple of (int, int)
        ``(offset, value)`` of every uint32 string length and sequence count: a message of
        the same layout has the same values there.
    size : int
        End of the last field laid out [bytes] (the message's length, without trailing
        padding, when ``complete``).
    complete : bool
        False when laid out without a sample and stopped at the first string or sequence
        (the slots before it are right).
    order : str
        ``<`` or ``>``: the byte order of the formats.
    """

    slots: tuple[Slot, ...]
    lengths: tuple[tuple[int, int], ...]
    size: int
    complete: bool
    order: str

    def slot(self, name: str) -> Slot:
        """The slot of field path ``name``.

        Raises
        ------
        LayoutError
            If the layout has no such field.
        """
        for slot in self.slots:
            if slot.name == name:
                return slot
        raise LayoutError(f'no field {name!r} in the layout (it has '
                          f'{", ".join(s.name for s in self.slots) or "none"})')


class _Stop(Exception):
    """A string or a sequence reached without a sample message: its length is unknown."""


def _align(position: int, size: int) -> int:
    # Alignment counts from the end of the 4-byte encapsulation header.
    return 4 + -(-(position - 4) // size) * size


class _Walk:
    def __init__(self, types: dict[str, list[Field]], data: bytes | None, order: str):
        self.types = types
        self.data = data
        self.order = order
        self.slots: list[Slot] = []
        self.lengths: list[tuple[int, int]] = []

    def _u32(self, position: int) -> int:
        if self.data is None:
            raise _Stop
        if position + 4 > len(self.data):
            raise LayoutError(f'message of {len(self.data)} bytes shorter than its layout '
                              f'(a length at byte {position})')
        value = int.from_bytes(self.data[position:position + 4],
                               'little' if self.order == '<' else 'big')
        self.lengths.append((position, value))
        return value

    def value(self, kind: str, name: str, position: int) -> int:
        if kind in _SIZES:
            size = _SIZES[kind]
            position = _align(position, size)
            self.slots.append(Slot(name, self.order + PRIMITIVE_FORMATS[kind], position))
            return position + size
        if kind == 'string':
            position = _align(position, 4)
            length = self._u32(position)
            if length == 0:
                raise LayoutError(f'{name}: a string of length 0 (no NUL)')
            # S<length> takes the NUL too; numpy drops trailing NULs.
            self.slots.append(Slot(name, f'S{length}', position + 4))
            return position + 4 + length
        if kind not in self.types:
            raise LayoutError(f'{name}: no definition of {kind}')
        return self.walk(kind, name + '.', position)

    def walk(self, kind: str, prefix: str, position: int) -> int:
        fields = self.types[kind]
        if not fields:
            return position + 1         # rosidl's uint8 structure_needs_at_least_one_member
        for item in fields:
            name = prefix + item.name
            if item.count is None:
                position = self.value(item.kind, name, position)
                continue
            count = item.count
            if count < 0:
                position = _align(position, 4)
                count = self._u32(position)
                position += 4
            if item.kind in _SIZES:
                if count > 0:
                    position = _align(position, _SIZES[item.kind])
                self.slots.append(Slot(name, self.order + PRIMITIVE_FORMATS[item.kind],
                                       position, count))
                position += _SIZES[item.kind] * count
            else:
                for index in range(count):
                    position = self.value(item.kind, f'{name}[{index}]', position)
        return position


def find_layout(types: dict[str, list[Field]], root: str, data: bytes | None = None) -> Layout:
    """The layout of a message of type ``root`` (``pkg/Type``), given its parsed definition.

    Parameters
    ----------
    types : dict of str to list of Field
        :func:`sea_bagfile.definitions.parse_definition` of the root's definition.
    root : str
        The message's type, ``pkg/Type``.
    data : bytes or None
        One message's CDR bytes (its string and sequence lengths, its byte order); None for
        the offsets up to the first string or sequence (``complete`` False), little-endian.

    Raises
    ------
    LayoutError
        If a type has no definition, a string has length 0, or ``data`` is shorter than its
        layout or not CDR (its second byte neither 0 nor 1).
    """
    if root not in types:
        raise LayoutError(f'no definition of {root} (the definition has '
                          f'{", ".join(types) or "no type"})')
    order = '<'
    if data is not None:
        if len(data) < 4 or data[1] not in (0, 1):
            raise LayoutError(f'not a CDR message (its {len(data)} bytes start '
                              f'{bytes(data[:4])!r})')
        order = '<' if data[1] == 1 else '>'
    walk = _Walk(types, data, order)
    try:
        size = walk.walk(root, '', 4)
        complete = True
    except _Stop:
        size = max((s.offset + np.dtype(s.format).itemsize * (s.count or 1)
                    for s in walk.slots), default=4)
        complete = False
    except RecursionError:
        raise LayoutError(f'{root}: its definition nests without end') from None
    if data is not None and size > len(data):
        raise LayoutError(f'message of {len(data)} bytes shorter than its layout ({size})')
    return Layout(tuple(walk.slots), tuple(walk.lengths), size, complete, order)


@functools.lru_cache(maxsize=None)
def _installed_types(type_name: str) -> tuple[dict[str, list[Field]], str]:
    definition = message_definition(type_name)
    if definition.encoding != 'ros2msg':
        raise LayoutError(f'{type_name}: no .msg definition installed (found '
                          f'{definition.encoding})')
    try:
        return parse_definition(type_name, definition.text), normal_type(type_name, '')
    except DefinitionError as error:
        raise LayoutError(f'{type_name}: {error}') from None


def message_layout(type_name: str, data: bytes | None = None) -> Layout:
    """:func:`find_layout` of an installed type (``pkg/msg/Type``), from its .msg files.

    Raises
    ------
    LayoutError
        If the type has no installed .msg definition, or as :func:`find_layout`.
    """
    types, root = _installed_types(type_name)
    return find_layout(types, root, data)


@functools.lru_cache(maxsize=None)
def stamp_offset(type_name: str) -> int | None:
    """Byte offset of a leading ``builtin_interfaces/Time`` in the CDR of ``type_name``.

    The Time is leading when it is the first field or, recursively, the first field of the
    first field (``std_msgs/Header``: every ``*Stamped`` type, ``JointState``, the sea_msgs
    types; ``rosgraph_msgs/Clock``, ``rcl_interfaces/Log``): at byte 4, just after the
    encapsulation header. None for any other type, or one without an installed .msg. The
    recorder reads the stamp from there without decoding the message.
    """
    try:
        types, kind = _installed_types(type_name)
    except LayoutError:
        return None
    path: list[str] = []
    while kind != _TIME:
        fields = types.get(kind)
        if not fields or fields[0].count is not None or fields[0].kind not in types \
                or len(path) > 50:
            return None
        path.append(fields[0].name)
        kind = fields[0].kind
    if not path:
        return None         # a Time itself: no message stamped by it
    layout = find_layout(types, normal_type(type_name, ''))
    return layout.slot('.'.join(path + ['sec'])).offset
