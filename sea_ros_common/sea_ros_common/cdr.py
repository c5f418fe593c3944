"""Loop messages of a fixed layout kept serialized, written and read in place.

The loop's messages keep their layout from step to step (the same names, arrays of the same
lengths). rclpy's ``publish(msg)`` converts and serializes a message per call (12-30 us in
the nodes here) and a take builds a new Python message (16-18 us). A :class:`FixedLayout`
holds one message's CDR bytes with numpy views on its stamp and arrays; ``publish(bytes)``
sends them as they are. :class:`KnownLayouts` reads the arrays of received bytes in place
when their layout is one it has seen deserialized. Offsets are found in
``rclpy.serialization``'s own output (markers and patterns, then checked by deserializing),
not computed from CDR's rules; the serializer leaves CDR's alignment padding uninitialized,
so a received layout is learnt with its sender's padding, never assumed.
"""

from __future__ import annotations

import array
import struct

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

__all__ = ['FixedLayout', 'KnownLayouts']

#: Eight bytes, all nonzero and unlike a length or a short string: a float64 marker (its
#: first byte + i for the i-th array, so that each is found once).
_MARKER = b'\x81\x92\xa3\xb4\xc5\xd6\xe7\xc7'


#: builtin_interfaces/Time: int32 sec, uint32 nanosec; and a stamp marker.
_TIME = struct.Struct('<iI')
_STAMP_MARKER = (0x5A3C1E2F, 0x3B2D4F6A)


def _marker(i: int) -> bytes:
    return bytes((_MARKER[0] + i,)) + _MARKER[1:]


def _resolve(msg, path: str):
    """The sub-message at dotted ``path`` of ``msg``."""
    for part in path.split('.'):
        msg = getattr(msg, part)
    return msg


def _find(data: bytes, marker: bytes, what: str) -> int:
    offset = data.find(marker)
    if offset < 0 or data.find(marker, offset + 1) >= 0:
        raise ValueError(f'{what}: its serialized bytes were not found once in the message '
                         f'({len(data)} bytes)')
    return offset


def _find_bools(probe, field: str, n: int) -> int:
    """Offset of bool[] ``field``'s ``n`` bytes: where four probes (all true, all false,
    two random patterns) each serialized their pattern, and only there."""
    patterns = [[True] * n, [False] * n]
    rng = np.random.default_rng(n)
    patterns += [(rng.random(n) < 0.5).tolist() for _ in range(2)]
    for _ in range(3):      # a coincidence in the uninitialized padding: probe again
        candidates = None
        for pattern in patterns:
            setattr(probe, field, pattern)
            data = np.frombuffer(serialize_message(probe), np.uint8)
            want = np.array(pattern, np.uint8)
            windows = np.lib.stride_tricks.sliding_window_view(data, n)
            here = set(np.flatnonzero((windows == want).all(axis=1)).tolist())
            candidates = here if candidates is None else candidates & here
        if len(candidates) == 1:
            return candidates.pop()
    raise ValueError(f'{field}: its serialized bytes were not found once in the message')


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
        If a field's bytes cannot be told apart in the serialized message (a check writes
        values through every view and deserializes them).
    """

    def __init__(self, template, doubles=(), stamp: str | None = 'header.stamp',
                 bools=()):
        self.msg_type = type(template)
        doubles, bools = tuple(doubles), tuple(bools)
        self.fields = doubles
        self.names = tuple(getattr(template, 'name', ()))
        probe = deserialize_message(serialize_message(template), self.msg_type)
        sizes = [len(getattr(probe, field)) for field in doubles]
        if len(doubles) > 64:
            raise ValueError(f'{len(doubles)} arrays: at most 64')
        for i, (field, n) in enumerate(zip(doubles, sizes)):
            setattr(probe, field, array.array('d', _marker(i) * n))
        if stamp is not None:
            time = _resolve(probe, stamp)
            time.sec, time.nanosec = _STAMP_MARKER
        data = serialize_message(probe)
        self._stamp_offset = None
        if stamp is not None:
            self._stamp_offset = _find(data, _TIME.pack(*_STAMP_MARKER), stamp)
        offsets = [_find(data, _marker(i) * n, field) if n else 0
                   for i, (field, n) in enumerate(zip(doubles, sizes))]
        bool_sizes = [len(getattr(probe, field)) for field in bools]
        bool_offsets = [_find_bools(probe, field, n) if n else 0
                        for field, n in zip(bools, bool_sizes)]
        for field, n in zip(bools, bool_sizes):
            setattr(probe, field, [False] * n)
        self._buffer = bytearray(serialize_message(probe))
        self.size = len(self._buffer)
        #: (offset, length) of every float64 array, then of every bool array, in bytes.
        self.regions = tuple((offset, 8 * n) for offset, n in zip(offsets, sizes)) + \
            tuple((offset, n) for offset, n in zip(bool_offsets, bool_sizes))
        self.views = tuple(np.frombuffer(self._buffer, dtype='<f8', count=n, offset=offset)
                           for n, offset in zip(sizes, offsets))
        self.bool_views = tuple(
            np.frombuffer(self._buffer, dtype=np.bool_, count=n, offset=offset)
            for n, offset in zip(bool_sizes, bool_offsets))
        for view in self.views:
            view[...] = 0.0
        if stamp is not None:
            self.set_stamp(0)
        self._check(doubles, bools)

    def _check(self, doubles: tuple, bools: tuple) -> None:
        """Write values through every view and read them back through the library."""
        rng = np.random.default_rng(0)
        values = [rng.normal(size=len(view)) for view in self.views]
        flags = [rng.random(len(view)) < 0.5 for view in self.bool_views]
        for view, value in zip(self.views + self.bool_views, values + flags):
            view[...] = value
        got = self.message()
        for field, value in zip(doubles + bools, values + flags):
            if np.asarray(getattr(got, field)).tolist() != value.tolist():
                raise ValueError(f'{self.msg_type.__name__}.{field}: the bytes written are '
                                 'not where the serializer puts the field')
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
