"""Loop messages of a fixed layout kept serialized, written and read in place.

The loop's messages keep their layout from step to step (the same names, arrays of the same
lengths). rclpy's ``publish(msg)`` converts and serializes a message per call (12-30 us in
the nodes here) and a take builds a new Python message (16-18 us). A :class:`FixedLayout`
holds one message's CDR bytes with numpy views on its stamp and arrays; ``publish(bytes)``
sends them as they are. :class:`KnownLayouts` reads the arrays of received bytes in place
when their layout is one it has seen deserialized. The offsets are those of the bag library's
layout finder (:func:`sea_bagfile.layout.message_layout`: the installed .msg definitions and
CDR's alignment rules, over the template as ``rclpy.serialization`` serializes it), checked
once by writing values through every view and deserializing them. The serializer leaves
CDR's alignment padding uninitialized, so a received layout is learnt with its sender's
padding, never assumed.
"""

from __future__ import annotations

import struct

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from sea_bagfile.layout import LayoutError, message_layout

__all__ = ['FixedLayout', 'KnownLayouts']

#: builtin_interfaces/Time: int32 sec, uint32 nanosec.
_TIME = struct.Struct('<iI')


def _type_name(msg_type) -> str:
    """``pkg/msg/Type`` of a generated message class (module ``pkg.msg._type``)."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


def _region(layout, field: str, kind: str, fmt: str, what: str) -> tuple[int, int]:
    """``(offset, count)`` of the ``kind`` array ``field`` in ``layout`` (a ValueError naming
    it and what it is, if it is not one)."""
    try:
        slot = layout.slot(field)
    except LayoutError as error:
        raise ValueError(f'{what}: {error}') from None
    if slot.count is None or slot.format != fmt:
        raise ValueError(f'{what}.{field} is not a {kind} array (its layout: {slot.format}, '
                         f'count {slot.count})')
    return slot.offset, slot.count


class FixedLayout:
    """The serialized bytes of one message, with writable views on its stamp and arrays.

    Parameters
    ----------
    template : ROS message
        The message as every step has it (names, frame_id, scalars, each array at its
        length); the stamp and the arrays' values are overwritten.
    doubles : sequence of str
        float64[] fields written per step, each a view of ``len(template.<field>)``
        floats (a field of length 0 has an empty view).
    stamp : str or None
        Dotted path of the builtin_interfaces/Time written per step, or None.
    bools : sequence of str
        bool[] fields written per step.

    Attributes
    ----------
    views : tuple of numpy.ndarray
        Writable float64 views of the ``doubles`` fields' values, in their order; writing
        ``view[...] = value`` (a float or an array of the length) changes the next
        :meth:`payload`.
    bool_views : tuple of numpy.ndarray
        Writable bool views of the ``bools`` fields' values, in their order.
    names : tuple of str
        The template's ``name`` field (empty for a type without one).

    Raises
    ------
    ValueError
        If the type has no installed .msg definition, a field is not of the type, or the
        bytes written through a view are not where rclpy's serializer puts the field (a
        check writes values through every view and the stamp, and deserializes them).
    """

    def __init__(self, template, doubles=(), stamp: str | None = 'header.stamp',
                 bools=()):
        self.msg_type = type(template)
        doubles, bools = tuple(doubles), tuple(bools)
        self.fields = doubles
        self.names = tuple(getattr(template, 'name', ()))
        self._buffer = bytearray(serialize_message(template))
        self.size = len(self._buffer)
        what = self.msg_type.__name__
        layout = message_layout(_type_name(self.msg_type), bytes(self._buffer))
        if layout.order != '<':
            raise ValueError(f'{what}: serialized big-endian; the views are little-endian')
        self._stamp_offset = None
        if stamp is not None:
            try:
                self._stamp_offset = layout.slot(f'{stamp}.sec').offset
                if layout.slot(f'{stamp}.nanosec').offset != self._stamp_offset + 4:
                    raise LayoutError('its nanosec does not follow its sec')
            except LayoutError as error:
                raise ValueError(f'{what}.{stamp} is not a builtin_interfaces/Time: '
                                 f'{error}') from None
        arrays = [_region(layout, field, 'float64', '<f8', what) for field in doubles]
        flags = [_region(layout, field, 'bool', '<?', what) for field in bools]
        #: (offset, length) of every float64 array, then of every bool array, in bytes.
        self.regions = tuple((offset, 8 * n) for offset, n in arrays) + tuple(flags)
        self.views = tuple(np.frombuffer(self._buffer, dtype='<f8', count=n, offset=offset)
                           for offset, n in arrays)
        self.bool_views = tuple(np.frombuffer(self._buffer, dtype=np.bool_, count=n,
                                              offset=offset) for offset, n in flags)
        self._check(doubles, bools, stamp)

    def _check(self, doubles: tuple, bools: tuple, stamp: str | None) -> None:
        """Write values through every view and the stamp, read them back through the
        library, then write zeros (and a zero stamp)."""
        rng = np.random.default_rng(0)
        values = [rng.normal(size=len(view)) for view in self.views]
        flags = [rng.random(len(view)) < 0.5 for view in self.bool_views]
        for view, value in zip(self.views + self.bool_views, values + flags):
            view[...] = value
        if stamp is not None:
            self.set_stamp(1_234_567_890_123_456_789)
        got = self.message()
        for field, value in zip(doubles + bools, values + flags):
            if np.asarray(getattr(got, field)).tolist() != value.tolist():
                raise ValueError(f'{self.msg_type.__name__}.{field}: the bytes written are '
                                 'not where the serializer puts the field')
        if stamp is not None:
            time = got
            for part in stamp.split('.'):
                time = getattr(time, part)
            if (time.sec, time.nanosec) != (1_234_567_890, 123_456_789):
                raise ValueError(f'{self.msg_type.__name__}.{stamp}: the stamp written is '
                                 'not where the serializer puts it')
            self.set_stamp(0)
        for view in self.views + self.bool_views:
            view[...] = 0

    def set_stamp(self, nanoseconds: int) -> None:
        """Write the stamp [ns] as sec and nanosec (0 <= nanosec < 1e9); beyond what an
        int32 sec holds, the nearest instant it holds."""
        sec, nanosec = divmod(nanoseconds, 1_000_000_000)
        if not -2 ** 31 <= sec < 2 ** 31:
            sec, nanosec = (2 ** 31 - 1, 999_999_999) if sec > 0 else (-2 ** 31, 0)
        _TIME.pack_into(self._buffer, self._stamp_offset, sec, nanosec)

    def payload(self, nanoseconds: int | None = None) -> bytes:
        """The message as it is now, stamped ``nanoseconds`` if given (:meth:`set_stamp`),
        for ``Publisher.publish`` (a copy: the views may be written again at once)."""
        if nanoseconds is not None:
            self.set_stamp(nanoseconds)
        return bytes(self._buffer)

    def message(self):
        """The message as it is now, as a Python message."""
        return deserialize_message(bytes(self._buffer), self.msg_type)


class KnownLayouts:
    """Read float64 arrays and the stamp from serialized messages of a layout, in place.

    A message is read from its bytes (no Python message built: 16-18 us a take here) when
    everything outside its stamp and arrays equals a message that was deserialized and
    found to be of this layout (:meth:`learn`); anything else gives None, and the caller
    deserializes. The bytes compared include CDR's alignment padding, which each publisher
    fills as it happens to (rclpy with whatever its buffer held): a publisher that sends
    its padding alike every time (a FixedLayout) is learnt once; one that does not, every
    message (read the slow way, as correctly).

    Parameters
    ----------
    layout : FixedLayout
        The layout (its template's names, scalars and array lengths); its offsets, type,
        float64 fields and names (which a deserialized message must carry, in order, to be
        learnt) are used.
    remember : int
        Padding variants kept (the one read least recently forgotten first).
    """

    def __init__(self, layout: FixedLayout, remember: int = 8):
        self.msg_type, self._fields, self._names = layout.msg_type, layout.fields, layout.names
        self.size = layout.size
        self._stamp_offset = layout._stamp_offset
        self._arrays = tuple((offset, length // 8) for offset, length in
                             layout.regions[:len(layout.views)])
        variable = sorted(layout.regions + ((layout._stamp_offset, 8),))
        starts = [0] + [offset + length for offset, length in variable]
        ends = [offset for offset, _ in variable] + [layout.size]
        self._fixed = tuple(zip(starts, ends))
        self._known: dict[bytes, None] = {}
        self._remember = remember

    def _fixed_bytes(self, data: bytes) -> bytes:
        return b''.join([data[start:end] for start, end in self._fixed])

    def read(self, data: bytes) -> tuple | None:
        """``(stamp [ns], arrays)`` of serialized ``data`` (read-only float64 views, in the
        layout's order), or None if it is not a known message of this layout."""
        if len(data) != self.size:
            return None
        fixed = self._fixed_bytes(data)
        known = self._known
        if fixed not in known:
            return None
        known[fixed] = known.pop(fixed)         # the most recently read is forgotten last
        sec, nanosec = _TIME.unpack_from(data, self._stamp_offset)
        return (sec * 1_000_000_000 + nanosec,
                tuple(np.frombuffer(data, dtype='<f8', count=n, offset=offset)
                      for offset, n in self._arrays))

    def take(self, data: bytes) -> tuple:
        """``(stamp [ns], arrays)`` of serialized ``data`` read in place (:meth:`read`), or
        ``(None, message)``: ``data`` deserialized, its layout learnt if it is this one, or
        ``(None, None)`` if ``data`` is not a message of the type (the serializer refused it).
        """
        read = self.read(data)
        if read is not None:
            return read
        try:
            msg = deserialize_message(data, self.msg_type)
        except RuntimeError:                # rclpy's RMWError: not this type's CDR
            return None, None
        self.learn(data, msg)
        return None, msg

    def learn(self, data: bytes, msg) -> bool:
        """Remember ``data``'s layout, if ``msg`` (``data`` deserialized) carries the names
        and has the float64 arrays' values and the stamp where the layout puts them. Returns
        whether it was learnt."""
        if len(data) != self.size or tuple(msg.name) != self._names:
            return False
        sec, nanosec = _TIME.unpack_from(data, self._stamp_offset)
        if (sec, nanosec) != (msg.header.stamp.sec, msg.header.stamp.nanosec):
            return False
        for field, (offset, n) in zip(self._fields, self._arrays):
            value = getattr(msg, field)
            if len(value) != n or bytes(np.asarray(value, dtype='<f8').data) != \
                    data[offset:offset + 8 * n]:
                return False
        if len(self._known) >= self._remember:
            del self._known[next(iter(self._known))]
        self._known[self._fixed_bytes(data)] = None
        return True
