"""Datasets for the learned perception, rendered from the simulator (domain randomisation).

``pps-bt dataset keypoints --out DIR --n N --seed S`` renders the partner through the
robot's eyes and labels every frame with the ground truth; ``pps-bt dataset objects``
crops the props held in the partner's hand and lying on the tables. Both write a
versioned dataset (:mod:`pps_bt.perception.learned.dataset`: ``manifest.json`` and
``shard_XXX.npz``) that :func:`pps_bt.perception.learned.dataset.load_keypoints` and
``load_objects`` read back; the same seed gives the same dataset, byte for byte in the
arrays.

What is randomised, per world (a new partner is a new MuJoCo model, so a new world every
``frames_per_world`` frames): the partner's height and proportions
(:class:`~pps_bt.sim.partner_draw.PartnerDraw`), skin, clothes, tables and floor
(:func:`~pps_bt.sim.textures.scene_look`, from the world seed), seated at the table or
standing 1.0-1.9 m away, turned by up to 0.5 rad; per frame: both hands anywhere within
reach (or at rest), the head leaning, the robot's arms (occluders), the light's strength,
the gaze (hence the eye pose) around the partner, which eye, and in a third of the frames
the background beyond the partner replaced by a random coloured texture.

Labels (keypoints, :data:`~pps_bt.perception.keypoints.KEYPOINT_NAMES`): ``uv`` (N, K, 2)
[px] the true keypoint projected into the image (wrists as
:func:`~pps_bt.experiments.bench_perception.keypoint_truth` defines them) and ``vis``
(N, K) int8: 2 visible, 1 in the image but ambiguous (self-occluded, on the border),
0 hidden behind something nearer (the robot's arm) or out of the image
(:func:`~pps_bt.experiments.bench_perception.visibility`).

Objects: ``crops`` (N, S, S, 3) uint8 around each prop's pixels (segmentation), the box
jittered by up to 15 % and grown by 10-40 % (neighbours, the hand and the table show in
it: distractors), ``labels`` (N,) int index into the manifest's ``classes``, ``held``
(N,) whether the partner held it.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pps_bt.perception.keypoints import KEYPOINT_NAMES
from pps_bt.perception.learned.dataset import (
    DATASET_VERSION,
    OBJECT_CROP_PX,
    write_manifest,
    write_shard,
)

__all__ = ["generate_keypoints", "generate_objects", "keypoint_frames", "object_crops",
           "register_dataset"]

_NOMINAL_SEAT = (-0.95, 0.0, 0.0)
_ARM_RANGES = {"shoulder_pitch": (-1.3, -0.2), "shoulder_roll": (0.15, 1.0),
               "shoulder_yaw": (-0.4, 0.6), "elbow": (0.5, 1.8)}


def _world(world_seed: int, seated: bool | None = None, props: tuple[str, ...] | None = None,
           holds: str | None = None) -> tuple[Any, dict[str, Any]]:
    """A randomised world (see the module docstring) and what was drawn for it."""
    from pps_bt.sim import World, WorldConfig
    from pps_bt.sim.partner_draw import PartnerDraw
    from pps_bt.sim.props import PROPS

    rng = np.random.default_rng([world_seed, 0x5EED])
    draw = PartnerDraw.sample(world_seed)
    sit = bool(rng.random() < 0.55) if seated is None else seated
    if sit:
        start = draw.start(_NOMINAL_SEAT)
    else:
        start = (float(rng.uniform(-1.9, -1.0)), float(rng.uniform(-0.4, 0.4)),
                 float(rng.uniform(-0.5, 0.5)))
    cfg = WorldConfig(seed=world_seed, human_body=draw.body, partner_start=start,
                      partner_seated=sit, props=props if props is not None else tuple(PROPS),
                      partner_holds=holds)
    world = World(cfg)
    info = {"seed": world_seed, "seated": sit, "start": list(start), **draw.as_dict()}
    return world, info


def _pose_partner(world: Any, rng: np.random.Generator) -> None:
    """Random hands within reach (or at rest) and a leaning head (or upright)."""
    h = world.human
    parts = h.unsteered_parts()
    yaw = float(h.pose_at(world.time).root[2])
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    reach = float(h.body.arm_reach)
    for side in ("right", "left"):
        if rng.random() < 0.25:
            h.steer(f"{side}_hand", None)
            continue
        shoulder = parts[f"{side}_shoulder"][0]
        out = 1.0 if side == "left" else -1.0
        d = (fwd * rng.uniform(-0.2, 1.0) + left * out * rng.uniform(-0.4, 1.0)
             + np.array([0.0, 0.0, 1.0]) * rng.uniform(-1.0, 0.9))
        d /= np.linalg.norm(d)
        h.steer(f"{side}_hand", shoulder + d * reach * rng.uniform(0.35, 0.95))
    if rng.random() < 0.4:
        h.steer("head", None)
    else:
        head = parts["head"][0]
        h.steer("head", head + fwd * rng.uniform(0.0, 0.25) + left * rng.uniform(-0.12, 0.12)
                - np.array([0.0, 0.0, rng.uniform(0.0, 0.12)]))


def _pose_robot(world: Any, rng: np.random.Generator) -> None:
    """The robot's arms at home or, in 40 % of the frames, one or both drawn at random
    (they cross the view: occluders)."""
    from pps_bt.sim.world import HOME_POSTURE

    refs = {k: v for k, v in HOME_POSTURE.items() if not k.startswith("neck")}
    if rng.random() < 0.4:
        for s in ("r", "l"):
            if rng.random() < 0.6:
                for joint, (lo, hi) in _ARM_RANGES.items():
                    refs[f"{s}_{joint}"] = float(rng.uniform(lo, hi))
    refs["torso_pitch"] = float(rng.uniform(0.0, 0.25))
    refs["torso_yaw"] = float(rng.uniform(-0.25, 0.25))
    world.set_joint_references(refs)


def _light(world: Any, rng: np.random.Generator, base: np.ndarray) -> None:
    m = world.model
    m.light_diffuse[:] = base * rng.uniform(0.45, 1.3)
    m.light_ambient[:] = rng.uniform(0.0, 0.25)


def _background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """A random smooth coloured texture (H, W, 3) uint8 (a wall, a poster, a room)."""
    cells = int(rng.integers(2, 12))
    small = rng.uniform(0, 255, (cells, max(2, cells * w // h), 3)).astype(np.float32)
    big = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    fine = rng.normal(0, rng.uniform(2, 20), (h, w, 1)).astype(np.float32)
    out: np.ndarray = np.clip(big * rng.uniform(0.3, 1.0) + fine, 0, 255).astype(np.uint8)
    return out


def _human_geoms(world: Any) -> np.ndarray:
    m = world.model
    return np.array([i for i in range(m.ngeom) if m.geom(i).name.startswith("human_")])


def keypoint_frames(n: int, seed: int, frames_per_world: int = 60,
                    progress: bool = True) -> Iterator[dict[str, Any]]:
    """Yield ``n`` labelled frames (``image``, ``uv``, ``vis``, ``camera``, ``K``,
    ``world``) and, first for each new world, a ``{"world_info": ...}`` record."""
    from tqdm import tqdm

    from pps_bt.experiments.bench_perception import keypoint_truth, visibility

    rng = np.random.default_rng([seed, 0xCAFE])
    bar = tqdm(total=n, desc="keypoint frames", disable=not progress, mininterval=2.0)
    made, w_index = 0, 0
    while made < n:
        world_seed = int(np.random.default_rng([seed, w_index]).integers(1 << 30))
        world, info = _world(world_seed)
        yield {"world_info": info}
        human = _human_geoms(world)
        base = world.model.light_diffuse.copy()
        for _ in range(min(frames_per_world, n - made)):
            _pose_partner(world, rng)
            _pose_robot(world, rng)
            _light(world, rng, base)
            sc = world.human.unsteered_parts()["shoulder_center"][0]
            world.set_gaze(sc + rng.normal(0.0, 1.0, 3) * np.array([0.12, 0.25, 0.22])
                           - np.array([0.0, 0.0, 0.1]))
            for _ in range(12):
                world.step()
            eye = "left_eye" if rng.random() < 0.6 else "right_eye"
            frame = world.camera(eye, depth=True)
            seg = world.render(f"icub/{eye}", segmentation=True)
            human_px = (seg[..., 1] == 5) & np.isin(seg[..., 0], human)
            kps = keypoint_truth(world.human.parts())
            vis = visibility(frame, kps, human_px)
            uv = np.array([frame.project(kps[k]) for k in KEYPOINT_NAMES], dtype=np.float32)
            code = np.array([{"visible": 2, "ambiguous": 1}.get(vis[k], 0)
                             for k in KEYPOINT_NAMES], dtype=np.int8)
            uv = np.where(np.isfinite(uv), uv, -1.0).astype(np.float32)
            image = frame.image.copy()
            if rng.random() < 0.33:
                assert frame.depth is not None
                person_z = np.nanmedian(frame.depth[human_px]) if human_px.any() else 2.0
                far = (~human_px) & ~(frame.depth < person_z + 0.5)
                bg = _background(rng, *image.shape[:2])
                image[far] = bg[far]
            yield {"image": image, "uv": uv, "vis": code, "camera": eye,
                   "K": np.asarray(frame.K, np.float32), "world": w_index}
            made += 1
            bar.update(1)
        world.close()
        w_index += 1
    bar.close()


def _write(out: Path, kind: str, seed: int, records: Iterator[dict[str, Any]],
           shard_size: int, fields: tuple[str, ...], extra: dict[str, Any]) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    worlds: list[dict[str, Any]] = []
    shards: list[dict[str, Any]] = []
    buf: dict[str, list[Any]] = {f: [] for f in fields}
    t0 = time.time()

    def flush() -> None:
        if not buf[fields[0]]:
            return
        name = f"shard_{len(shards):03d}.npz"
        arrays = {f: np.stack(v) if not isinstance(v[0], str) else np.array(v)
                  for f, v in buf.items()}
        write_shard(out / name, arrays)
        shards.append({"file": name, "count": len(buf[fields[0]])})
        for v in buf.values():
            v.clear()

    for rec in records:
        if "world_info" in rec:
            worlds.append(rec["world_info"])
            continue
        for f in fields:
            buf[f].append(rec[f])
        if len(buf[fields[0]]) >= shard_size:
            flush()
    flush()
    manifest = {
        "kind": kind, "version": DATASET_VERSION, "seed": seed,
        "count": sum(s["count"] for s in shards), "shards": shards, "worlds": worlds,
        "generator": "pps_bt.experiments.keypoint_dataset",
        "command": f"pps-bt dataset {kind} --out DIR --n {sum(s['count'] for s in shards)} "
                   f"--seed {seed}",
        "wall_s": round(time.time() - t0, 1), **extra,
    }
    write_manifest(out, manifest)
    return manifest


def generate_keypoints(out: str | Path, n: int, seed: int, frames_per_world: int = 60,
                       shard_size: int = 250, progress: bool = True) -> dict[str, Any]:
    """Render and write a keypoint dataset of ``n`` frames; returns its manifest."""
    return _write(Path(out), "keypoints", seed,
                  keypoint_frames(n, seed, frames_per_world, progress), shard_size,
                  ("image", "uv", "vis", "camera", "K", "world"),
                  {"keypoint_names": list(KEYPOINT_NAMES), "image_size": [320, 240],
                   "frames_per_world": frames_per_world})


def _crop(image: np.ndarray, mask: np.ndarray, rng: np.random.Generator,
          size: int) -> np.ndarray | None:
    vs, us = np.nonzero(mask)
    if len(us) < 40:
        return None
    u0, u1, v0, v1 = us.min(), us.max() + 1, vs.min(), vs.max() + 1
    cu, cv = (u0 + u1) / 2.0, (v0 + v1) / 2.0
    side = max(u1 - u0, v1 - v0) * rng.uniform(1.1, 1.4)
    cu += rng.uniform(-0.15, 0.15) * side
    cv += rng.uniform(-0.15, 0.15) * side
    return crop_square(image, (cu - side / 2, cv - side / 2, cu + side / 2, cv + side / 2), size)


def crop_square(image: np.ndarray, box: tuple[float, float, float, float],
                size: int) -> np.ndarray:
    """Thin wrapper: :func:`pps_bt.perception.learned.recogniser.crop_box`."""
    from pps_bt.perception.learned.recogniser import crop_box

    return crop_box(image, box, size, grow=1.0)


def object_crops(n: int, seed: int, frames_per_world: int = 40, size: int = OBJECT_CROP_PX,
                 progress: bool = True) -> Iterator[dict[str, Any]]:
    """Yield ``n`` prop crops (``crop``, ``label``, ``held``) and ``world_info`` records:
    props on Table 2 seen from random gazes, and one prop at a time in the partner's
    right hand, posed at random before the robot, the others on the table (distractors)."""
    from tqdm import tqdm

    from pps_bt.sim.props import PROPS

    classes = sorted(PROPS)
    rng = np.random.default_rng([seed, 0x0B7])
    bar = tqdm(total=n, desc="object crops", disable=not progress, mininterval=2.0)
    made, w_index = 0, 0
    while made < n:
        world_seed = int(np.random.default_rng([seed, 0x0B7, w_index]).integers(1 << 30))
        holds = classes[w_index % len(classes)]
        world, info = _world(world_seed, seated=True, holds=holds)
        yield {"world_info": {**info, "holds": holds}}
        base = world.model.light_diffuse.copy()
        geoms = {p: np.array([i for i in range(world.model.ngeom)
                              if world.model.geom(i).name.startswith(f"{p}/")
                              or world.model.body(world.model.geom_bodyid[i]).name
                              .startswith(f"{p}/")]) for p in classes}
        f = 0
        while f < frames_per_world and made < n:
            _light(world, rng, base)
            _pose_robot(world, rng)
            looking_at_hand = rng.random() < 0.45
            h = world.human
            if looking_at_hand:
                sh = h.unsteered_parts()["right_shoulder"][0]
                target = sh + np.array([rng.uniform(0.25, 0.55), rng.uniform(-0.25, 0.2),
                                        rng.uniform(-0.45, -0.05)])
                h.steer("right_hand", target)
                gaze = target + rng.normal(0, 0.05, 3)
            else:
                h.steer("right_hand", None)
                gaze = np.array([rng.uniform(-0.45, -0.25), rng.uniform(-0.1, 0.3),
                                 rng.uniform(-0.05, 0.05)])
            world.set_gaze(gaze)
            for _ in range(12):
                world.step()
            eye = "left_eye" if rng.random() < 0.6 else "right_eye"
            frame = world.camera(eye)
            seg = world.render(f"icub/{eye}", segmentation=True)
            is_geom = seg[..., 1] == 5
            f += 1
            for prop in classes:
                held = prop == holds and looking_at_hand
                if looking_at_hand and not held and rng.random() < 0.7:
                    continue
                mask = is_geom & np.isin(seg[..., 0], geoms[prop])
                crop = _crop(frame.image, mask, rng, size)
                if crop is None or made >= n:
                    continue
                yield {"crop": crop, "label": classes.index(prop), "held": held}
                made += 1
                bar.update(1)
        world.close()
        w_index += 1
    bar.close()


def generate_objects(out: str | Path, n: int, seed: int, shard_size: int = 2000,
                     progress: bool = True) -> dict[str, Any]:
    """Render and write an object-crop dataset of ``n`` crops; returns its manifest."""
    from pps_bt.sim.props import PROPS

    return _write(Path(out), "objects", seed, object_crops(n, seed, progress=progress),
                  shard_size, ("crop", "label", "held"),
                  {"classes": sorted(PROPS), "crop_px": OBJECT_CROP_PX})


def register_dataset(args: argparse.Namespace) -> int:
    """The ``pps-bt dataset`` handler (called by :mod:`pps_bt.experiments.learned_cli`)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.kind == "keypoints":
        manifest = generate_keypoints(args.out, args.n, args.seed, progress=not args.quiet)
    else:
        manifest = generate_objects(args.out, args.n, args.seed, progress=not args.quiet)
    print(json.dumps({k: manifest[k] for k in ("kind", "version", "seed", "count", "wall_s")}))
    return 0
