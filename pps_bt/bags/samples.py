"""The sample bags of the bag regression tests (``tests/bags/``), and how they are made.

``pps-bt bag samples --out tests/bags`` runs each :data:`SAMPLES` dialogue with the
oracle perception (``pps-bt run``, in a child process: the bags package does not import
the simulator) and writes a compact copy of its bag, :func:`compact`, to
``OUT/<name>/``: every OPC change that is not a pose update, every dialogue line, every
tree tick whose statuses change, and the rest (poses, joints, commands, the links of
interest on ``/tf``, any other topic) at ``rate_hz``. A full give run (28 s of sim
time) is about 7 MB as recorded and well under 1 MB compacted; its scenarios read it in
a fraction of a second.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

from pps_bt.bags.errors import BagConfigError
from pps_bt.bags.folder import remove_bag
from pps_bt.bags.reader import BagReader
from pps_bt.bags.recorder import stamp_ns
from pps_bt.bags.types import typestore

__all__ = ["Sample", "SAMPLES", "TF_FRAMES", "KEEP_ALL", "DROP", "compact", "record_sample",
           "make_samples", "folder_size", "add_samples_parser"]

TF_FRAMES = ("chest", "head", "neck_2", "r_shoulder_3", "r_elbow_1", "r_forearm", "r_wrist_1",
             "r_hand", "r_hand_dh", "r_index_2", "r_thumb_1", "l_shoulder_3", "l_elbow_1",
             "l_forearm", "l_wrist_1", "l_hand", "l_hand_dh", "l_index_2", "l_thumb_1")
"""The robot frames a compact bag keeps on ``/tf`` (arms, hands, fingertips, head, chest;
camera optical frames are kept too)."""

KEEP_ALL = ("/dialogue", "/run/task")
"""Topics a compact bag keeps whole (rare events)."""

DROP = ("/perception/markers",)
"""Topics a compact bag leaves out (drawings of what other topics hold)."""

_POSE_FIELDS = frozenset({"position", "orientation", "body_parts", "stamp", "properties",
                          "dimensions"})


@dataclass(frozen=True)
class Sample:
    """One sample bag.

    Attributes:
        name: its folder in the output (``give_octopus``).
        dialogue: the shipped dialogue it runs (``pps-bt run`` name).
        seed: world, partner and noise seed.
        time_limit_s: sim time limit [s] (None: the dialogue's own end).
    """

    name: str
    dialogue: str
    seed: int
    time_limit_s: float | None = None


SAMPLES = (
    Sample("give_octopus", "give_octopus", seed=1, time_limit_s=28.0),
    Sample("put_duck_in_basket", "put_duck_in_basket", seed=0, time_limit_s=22.0),
)
"""The samples of ``tests/bags``: a give (with the partner walking away mid-run) and a
receive."""


def _thin(stamps: Iterable[float], period_s: float) -> set[float]:
    """The stamps kept at one per ``period_s`` [s] (the first of each period)."""
    kept: set[float] = set()
    last = -float("inf")
    for t in sorted(set(stamps)):
        if t >= last + period_s - 1e-6:
            kept.add(t)
            last = t
    return kept


def compact(src: str | os.PathLike[str], dst: str | os.PathLike[str], *,
            rate_hz: float = 5.0, frames: Sequence[str] = TF_FRAMES) -> dict[str, int]:
    """Write a compact copy of the bag ``src`` to the new MCAP bag folder ``dst``.

    Kept whole: :data:`KEEP_ALL` topics (``/dialogue``, ``/run/task``), the OPC's added /
    removed / present events and every change of something other than a pose
    (``position``, ``body_parts``, ...), and each tree tick whose statuses differ from the
    tick kept before it (and one tick per second at least, and the last). At ``rate_hz``
    [Hz]: pose changes (per entity), ``/tf`` (only ``frames`` and camera optical frames),
    and every other topic (all the messages of a kept stamp). Images are dropped. The
    MCAP chunks are zstd-compressed (standard MCAP: ROS 2 tools and Foxglove read it) and
    the bag's ``custom_data`` is kept, with ``pps_bt.compacted_hz`` added.

    Returns:
        Messages written per topic.

    Raises:
        BagConfigError: a rate that is not > 0, ``dst`` exists, or a message type that
            pps-bt does not know.
    """
    if not rate_hz > 0:
        raise BagConfigError(f"rate_hz = {rate_hz!r} must be > 0 [Hz]")
    period = 1.0 / rate_hz
    bag = BagReader(src)
    store = typestore()
    unknown = sorted(t for t in bag.topics.values() if t not in store.types)
    if unknown:
        raise BagConfigError(f"{src} holds types pps-bt does not know ({', '.join(unknown)}): "
                             "compact copies only standard and pps-bt types")
    target = Path(dst)
    if target.exists():
        raise BagConfigError(f"{target} exists already; compact into a new folder")
    keep_frames = set(frames)
    stamps: dict[str, list[float]] = {}
    for m in bag.messages():
        stamps.setdefault(m.topic, []).append(m.time_s)
    kept = {topic: _thin(ts, period) for topic, ts in stamps.items()}
    last_pose: dict[int, float] = {}
    last_tick: tuple[tuple[str, ...], float] | None = None
    tf_type = store.types["tf2_msgs/msg/TFMessage"]
    writer = Writer(target, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    for key, value in bag.custom_data.items():
        writer.set_custom_data(key, value)
    writer.set_custom_data("pps_bt.compacted_hz", f"{rate_hz:g}")
    connections: dict[str, Any] = {}
    counts: dict[str, int] = {}
    try:
        for m in bag.messages():
            msg: Any = m.message
            if m.msgtype == "sensor_msgs/msg/Image" or m.topic in DROP:
                continue
            if m.topic in KEEP_ALL:
                pass
            elif m.topic == "/opc/events":
                if msg.kind == "changed" and set(msg.changed) <= _POSE_FIELDS:
                    if m.time_s < last_pose.get(int(msg.id), -1e9) + period - 1e-6:
                        continue
                    last_pose[int(msg.id)] = m.time_s
            elif m.topic == "/tree/status":
                statuses = tuple(msg.statuses)
                if last_tick is not None and statuses == last_tick[0] \
                        and m.time_s < last_tick[1] + 1.0 - 1e-6 and m.time_s < bag.end_s:
                    continue
                last_tick = (statuses, m.time_s)
            elif m.time_s not in kept[m.topic]:
                continue
            elif m.topic == "/tf":
                transforms = [tr for tr in msg.transforms if tr.child_frame_id in keep_frames
                              or str(tr.child_frame_id).endswith("_optical")]
                if not transforms:
                    continue
                msg = tf_type(transforms=transforms)
            conn = connections.get(m.topic)
            if conn is None:
                conn = connections[m.topic] = writer.add_connection(m.topic, m.msgtype,
                                                                    typestore=store)
            writer.write(conn, stamp_ns(m.time_s), store.serialize_cdr(msg, m.msgtype))
            counts[m.topic] = counts.get(m.topic, 0) + 1
    finally:
        writer.close()
    return counts


def record_sample(sample: Sample, out: str | os.PathLike[str], *, rate_hz: float = 5.0,
                  work: str | os.PathLike[str] | None = None) -> Path:
    """Run ``sample``'s dialogue (``pps-bt run --oracle --no-video`` in a child process)
    and write its compact bag to ``out/<name>`` (replacing an earlier one).

    Raises:
        BagConfigError: the run failed (its output is in the message).
    """
    target = Path(out) / sample.name
    with tempfile.TemporaryDirectory(prefix="pps-bt-sample-", dir=work) as tmp:
        argv = ["run", sample.dialogue, "--seed", str(sample.seed), "--oracle", "--no-video",
                "--out", tmp]
        if sample.time_limit_s is not None:
            argv += ["--time-limit", f"{sample.time_limit_s:g}"]
        code = "import sys; from pps_bt.cli import main; sys.exit(main(sys.argv[1:]))"
        env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
        proc = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True,
                              text=True, env=env, check=False)
        if proc.returncode != 0:
            raise BagConfigError(f"pps-bt {' '.join(argv)} failed ({proc.returncode}):\n"
                                 f"{proc.stdout}{proc.stderr}")
        src = Path(tmp) / sample.dialogue / "bag"
        remove_bag(target)
        target.parent.mkdir(parents=True, exist_ok=True)
        compact(src, target, rate_hz=rate_hz)
    return target


def make_samples(out: str | os.PathLike[str], names: Sequence[str] | None = None, *,
                 rate_hz: float = 5.0) -> list[Path]:
    """Record every sample of :data:`SAMPLES` (or those named) into ``out``.

    Raises:
        BagConfigError: an unknown sample name, or a run that failed.
    """
    known = {s.name: s for s in SAMPLES}
    unknown = sorted(set(names or ()) - set(known))
    if unknown:
        raise BagConfigError(f"no sample {', '.join(unknown)}; the samples are "
                             f"{', '.join(known)}")
    chosen = [known[n] for n in names] if names else list(SAMPLES)
    return [record_sample(s, out, rate_hz=rate_hz) for s in chosen]


def folder_size(path: Path) -> int:
    """Bytes of the files of a bag folder."""
    return sum(f.stat().st_size for f in path.iterdir() if f.is_file()) if path.is_dir() \
        else path.stat().st_size


def _samples_command(args: Any) -> int:
    paths = make_samples(args.out, args.name or None, rate_hz=args.rate)
    for path in paths:
        print(f"wrote {path} ({folder_size(path) / 1e3:.0f} kB)")
    return 0


def add_samples_parser(actions: Any) -> None:
    """Add ``pps-bt bag samples`` to the ``bag`` actions (:mod:`pps_bt.bags.cli`)."""
    p = actions.add_parser("samples", help="record the sample bags of the bag regression "
                           "tests (tests/bags)")
    p.add_argument("--out", required=True, help="the folder (tests/bags)")
    p.add_argument("--name", action="append", choices=[s.name for s in SAMPLES],
                   help="only this sample (repeatable; default: all)")
    p.add_argument("--rate", type=float, default=5.0,
                   help="rate of the poses, joints and commands kept [Hz]")
    p.set_defaults(func=_samples_command)
