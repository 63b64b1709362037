"""Versioned datasets on disk for the learned perception: a manifest and npz shards.

A dataset is a folder::

    DIR/manifest.json     {"kind": "keypoints" | "objects", "version": 1, "seed": S,
                           "count": N, "shards": [{"file": ..., "count": ...}], ...}
    DIR/shard_000.npz     arrays of up to shard-size records (compressed)

Keypoint shards hold ``image`` (n, 240, 320, 3) uint8 RGB, ``uv`` (n, K, 2) float32 [px],
``vis`` (n, K) int8 (2 visible, 1 ambiguous, 0 hidden or out of the image), ``camera``,
``K`` (n, 3, 3) intrinsics, ``world`` (n,) index into the manifest's ``worlds``; object
shards ``crop`` (n, S, S, 3) uint8, ``label`` (n,) index into ``classes``, ``held`` (n,)
bool. The simulator-driven writer is ``pps_bt.experiments.keypoint_dataset``; this module
only reads and writes the files (no simulator).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pps_bt.perception.learned.errors import DatasetError

__all__ = ["DATASET_VERSION", "OBJECT_CROP_PX", "KeypointData", "ObjectData",
           "load_keypoints", "load_objects", "read_manifest", "write_manifest",
           "write_shard"]

DATASET_VERSION = 1
"""Format version of the datasets this code writes and reads."""

OBJECT_CROP_PX = 48
"""Side of the square object crops [px]."""


def write_shard(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write one shard (compressed npz)."""
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]


def write_manifest(folder: Path, manifest: dict[str, Any]) -> None:
    """Write ``folder/manifest.json`` (sorted keys, for diffs)."""
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")


def read_manifest(folder: str | Path, kind: str) -> dict[str, Any]:
    """The manifest of a dataset folder, checked for ``kind`` and :data:`DATASET_VERSION`.

    Raises:
        DatasetError: no manifest, another kind, another version.
    """
    path = Path(folder) / "manifest.json"
    try:
        manifest: dict[str, Any] = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"no dataset at {folder}: {path} is missing; write one with "
                           f"`pps-bt dataset {kind} --out {folder} --n N --seed S`") from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path} is not valid JSON ({exc}); regenerate the dataset") from None
    if manifest.get("kind") != kind:
        raise DatasetError(f"{folder} holds a {manifest.get('kind')!r} dataset, not {kind!r}")
    if manifest.get("version") != DATASET_VERSION:
        raise DatasetError(f"{folder} is dataset version {manifest.get('version')}, this code "
                           f"reads version {DATASET_VERSION}: regenerate it")
    return manifest


def _shards(folder: Path, manifest: dict[str, Any]) -> list[dict[str, np.ndarray]]:
    out = []
    for shard in manifest["shards"]:
        try:
            with np.load(folder / shard["file"], allow_pickle=False) as z:
                out.append({k: z[k] for k in z.files})
        except (OSError, ValueError) as exc:
            raise DatasetError(f"shard {shard['file']} of {folder} cannot be read ({exc}); "
                               f"regenerate the dataset") from None
    return out


@dataclass(frozen=True)
class KeypointData:
    """A keypoint dataset in memory (see the module docstring for the arrays)."""

    images: np.ndarray
    uv: np.ndarray
    vis: np.ndarray
    world: np.ndarray
    manifest: dict[str, Any]

    def __len__(self) -> int:
        return int(len(self.images))


@dataclass(frozen=True)
class ObjectData:
    """An object-crop dataset in memory: ``crops`` (n, S, S, 3) uint8, ``labels`` (n,),
    ``held`` (n,) bool, ``classes`` (label index -> name)."""

    crops: np.ndarray
    labels: np.ndarray
    held: np.ndarray
    classes: tuple[str, ...]
    manifest: dict[str, Any]

    def __len__(self) -> int:
        return int(len(self.crops))


def load_keypoints(folder: str | Path, limit: int | None = None) -> KeypointData:
    """Read a keypoint dataset (its first ``limit`` frames when given)."""
    manifest = read_manifest(folder, "keypoints")
    shards = _shards(Path(folder), manifest)
    cat = {k: np.concatenate([s[k] for s in shards])[:limit] for k in ("image", "uv", "vis",
                                                                         "world")}
    return KeypointData(cat["image"], cat["uv"], cat["vis"], cat["world"], manifest)


def load_objects(folder: str | Path) -> ObjectData:
    """Read an object-crop dataset."""
    manifest = read_manifest(folder, "objects")
    shards = _shards(Path(folder), manifest)
    cat = {k: np.concatenate([s[k] for s in shards]) for k in ("crop", "label", "held")}
    return ObjectData(cat["crop"], cat["label"].astype(np.int64), cat["held"].astype(bool),
                      tuple(manifest["classes"]), manifest)
