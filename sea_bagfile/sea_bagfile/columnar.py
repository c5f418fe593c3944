"""A channel's messages decoded in bulk into numpy arrays, one array per field.

The stack's own messages have a fixed CDR layout once their strings and sequences have a
fixed length (``JointState`` of one joint, the sea_msgs types, ``WrenchStamped``,
``Float64``): the offset of every field is then the same in every message, and
:func:`columns` reads all messages at once through a numpy structured dtype over their
bytes. Any other channel is decoded message by message with mcap-ros2-support and flattened
into the same columns.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from mcap_ros2.decoder import DecoderFactory

from .reader import Payloads

__all__ = ['ColumnarError', 'Field', 'parse_definition', 'fixed_layout', 'columns',
           'decode_each', 'flatten']

_PRIMITIVES = {
    'bool': '?', 'byte': 'u1', 'char': 'u1', 'int8': 'i1', 'uint8': 'u1', 'int16': 'i2',
    'uint16': 'u2', 'int32': 'i4', 'uint32': 'u4', 'int64': 'i8', 'uint64': 'u8',
    'float32': 'f4', 'float64': 'f8',
}
_TYPE_TOKEN = re.compile(r'^([A-Za-z][\w/]*)(?:<=\d+)?(?:\[(<=)?(\d*)\])?$')


class ColumnarError(ValueError):
    """A schema the columnar reader cannot lay out (it falls back to per-message decoding)."""


@dataclass(frozen=True)
class Field:
    """One field of a .msg: ``kind`` (primitive, ``string`` or ``pkg/Type``), ``name``, and
    ``count`` (None: a single value; -1: a sequence; n: a fixed array of n)."""

    kind: str
    name: str
    count: int | None = None


def _normal(kind: str, package: str) -> str:
    if kind in _PRIMITIVES or kind in ('string', 'wstring'):
        return kind
    parts = kind.split('/')
    if len(parts) == 1:
        return 'std_msgs/Header' if kind == 'Header' else f'{package}/{kind}'
    return f'{parts[0]}/{parts[-1]}'


def _fields(text: str, package: str) -> list[Field]:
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
            raise ColumnarError(f'cannot read the field line {line!r}')
        kind, bounded, size = match.groups()
        count = None
        if '[' in parts[0]:
            count = -1 if bounded or not size else int(size)
        fields.append(Field(_normal(kind, package), parts[1], count))
    return fields


def parse_definition(type_name: str, text: str) -> dict[str, list[Field]]:
    """The fields of a ros2msg schema (``pkg/msg/Type`` and its ``MSG:`` sections), by type.

    Keys are ``pkg/Type``; the root type is ``_normal(type_name)``.

    Raises
    ------
    ColumnarError
        If a field line cannot be read.
    """
    root = _normal(type_name, '')
    sections = re.split(r'^=+\s*$', text, flags=re.MULTILINE)
    types = {root: _fields(sections[0], root.split('/')[0])}
    for section in sections[1:]:
        body = section.lstrip('\n')
        head, _, rest = body.partition('\n')
        if not head.startswith('MSG:'):
            continue
        name = _normal(head[4:].strip(), '')
        types[name] = _fields(rest, name.split('/')[0])
    return types


def _align(position: int, size: int) -> int:
    # Alignment counts from the end of the 4-byte encapsulation header.
    return 4 + -(-(position - 4) // size) * size


class _Layout:
    """Offsets of every field in one message; the length fields every message must share.

    CDR (XCDR1, what ROS 2 writes): a 4-byte encapsulation header (its second byte 1 for
    little-endian), then the fields in order, each primitive aligned to its size counted
    from the end of that header; a string is a uint32 length (with its NUL), the bytes and
    the NUL; a sequence a uint32 count, then its elements (an empty one adds no padding).
    """

    def __init__(self, types: dict[str, list[Field]], root: str, data: bytes, order: str):
        self.types = types
        self.data = data
        self.order = order
        self.names: list[str] = []
        self.formats: list = []
        self.offsets: list[int] = []
        self.lengths: list[tuple[int, int]] = []     # (offset of a uint32 length, its value)
        self.position = self.walk(root, '', 4)

    def _u32(self, position: int) -> int:
        if position + 4 > len(self.data):
            raise ColumnarError('message shorter than its layout')
        return int(np.frombuffer(self.data, dtype=self.order + 'u4', count=1,
                                 offset=position)[0])

    def _add(self, name: str, form, offset: int) -> None:
        self.names.append(name)
        self.formats.append(form)
        self.offsets.append(offset)

    def value(self, kind: str, name: str, position: int) -> int:
        if kind in _PRIMITIVES:
            size = np.dtype(_PRIMITIVES[kind]).itemsize
            position = _align(position, size)
            self._add(name, self.order + _PRIMITIVES[kind], position)
            return position + size
        if kind == 'string':
            position = _align(position, 4)
            length = self._u32(position)
            if length == 0:
                raise ColumnarError(f'{name}: a string of length 0 (no NUL)')
            self.lengths.append((position, length))
            # S<length> takes the NUL too; numpy drops trailing NULs.
            self._add(name, f'S{length}', position + 4)
            return position + 4 + length
        if kind not in self.types:
            raise ColumnarError(f'{name}: no definition of {kind}')
        return self.walk(kind, name + '.', position)

    def walk(self, kind: str, prefix: str, position: int) -> int:
        for item in self.types[kind]:
            name = prefix + item.name
            if item.count is None:
                position = self.value(item.kind, name, position)
                continue
            count = item.count
            if count < 0:
                position = _align(position, 4)
                count = self._u32(position)
                self.lengths.append((position, count))
                position += 4
            if item.kind in _PRIMITIVES and count > 0:
                size = np.dtype(_PRIMITIVES[item.kind]).itemsize
                position = _align(position, size)
                self._add(name, (self.order + _PRIMITIVES[item.kind], (count,)), position)
                position += size * count
            elif item.kind in _PRIMITIVES:
                self._add(name, (self.order + _PRIMITIVES[item.kind], (0,)), position)
            else:
                for index in range(count):
                    position = self.value(item.kind, f'{name}[{index}]', position)
        return position


def _layout(payloads: Payloads) -> tuple[np.dtype, list[tuple[str, int]]] | None:
    """The structured dtype of the first message (with hidden fields ``_encapsulation`` and
    ``_length<i>`` over its byte order and length fields), and those fields' values; None when
    the lengths differ or the schema cannot be laid out."""
    schema = payloads.schema
    if schema is None or schema.encoding != 'ros2msg' or len(payloads) == 0:
        return None
    lengths = payloads.lengths
    length = int(lengths[0])
    if length < 4 or np.any(lengths != length):
        return None
    first = payloads.data(0)
    if first[1] not in (0, 1):
        return None
    try:
        types = parse_definition(schema.name, schema.data.decode('utf-8'))
        layout = _Layout(types, _normal(schema.name, ''), first, '<' if first[1] == 1 else '>')
    except (ColumnarError, UnicodeDecodeError, KeyError, RecursionError):
        return None
    if layout.position > length:
        return None
    names, formats, offsets = list(layout.names), list(layout.formats), list(layout.offsets)
    expected = [('_encapsulation', first[1])]
    names.append('_encapsulation')
    formats.append('u1')
    offsets.append(1)
    for index, (offset, value) in enumerate(layout.lengths):
        expected.append((f'_length{index}', value))
        names.append(f'_length{index}')
        formats.append(layout.order + 'u4')
        offsets.append(offset)
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                      'itemsize': length})
    return dtype, expected


def _bulk(payloads: Payloads) -> dict[str, np.ndarray] | None:
    """The columns read at once through the first message's layout; None unless every message
    has that layout (same length, byte order, string and sequence lengths)."""
    found = _layout(payloads)
    if found is None:
        return None
    dtype, expected = found
    rows = np.lib.stride_tricks.sliding_window_view(payloads.buffer, dtype.itemsize)
    records = np.ascontiguousarray(rows[payloads.starts]).view(dtype)[:, 0]
    for name, value in expected:
        if np.any(records[name] != value):
            return None
    return {name: records[name] for name in dtype.names if not name.startswith('_')}


def fixed_layout(payloads: Payloads) -> bool:
    """Whether every message of ``payloads`` has one fixed layout (so :func:`columns` reads
    them in bulk): a ros2msg schema, the same length, byte order and string and sequence
    lengths."""
    return _bulk(payloads) is not None


def decode_each(payloads: Payloads) -> list:
    """Every message of ``payloads`` decoded by mcap-ros2-support (objects with the fields as
    attributes), in order.

    Raises
    ------
    ColumnarError
        If the channel has no schema mcap-ros2-support can decode with.
    """
    decoder = DecoderFactory().decoder_for(payloads.channel.message_encoding, payloads.schema)
    if decoder is None:
        raise ColumnarError(f'{payloads.channel.topic}: cannot decode its messages (encoding '
                            f'{payloads.channel.message_encoding!r}, no ros2msg schema)')
    return [decoder(data) for data in payloads]


def flatten(message, types: dict[str, list[Field]], kind: str, prefix: str = '') -> dict:
    """``{path: value}`` of one decoded message, paths as :func:`columns` names them."""
    values = {}
    for item in types[kind]:
        name = prefix + item.name
        value = getattr(message, item.name)
        if item.count is None:
            if item.kind in types:
                values.update(flatten(value, types, item.kind, name + '.'))
            else:
                values[name] = value.encode('utf-8') if isinstance(value, str) else value
        elif item.kind in _PRIMITIVES:
            values[name] = np.frombuffer(value, dtype=np.uint8) \
                if isinstance(value, (bytes, bytearray)) else np.asarray(value)
        else:
            for index, element in enumerate(value):
                if item.kind in types:
                    values.update(flatten(element, types, item.kind, f'{name}[{index}]' + '.'))
                else:
                    values[f'{name}[{index}]'] = element.encode('utf-8')
    return values


def _stack(rows: list[dict]) -> dict[str, np.ndarray]:
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    result = {}
    for name in names:
        values = [row.get(name) for row in rows]
        if any(value is None for value in values):
            array = np.empty(len(values), dtype=object)
            array[:] = values
        elif isinstance(values[0], np.ndarray):
            if len({value.shape for value in values}) == 1:
                array = np.stack(values) if values else np.empty((0, 0))
            else:
                array = np.empty(len(values), dtype=object)
                array[:] = values
        else:
            array = np.asarray(values)
        result[name] = array
    return result


def columns(payloads: Payloads) -> dict[str, np.ndarray]:
    """Every field of every message of a channel as one array each.

    In bulk when :func:`fixed_layout` finds one layout (worked out from the channel's
    ros2msg schema and its first message; every message must have the same length, byte
    order and string and sequence lengths); else (lengths that differ, a type it does not
    know) through :func:`decode_each` (mcap-ros2-support), flattened (a field some messages
    lack, or a primitive sequence whose length varies, then gives an object array).

    Column names are field paths: ``header.stamp.sec``, ``wrench.torque.z``. A primitive
    array or sequence is one 2-D column (messages x elements); elements of string or message
    arrays are columns of their own: ``name[0]``. Strings are numpy bytes (``S``) arrays,
    UTF-8.

    Raises
    ------
    ColumnarError
        If the messages cannot be decoded at all (no usable schema).
    """
    bulk = _bulk(payloads)
    if bulk is not None:
        return bulk
    schema = payloads.schema
    decoded = decode_each(payloads)
    types = parse_definition(schema.name, schema.data.decode('utf-8'))
    root = _normal(schema.name, '')
    return _stack([flatten(message, types, root) for message in decoded])
