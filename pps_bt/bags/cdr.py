"""A small little-endian CDR writer for the recorder's per-period messages.

rosbags serialises a message from its message objects, field by field, through generated
code; for the messages written every control period (joint states, each arm's command,
PPS points, skin, the clock, the OPC's change events) building those objects costs more
than the bytes.
:class:`CdrWriter` writes the same bytes directly: a 4-byte encapsulation header, then
each field aligned to its size counted from after the header, strings as a ``uint32``
length (with the NUL) and the bytes, sequences as a ``uint32`` count and the elements.
The tests check every message written this way byte for byte against rosbags.

The same names come back every period (joint names, frames, sides, statuses): a short
string's bytes (length, text, NUL) and a whole ``string[]`` block are kept once encoded.
A block starts 4-aligned (its ``uint32`` count), so the padding inside it does not depend
on where it lands: its bytes are the same in every message.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["CdrWriter"]

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_F64 = struct.Struct("<d")
_U64 = struct.Struct("<Q")
_POINT = struct.Struct("<ddd")

_SHORT = 64
"""Strings up to this many characters are kept encoded (names; not JSON payloads)."""
_KEPT = 4096
"""At most this many strings, and string blocks, are kept."""
_strings: dict[str, bytes] = {}
_blocks: dict[tuple[str, ...], bytes] = {}


def _encoded(text: str) -> bytes:
    """A CDR string without its alignment: ``uint32`` length with the NUL, text, NUL."""
    out = _strings.get(text)
    if out is None:
        data = text.encode("utf-8")
        out = _U32.pack(len(data) + 1) + data + b"\x00"
        if len(text) <= _SHORT and len(_strings) < _KEPT:
            _strings[text] = out
    return out


def _block(texts: tuple[str, ...]) -> bytes:
    """A ``string[]`` laid out from a 4-aligned offset: count, then each string 4-aligned."""
    out = _blocks.get(texts)
    if out is None:
        buf = bytearray(_U32.pack(len(texts)))
        for t in texts:
            buf += b"\x00" * (-len(buf) % 4)
            buf += _encoded(t)
        out = bytes(buf)
        if len(_blocks) < _KEPT and all(len(t) <= _SHORT for t in texts):
            _blocks[texts] = out
    return out


class CdrWriter:
    """Builds one message's CDR bytes; call the field methods in the type's field order."""

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")

    def _align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += b"\x00" * pad

    def u32(self, value: int) -> CdrWriter:
        self._align(4)
        self.buf += _U32.pack(value)
        return self

    def u64(self, value: int) -> CdrWriter:
        self._align(8)
        self.buf += _U64.pack(value)
        return self

    def f64(self, value: float) -> CdrWriter:
        self._align(8)
        self.buf += _F64.pack(value)
        return self

    def boolean(self, value: bool) -> CdrWriter:
        self.buf.append(1 if value else 0)
        return self

    def string(self, text: str) -> CdrWriter:
        self._align(4)
        self.buf += _encoded(text)
        return self

    def strings(self, texts: Sequence[str]) -> CdrWriter:
        self._align(4)
        self.buf += _block(texts if isinstance(texts, tuple) else tuple(texts))
        return self

    def header(self, time_ns: int, frame_id: str = "") -> CdrWriter:
        """``std_msgs/Header``: stamp (sec, nanosec) and frame id."""
        self._align(4)
        self.buf += _STAMP.pack(time_ns // 10**9, time_ns % 10**9)
        return self.string(frame_id)

    def _array(self, values: npt.ArrayLike, dtype: str, size: int) -> CdrWriter:
        a = np.asarray(values, dtype=dtype).reshape(-1)
        self.u32(len(a))
        if len(a):
            self._align(size)
            self.buf += a.tobytes()
        return self

    def f64s(self, values: npt.ArrayLike) -> CdrWriter:
        """``float64[]``."""
        return self._array(values, "<f8", 8)

    def f32s(self, values: npt.ArrayLike) -> CdrWriter:
        """``float32[]``."""
        return self._array(values, "<f4", 4)

    def point(self, x: float, y: float, z: float) -> CdrWriter:
        """``geometry_msgs/Point`` or ``Vector3``."""
        self._align(8)
        self.buf += _POINT.pack(x, y, z)
        return self

    def bytes(self) -> bytes:
        """The message so far."""
        return bytes(self.buf)
