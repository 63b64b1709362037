"""One topic of a bag as a table: every message flattened to one row.

Nested fields become dotted columns (``header.stamp.sec``, ``transforms.0.translation.x``),
arrays indexed ones (``position.0``); every row starts with the bag stamp ``time_s``
[s, sim time]. Columns are the union over the topic's messages, in first-seen order (a
message without a column leaves it empty). Byte arrays (image data) are summarised as
their length (``data.len``) rather than spread over thousands of columns.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from typing import Any, TextIO

import numpy as np

from pps_bt.bags.reader import BagReader

__all__ = ["flatten", "rows", "write_csv"]


def flatten(message: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """``(column, value)`` of every leaf field of a decoded message (see the module)."""
    fields = getattr(message, "__dataclass_fields__", None)
    if fields is not None:
        for name in fields:
            if name.startswith("__"):
                continue
            yield from flatten(getattr(message, name), f"{prefix}{name}.")
        return
    key = prefix[:-1]
    if isinstance(message, np.ndarray):
        if message.dtype == np.uint8 and message.size > 64:
            yield f"{key}.len", int(message.size)
            return
        for i, v in enumerate(message.reshape(-1).tolist()):
            yield f"{key}.{i}", v
        return
    if isinstance(message, list | tuple):
        for i, v in enumerate(message):
            yield from flatten(v, f"{key}.{i}.")
        return
    yield key, message


def rows(bag: BagReader, topic: str, *, start_s: float | None = None,
         end_s: float | None = None) -> tuple[list[str], list[dict[str, Any]]]:
    """The columns and rows of ``topic`` (raises :class:`UnknownTopicError` for a
    topic the bag does not hold, listing those it does)."""
    columns: dict[str, None] = {"time_s": None}
    out: list[dict[str, Any]] = []
    for m in bag.messages(topic, start_s=start_s, end_s=end_s):
        row: dict[str, Any] = {"time_s": round(m.time_s, 9)}
        for k, v in flatten(m.message):
            row[k] = v
            columns.setdefault(k, None)
        out.append(row)
    return list(columns), out


def write_csv(bag: BagReader, topic: str, stream: TextIO | None = None, **window: Any) -> str:
    """Write ``topic`` as CSV to ``stream`` (returned as text when None)."""
    columns, table = rows(bag, topic, **window)
    buffer = stream if stream is not None else io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(table)
    return buffer.getvalue() if isinstance(buffer, io.StringIO) else ""
