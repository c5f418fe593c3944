"""The leading ``builtin_interfaces/Time`` of a CDR message, read from its bytes.

``std_msgs/Header`` (every ``*Stamped`` type, ``JointState``, the sea_msgs types),
``rosgraph_msgs/Clock`` and ``rcl_interfaces/Log`` start with a stamp: ``int32 sec`` and
``uint32 nanosec`` just after the 4-byte encapsulation header, whose second byte says the
byte order (1: little-endian). The recorder takes publish times from here and the bench counts
steps with it, without decoding the messages (:func:`sea_bagfile.layout.stamp_offset` says
which types have one, and where).
"""

from __future__ import annotations

import struct

import numpy as np

__all__ = ['stamp_ns', 'stamps_ns']

_LITTLE = struct.Struct('<iI')
_BIG = struct.Struct('>iI')


def stamp_ns(data: bytes, offset: int = 4) -> int | None:
    """The Time at ``offset`` of one CDR buffer [ns]; None if the buffer is too short or the
    seconds are negative (no stamp)."""
    if len(data) < offset + 8:
        return None
    sec, nanosec = (_LITTLE if data[1] & 1 else _BIG).unpack_from(data, offset)
    return sec * 1_000_000_000 + nanosec if sec >= 0 else None


def stamps_ns(buffer: np.ndarray, starts: np.ndarray, lengths: np.ndarray,
              offset: int = 4) -> np.ndarray:
    """The Time at ``offset`` of many CDR buffers at once [ns], as :func:`stamp_ns` reads one.

    Parameters
    ----------
    buffer : ndarray of uint8, shape (n_bytes,)
        Bytes holding the messages.
    starts, lengths : ndarray of int, shape (n,)
        Where each message starts in ``buffer`` and its length [bytes].
    offset : int >= 0
        Byte offset of the stamp in each message.

    Returns
    -------
    ndarray of int64, shape (n,)
        The stamps; -1 where :func:`stamp_ns` gives None.
    """
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    result = np.full(starts.shape, -1, dtype=np.int64)
    ok = lengths >= offset + 8
    if not ok.any():
        return result
    windows = np.lib.stride_tricks.sliding_window_view(buffer, 8)
    fields = np.ascontiguousarray(windows[starts[ok] + offset])
    little = (buffer[starts[ok] + 1] & 1).astype(bool)
    sec = np.where(little, fields[:, :4].copy().view('<i4').ravel(),
                   fields[:, :4].copy().view('>i4').ravel()).astype(np.int64)
    nanosec = np.where(little, fields[:, 4:].copy().view('<u4').ravel(),
                       fields[:, 4:].copy().view('>u4').ravel()).astype(np.int64)
    result[ok] = np.where(sec >= 0, sec * 1_000_000_000 + nanosec, -1)
    return result
