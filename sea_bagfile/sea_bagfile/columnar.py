"""A channel's messages decoded in bulk into numpy arrays, one array per field.

The stack's own messages have a fixed CDR layout once their strings and sequences have a
fixed length (``JointState`` of one joint, the sea_msgs types, ``WrenchStamped``,
``Float64``): the offset of every field is then the same in every message, and
:func:`columns` reads all messages at once through a numpy structured dtype over their
bytes (offsets from :func:`sea_bagfile.layout.find_layout`, the schema parsed by
:func:`sea_bagfile.definitions.parse_definition`). Any other channel is decoded message by
message with mcap-ros2-support and flattened into the same columns.
"""

from __future__ import annotations

import numpy as np
from mcap_ros2.decoder import DecoderFactory

from .definitions import DefinitionError, Field, normal_type, parse_definition
from .layout import PRIMITIVE_FORMATS, LayoutError, find_layout
from .reader import Payloads

__all__ = ['ColumnarError', 'fixed_layout', 'columns', 'decode_each', 'flatten']


class ColumnarError(ValueError):
    """Messages the columnar reader cannot decode at all (no usable schema)."""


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
    try:
        types = parse_definition(schema.name, schema.data.decode('utf-8'))
        layout = find_layout(types, normal_type(schema.name, ''), first)
    except (DefinitionError, LayoutError, UnicodeDecodeError):
        return None
    names = [slot.name for slot in layout.slots]
    formats = [slot.numpy_format for slot in layout.slots]
    offsets = [slot.offset for slot in layout.slots]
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
        elif item.kind in PRIMITIVE_FORMATS:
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
    try:
        types = parse_definition(schema.name, schema.data.decode('utf-8'))
    except DefinitionError as error:
        raise ColumnarError(f'{payloads.channel.topic}: {error}') from None
    root = normal_type(schema.name, '')
    return _stack([flatten(message, types, root) for message in decoded])
