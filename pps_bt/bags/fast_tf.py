"""``tf2_msgs/msg/TFMessage`` encoded straight to CDR bytes, for the recorder's hot path.

The robot's links form the same frame set every period, so the message's bytes are the
same but for the stamps and the seven numbers of each transform. :class:`TFEncoder`
lays the message out once for a frame set (little-endian CDR, as rosbags writes it: a
4-byte encapsulation header, then each field aligned to its size from there) and fills
those numbers in with two vectorised copies per period; building ~200 message objects
and serialising them field by field costs over ten times more. The result is checked
against rosbags' own serialiser in the tests.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

__all__ = ["TFEncoder", "quat_xyzw"]


def quat_xyzw(R: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions ``x, y, z, w`` (w >= 0) of (N, 3, 3) rotation matrices.

    Shepperd's method: the largest of the four components from the diagonal, the others
    from the off-diagonal sums and differences divided by it, so every component keeps
    full precision (a replay rebuilds the link poses from these).
    """
    m = np.asarray(R, dtype=float)
    n = len(m)
    rows = np.arange(n)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    sq = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
                   1 - m00 - m11 + m22], axis=1)  # 4 w^2, 4 x^2, 4 y^2, 4 z^2
    k = np.argmax(sq, axis=1)
    r = np.sqrt(np.maximum(sq[rows, k], 1e-300))  # 2 |largest|
    a21, a02, a10 = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    s01, s02, s12 = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    rr = r * r
    cand = np.stack([  # (w, x, y, z) * 2r for each choice of the largest
        np.stack([rr, a21, a02, a10], axis=1), np.stack([a21, rr, s01, s02], axis=1),
        np.stack([a02, s01, rr, s12], axis=1), np.stack([a10, s02, s12, rr], axis=1)], axis=1)
    wxyz = cand[rows, k] / (2 * r)[:, None]
    wxyz /= np.linalg.norm(wxyz, axis=1, keepdims=True)
    wxyz[wxyz[:, 0] < 0] *= -1
    out: np.ndarray = wxyz[:, [1, 2, 3, 0]]
    return out


class TFEncoder:
    """CDR bytes of a ``TFMessage`` over a fixed frame set (see the module docstring).

    Args:
        frame_id: the parent frame of every transform (``root_link``).
        names: the child frames, in order.
    """

    def __init__(self, frame_id: str, names: Sequence[str]) -> None:
        self.names = tuple(names)
        body = bytearray()

        def align(n: int) -> None:
            body.extend(b"\x00" * (-len(body) % n))

        def string(text: str) -> None:
            align(4)
            data = text.encode("utf-8") + b"\x00"
            body.extend(struct.pack("<I", len(data)))
            body.extend(data)

        body.extend(struct.pack("<I", len(self.names)))
        stamp_at, values_at = [], []
        for name in self.names:
            align(4)
            stamp_at.append(len(body))
            body.extend(b"\x00" * 8)  # int32 sec, uint32 nanosec
            string(frame_id)
            string(name)
            align(8)
            values_at.append(len(body))
            body.extend(b"\x00" * 56)  # translation x y z, rotation x y z w: float64
        self._template = np.frombuffer(b"\x00\x01\x00\x00" + bytes(body), dtype=np.uint8)
        head = 4
        self._stamp_idx = (np.asarray(stamp_at, dtype=np.intp)[:, None] + head
                           + np.arange(8)).ravel()
        self._value_idx = (np.asarray(values_at, dtype=np.intp)[:, None] + head
                           + np.arange(56)).ravel()
        fixed = np.ones(len(self._template), dtype=bool)
        fixed[self._stamp_idx] = False
        fixed[self._value_idx] = False
        self._fixed = fixed

    def decode(self, data: bytes | memoryview) -> tuple[int, np.ndarray] | None:
        """``(stamp [ns] of the first transform, (N, 4, 4) poses [m])`` of a message laid
        out as :meth:`encode` lays out this frame set; None for any other message (other
        frames, another layout: decode it the general way)."""
        raw = np.frombuffer(data, dtype=np.uint8)
        if not self.names or len(raw) != len(self._template) or not np.array_equal(
                raw[self._fixed], self._template[self._fixed]):
            return None
        n = len(self.names)
        values = raw[self._value_idx].view("<f8").reshape(n, 7)
        sec, nsec = raw[self._stamp_idx[:8]].view("<u4")
        x, y, z, w = values[:, 3], values[:, 4], values[:, 5], values[:, 6]
        T = np.zeros((n, 4, 4))
        T[:, 0, 0] = 1 - 2 * (y * y + z * z)
        T[:, 0, 1] = 2 * (x * y - z * w)
        T[:, 0, 2] = 2 * (x * z + y * w)
        T[:, 1, 0] = 2 * (x * y + z * w)
        T[:, 1, 1] = 1 - 2 * (x * x + z * z)
        T[:, 1, 2] = 2 * (y * z - x * w)
        T[:, 2, 0] = 2 * (x * z - y * w)
        T[:, 2, 1] = 2 * (y * z + x * w)
        T[:, 2, 2] = 1 - 2 * (x * x + y * y)
        T[:, :3, 3] = values[:, :3]
        T[:, 3, 3] = 1.0
        return int(sec) * 10**9 + int(nsec), T

    def encode(self, time_ns: int, T: np.ndarray) -> bytes:
        """The message at ``time_ns`` for the (N, 4, 4) poses of :attr:`names` [m]."""
        return self.encode_many([time_ns], np.asarray(T, dtype=float)[None])[0]

    def encode_many(self, times_ns: Sequence[int], T: np.ndarray) -> list[bytes]:
        """The messages at ``times_ns`` (M stamps [ns]) for the (M, N, 4, 4) poses of
        :attr:`names` [m]: one vectorised pass (quaternions and bytes) over all M."""
        T = np.asarray(T, dtype=float).reshape(len(times_ns), len(self.names), 4, 4)
        return self.encode_parts(times_ns, T[:, :, :3, 3], T[:, :, :3, :3])

    def encode_parts(self, times_ns: Sequence[int], p: np.ndarray, R: np.ndarray
                     ) -> list[bytes]:
        """As :meth:`encode_many`, from the (M, N, 3) positions [m] and (M, N, 3, 3) (or
        (M, N, 9), row major) rotation matrices of the frames."""
        n = len(self.names)
        m = len(times_ns)
        values = np.empty((m, n, 7))
        values[:, :, :3] = np.asarray(p, dtype=float).reshape(m, n, 3)
        values[:, :, 3:] = quat_xyzw(np.asarray(R, dtype=float).reshape(-1, 3, 3)
                                     ).reshape(m, n, 4)
        t = np.asarray(times_ns, dtype=np.int64)
        stamp = np.stack([t // 10**9, t % 10**9], axis=1).astype("<u4")
        out = np.tile(self._template, (m, 1))
        out[:, self._stamp_idx] = np.tile(stamp.view(np.uint8).reshape(m, 8), (1, n))
        out[:, self._value_idx] = values.astype("<f8").view(np.uint8).reshape(m, -1)
        return [row.tobytes() for row in out]
