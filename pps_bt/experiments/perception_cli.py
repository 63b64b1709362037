"""``pps-bt perception view --seed N --out DIR``: what perception saw and what it wrote.

Runs a seeded scene (the partner offering by default) with the perception node on the
robot's eyes, then writes to DIR:

* ``eyes.png``: the left and right eye images, the keypoints drawn (green: lifted,
  red: below the confidence threshold), the bones, and a box around every object the OPC
  holds with a position (what part C's object stage writes);
* ``depth.png``: the left eye's depth map (near is bright; invalid pixels black);
* ``opc_3d.png``: the body parts in the OPC beside the ground truth, in the root frame;
* ``report.json``: every frame's failure reason counted (frames and keypoints), the
  error of each part in the last frame, and the scene.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register", "view"]

_BONES = (
    ("head", "shoulder_center"), ("shoulder_center", "left_shoulder"),
    ("shoulder_center", "right_shoulder"), ("left_shoulder", "left_elbow"),
    ("right_shoulder", "right_elbow"), ("left_elbow", "left_wrist"),
    ("right_elbow", "right_wrist"), ("left_hip", "left_knee"), ("right_hip", "right_knee"),
    ("left_knee", "left_ankle"), ("right_knee", "right_ankle"),
)


def _draw_keypoints(image: Any, keypoints: Any, threshold: float) -> Any:
    import cv2
    import numpy as np

    img = np.ascontiguousarray(image[..., ::-1])  # RGB -> BGR for OpenCV
    for kp in keypoints:
        uv = {n: (int(round(p[0])), int(round(p[1]))) for n, p in zip(kp.names, kp.uv,
                                                                       strict=True)}
        conf = dict(zip(kp.names, kp.confidence, strict=True))
        for a, b in _BONES:
            if a in uv and b in uv:
                cv2.line(img, uv[a], uv[b], (255, 200, 0), 1, cv2.LINE_AA)
        for name, p in uv.items():
            colour = (0, 220, 0) if conf[name] >= threshold else (0, 0, 255)
            cv2.circle(img, p, 3, colour, -1, cv2.LINE_AA)
        if "head" in uv:
            cv2.putText(img, kp.person, (uv["head"][0] + 5, uv["head"][1] + 12),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _draw_objects(img: Any, frame: Any, opc: Any) -> None:
    """A box around every OPC object with a position, from its projected extent."""
    import cv2
    import numpy as np

    for obj in opc.objects():
        if obj.position is None:
            continue
        c = np.asarray(obj.position, dtype=float)
        half = 0.5 * np.asarray(obj.dimensions if obj.dimensions is not None
                                else (0.1, 0.1, 0.1), dtype=float)
        corners = c + half * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                                       for sz in (-1, 1)])
        uv = frame.project(corners)
        if not np.isfinite(uv).all():
            continue
        (u0, v0), (u1, v1) = uv.min(axis=0).astype(int), uv.max(axis=0).astype(int)
        cv2.rectangle(img, (int(u0), int(v0)), (int(u1), int(v1)), (0, 165, 255), 1)
        label = obj.label or obj.name
        cv2.putText(img, str(label), (int(u0), max(int(v0) - 2, 8)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.35, (0, 165, 255), 1, cv2.LINE_AA)


def _depth_image(depth: Any) -> Any:
    import cv2
    import numpy as np

    d = np.where(depth.valid, depth.depth_m, np.nan)
    lo, hi = ((float(np.nanpercentile(d, 2)), float(np.nanpercentile(d, 98)))
              if np.isfinite(d).any() else (0.0, 1.0))
    scaled = np.clip((hi - np.nan_to_num(d, nan=hi)) / max(hi - lo, 1e-6), 0, 1)
    img = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    img[~depth.valid] = 0
    return img


def _plot_3d(path: Path, reported: dict[str, Any], truth: dict[str, Any], eye: Any) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    for name, p in truth.items():
        ax.scatter(*p, c="grey", marker="x", s=30)
        if name in reported:
            q = reported[name]
            ax.plot(*zip(p, q, strict=True), c="red", lw=1)
    for name, q in reported.items():
        ax.scatter(*q, c="green", s=20)
        ax.text(*q, name.replace("_", " "), fontsize=6)
    ax.scatter(*eye, c="blue", marker="^", s=40)
    ax.set_xlabel("x [m] (backwards)")
    ax.set_ylabel("y [m] (robot's right)")
    ax.set_zlabel("z [m]")
    ax.set_title("OPC body parts (green) vs ground truth (grey x); eye (blue)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def view(seed: int, out: str | Path, scene: str = "offering") -> dict[str, Any]:
    """Run ``scene`` with the perception node and write the pictures and the report."""
    import cv2
    import numpy as np

    from pps_bt.experiments.bench_perception import (
        agent_parts,
        gaze_point,
        keypoint_truth,
        part_truth,
        script_scene,
        world_clock,
    )
    from pps_bt.knowledge import OPC
    from pps_bt.perception import (
        KeypointSkeletons,
        NodeConfig,
        PerceptionNode,
        ProjectedKeypoints,
        RendererDepth,
    )
    from pps_bt.sim import World, WorldConfig

    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    world = World(WorldConfig(seed=seed, partner_seated=scene != "standing",
                              partner_start=(-1.3, 0.0, 0.0) if scene == "standing"
                              else (-0.95, 0.0, 0.0)))
    duration = script_scene(world, scene, np.random.default_rng(seed))
    opc = OPC(clock=world_clock(world))
    people = KeypointSkeletons(ProjectedKeypoints(
        truth=lambda t: {"partner": keypoint_truth(world.human.parts(t))}, seed=seed))
    node = PerceptionNode(world, opc, people, RendererDepth(), NodeConfig())
    world.set_gaze(gaze_point(world))
    per_frame: list[dict[str, Any]] = []
    while world.time < duration:
        world.step()
        before = (dict(node.frame_failures), dict(node.part_failures))
        if "vision" in node.tick():
            per_frame.append({
                "time_s": round(world.time, 3),
                "frame": {k: v - before[0].get(k, 0) for k, v in node.frame_failures.items()
                          if v != before[0].get(k, 0)},
                "keypoints": {k: v - before[1].get(k, 0) for k, v in node.part_failures.items()
                              if v != before[1].get(k, 0)},
                "people": len(node.last.skeletons) if node.last is not None else 0,
            })
    last = node.last
    truth = part_truth(world.human.parts(last.time if last is not None else world.time))
    reported = agent_parts(opc, "partner")
    left = (last.left if last is not None and last.left is not None
            else world.camera("left_eye", depth=True))
    right = world.camera("right_eye")
    threshold = people.lifter.config.confidence_threshold
    img_l = _draw_keypoints(left.image, people.last_keypoints, threshold)
    _draw_objects(img_l, left, opc)
    img_r = np.ascontiguousarray(right.image[..., ::-1])
    files = [out_dir / "eyes.png", out_dir / "depth.png", out_dir / "opc_3d.png",
             out_dir / "report.json"]
    cv2.imwrite(str(files[0]), np.concatenate([img_l, img_r], axis=1))
    depth = last.depth if last is not None and last.depth is not None else RendererDepth(
    ).process(left)
    cv2.imwrite(str(files[1]), _depth_image(depth))
    _plot_3d(files[2], reported, truth, left.T_root_camera[:3, 3])
    report = {
        "scene": scene, "seed": seed, "frames": node.frames,
        "frame_failures": dict(node.frame_failures),
        "keypoint_failures": dict(node.part_failures),
        "last_frame_error_m": {n: round(float(np.linalg.norm(reported[n] - truth[n])), 4)
                               for n in reported if n in truth},
        "per_frame": per_frame,
        "files": [str(f) for f in files],
    }
    files[3].write_text(json.dumps(report, indent=1))
    world.close()
    opc.close()
    return report


def _view(args: argparse.Namespace) -> int:
    report = view(args.seed, args.out, args.scene)
    for f in report["files"]:
        print(f)
    print(json.dumps({k: report[k] for k in ("frames", "frame_failures", "keypoint_failures",
                                             "last_frame_error_m")}))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``perception`` command and its subcommands."""
    perception = subparsers.add_parser("perception", help="what the robot perceives")
    sub = perception.add_subparsers(dest="perception_command", metavar="SUBCOMMAND")

    def _help(_: argparse.Namespace) -> int:
        perception.print_help()
        return 2

    perception.set_defaults(func=_help)
    v = sub.add_parser("view", help="eye images with detections, depth, OPC vs ground truth")
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--out", required=True, help="output directory (created if needed)")
    v.add_argument("--scene", default="offering",
                   choices=("sitting", "standing", "offering", "interfering"))
    v.set_defaults(func=_view)
