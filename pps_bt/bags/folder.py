"""Replacing a bag folder: what a new recording or a replay does to its output path."""

from __future__ import annotations

from pathlib import Path

from pps_bt.bags.errors import BagConfigError

__all__ = ["BAG_FILE_SUFFIXES", "remove_bag"]

BAG_FILE_SUFFIXES: tuple[str, ...] = (".mcap", ".db3", ".db3-journal", ".db3-wal", ".yaml")
"""What a rosbag2 folder holds: MCAP or SQLite storage (with its journals), metadata."""


def remove_bag(path: Path, fix: str = "move it away first") -> None:
    """Delete the bag folder ``path`` of an earlier run, if there is one.

    Only a folder of bag files (:data:`BAG_FILE_SUFFIXES`) is deleted; anything else there
    is refused, and nothing is touched.

    Args:
        path: the folder.
        fix: what the error tells the user to do when ``path`` is not a bag folder.

    Raises:
        BagConfigError: ``path`` is a file, or a folder holding anything but bag files.
    """
    if not path.exists():
        return
    entries = list(path.iterdir()) if path.is_dir() else []
    if not path.is_dir() or any(not e.is_file() or not e.name.endswith(BAG_FILE_SUFFIXES)
                                for e in entries):
        raise BagConfigError(f"{path} exists and is not a bag folder; {fix}")
    for entry in entries:
        entry.unlink()
    path.rmdir()
