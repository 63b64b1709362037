"""The simulated human partner: an articulated body moved kinematically by scripted motions.

The body is a chain of capsules and spheres (head, neck, torso with shoulders, upper and
lower arms, hands, hips, thighs, shanks) whose segments are MuJoCo mocap bodies: the
partner moves exactly as scripted, and because mocap bodies have infinite mass it pushes
the robot and the props for real, through contacts, without ever being pushed back.

Motions (:mod:`pps_bt.sim.motion`) drive four channels (root, right hand, left hand,
head) with minimum-jerk profiles; each channel goes from its value when the motion starts
to the motion's target. The pose is then solved in closed form: arms by two-link inverse
kinematics with the elbow down and out, the head by leaning the trunk about the hips.

Frames: the human frame has its origin on the floor between the feet, x forward, y to the
human's left, z up; its pose in the robot root frame is ``(x, y, yaw)``. Segment lengths
scale with the height (anthropometric ratios of a 1.75 m adult) and with three body
proportions (:class:`HumanBody`: trunk length, arm length, shoulder width), which
:class:`~pps_bt.sim.partner_draw.PartnerDraw` draws per run from a seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from dm_control import mjcf

from pps_bt.sim.errors import MotionError

__all__ = ["HumanBody", "HumanPose", "Human", "SEGMENTS", "PART_RADII", "PROPORTION_RANGE"]

REFERENCE_HEIGHT = 1.75
# Joint heights and lengths [m] for a 1.75 m adult (scaled by height / 1.75).
_HIP_Z = 0.93
_SEAT_HIP_Z = 0.50  # hip joints of a person sitting on a 0.45 m chair
_SHOULDER_Z = 1.43
_NECK_Z = 1.50
_HEAD_Z = 1.63
_SHOULDER_Y = 0.19
_HIP_Y = 0.09
_UPPER_ARM = 0.30
_FOREARM = 0.26
_THIGH = 0.44
_SHANK = 0.43

PART_RADII: dict[str, float] = {
    "head": 0.10,
    "neck": 0.05,
    "torso": 0.14,
    "shoulders": 0.055,
    "pelvis": 0.11,
    "upper_arm": 0.045,
    "forearm": 0.038,
    "hand": 0.035,
    "thigh": 0.07,
    "shank": 0.05,
}
"""Collision radii [m] of the segments; the hand's 3.5 cm is the PPS hand radius (§3.2.2)."""

SEGMENTS: tuple[str, ...] = (
    "pelvis",
    "torso",
    "shoulders",
    "neck",
    "head",
    "right_upper_arm",
    "right_forearm",
    "right_hand",
    "left_upper_arm",
    "left_forearm",
    "left_hand",
    "right_thigh",
    "right_shank",
    "left_thigh",
    "left_shank",
)


def _radius(segment: str) -> float:
    key = segment.split("_", 1)[1] if segment.startswith(("right_", "left_")) else segment
    return PART_RADII[key]


@dataclass
class HumanPose:
    """The channels that define the partner's posture at one instant.

    Attributes:
        root: (x, y, yaw) of the human frame in the robot root frame [m, m, rad].
        right_hand: target of the right hand centre in the root frame [m], or None (rest).
        left_hand: same for the left hand.
        head: target of the head centre in the root frame [m], or None (upright).
        walk_phase: gait phase [rad]; advances with distance walked.
        seat: 0 standing, 1 seated (thighs horizontal), in between while sitting down.
    """

    root: np.ndarray = field(default_factory=lambda: np.array([-2.0, 0.0, 0.0]))
    right_hand: np.ndarray | None = None
    left_hand: np.ndarray | None = None
    head: np.ndarray | None = None
    walk_phase: float = 0.0
    seat: float = 0.0


PROPORTION_RANGE = (0.85, 1.15)
"""Allowed range of each body proportion of :class:`HumanBody` (ratio to the reference)."""


@dataclass(frozen=True)
class HumanBody:
    """Body dimensions, scaled from a 1.75 m adult by ``height`` [m] and three proportions.

    Attributes:
        height: standing height [m] (1.4-2.1); every length scales with it.
        trunk: hip-to-head length relative to the reference (sitting height); the legs
            take up the difference, so the standing head height stays that of ``height``.
        arms: upper-arm and forearm length relative to the reference.
        shoulders: shoulder and hip width relative to the reference.
    """

    height: float = REFERENCE_HEIGHT
    trunk: float = 1.0
    arms: float = 1.0
    shoulders: float = 1.0

    def __post_init__(self) -> None:
        if not np.isfinite(self.height) or not 1.4 <= self.height <= 2.1:
            raise MotionError(f"human height {self.height} m is outside 1.4-2.1 m")
        lo, hi = PROPORTION_RANGE
        for name in ("trunk", "arms", "shoulders"):
            v = getattr(self, name)
            if not (np.isfinite(v) and lo <= v <= hi):
                raise MotionError(f"body proportion {name}={v} is outside {lo}-{hi}")

    @property
    def scale(self) -> float:
        """Length scale relative to the 1.75 m reference."""
        return self.height / REFERENCE_HEIGHT

    @property
    def hip_z(self) -> float:
        """Hip joints above the floor, standing [m]."""
        return (_HEAD_Z - (_HEAD_Z - _HIP_Z) * self.trunk) * self.scale

    @property
    def seat_hip_z(self) -> float:
        """Hip joints above the floor, seated on the 0.45 m chair [m]."""
        return _SEAT_HIP_Z * self.scale

    @property
    def hip_to_shoulder(self) -> float:
        """Hip centre to shoulder centre along the trunk [m]."""
        return (_SHOULDER_Z - _HIP_Z) * self.trunk * self.scale

    @property
    def hip_to_neck(self) -> float:
        """Hip centre to the top of the neck along the trunk [m]."""
        return (_NECK_Z - _HIP_Z) * self.trunk * self.scale

    @property
    def hip_to_head(self) -> float:
        """Hip centre to head centre along the trunk [m] (the radius the head leans on)."""
        return (_HEAD_Z - _HIP_Z) * self.trunk * self.scale

    @property
    def shoulder_y(self) -> float:
        """Half the shoulder width (centre to shoulder joint) [m]."""
        return _SHOULDER_Y * self.shoulders * self.scale

    @property
    def hip_y(self) -> float:
        """Half the hip width [m]."""
        return _HIP_Y * self.shoulders * self.scale

    @property
    def upper_arm(self) -> float:
        """Shoulder to elbow [m]."""
        return _UPPER_ARM * self.arms * self.scale

    @property
    def forearm(self) -> float:
        """Elbow to hand centre [m]."""
        return _FOREARM * self.arms * self.scale

    @property
    def thigh(self) -> float:
        """Hip to knee [m]."""
        return _THIGH * self.hip_z / (_HIP_Z * self.scale) * self.scale

    @property
    def shank(self) -> float:
        """Knee to ankle [m]."""
        return _SHANK * self.hip_z / (_HIP_Z * self.scale) * self.scale

    @property
    def arm_reach(self) -> float:
        """Shoulder-to-hand-centre reach with the arm straight [m]."""
        return self.upper_arm + self.forearm

    def head_height(self, seat: float = 0.0) -> float:
        """Height of the head centre above the floor, trunk upright [m] (seat 1: sitting)."""
        return self.hip_to_head + (1 - seat) * self.hip_z + seat * self.seat_hip_z

    def shoulder_height(self) -> float:
        """Height of the shoulders above the floor standing upright [m]."""
        return self.hip_z + self.hip_to_shoulder


def _rotz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _unit(v: np.ndarray) -> np.ndarray:
    n = math.sqrt(float(v @ v))
    return v / n if n > 1e-12 else v


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross costs ~20 us on 3-vectors; this runs every control period.
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def upright_shoulder(
    body: HumanBody, root: np.ndarray, side: str, floor_z: float, seat: float = 0.0
) -> np.ndarray:
    """Shoulder joint of one arm, trunk upright, at ``root`` (x, y, yaw), root frame [m]."""
    drop = seat * (body.hip_z - body.seat_hip_z)
    c, s = math.cos(root[2]), math.sin(root[2])
    sign = -1.0 if side == "right" else 1.0
    return np.array(
        [
            root[0] - sign * body.shoulder_y * s,
            root[1] + sign * body.shoulder_y * c,
            floor_z + body.shoulder_height() - drop,
        ]
    )


def solve_pose(
    body: HumanBody, pose: HumanPose, floor_z: float
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Segment end points ``name -> (p_start, p_end)`` in the robot root frame [m].

    Spheres (head, hands) have ``p_start == p_end`` at their centre. Targets beyond reach
    are clamped to the reachable sphere (the motion layer rejects them beforehand).
    """
    k = body.scale
    x, y, yaw = pose.root
    R = _rotz(float(yaw))
    origin = np.array([x, y, floor_z])

    def to_root(p_h: np.ndarray) -> np.ndarray:
        return np.asarray(origin + R @ p_h, dtype=float)

    fwd, left, up = R[:, 0], R[:, 1], np.array([0.0, 0.0, 1.0])
    s_seat = float(pose.seat)
    hip_c = to_root(np.array([0.0, 0.0, (1 - s_seat) * body.hip_z + s_seat * body.seat_hip_z]))
    trunk_len = body.hip_to_shoulder
    head_len = body.hip_to_head
    trunk_dir = up
    if pose.head is not None:
        d = _unit(np.asarray(pose.head) - hip_c)
        # Lean no more than 60 degrees from vertical.
        cos_max = np.cos(np.deg2rad(60.0))
        if d @ up < cos_max:
            horiz = _unit(d - (d @ up) * up)
            d = cos_max * up + np.sqrt(1 - cos_max**2) * horiz
        trunk_dir = d
    side_axis = _unit(_cross(trunk_dir, fwd)) if abs(trunk_dir @ fwd) < 0.99 else left
    # side_axis points to the human's left when upright (up x fwd = left).
    shoulder_c = hip_c + trunk_len * trunk_dir
    neck_top = hip_c + body.hip_to_neck * trunk_dir
    head_c = hip_c + head_len * trunk_dir
    seg: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    seg["pelvis"] = (hip_c - body.hip_y * left, hip_c + body.hip_y * left)
    seg["torso"] = (hip_c + 0.08 * k * trunk_dir, shoulder_c - 0.1 * k * trunk_dir)
    seg["shoulders"] = (
        shoulder_c - body.shoulder_y * side_axis,
        shoulder_c + body.shoulder_y * side_axis,
    )
    seg["neck"] = (shoulder_c, neck_top)
    seg["head"] = (head_c, head_c)
    a, b = body.upper_arm, body.forearm
    phase = pose.walk_phase
    for side, sign in (("right", -1.0), ("left", 1.0)):
        shoulder = shoulder_c + sign * body.shoulder_y * side_axis
        target = getattr(pose, f"{side}_hand")
        if target is None:
            swing = 0.25 * np.sin(phase + (np.pi if side == "left" else 0.0))
            hang = _unit(-trunk_dir + 0.12 * sign * side_axis + swing * fwd)
            elbow = shoulder + a * hang
            # Seated, the forearms rest forward on the lap instead of hanging.
            hand = elbow + b * _unit(hang + (0.25 + 1.6 * s_seat) * fwd)
        else:
            target = np.asarray(target, dtype=float)
            d_vec = target - shoulder
            dist = math.sqrt(float(d_vec @ d_vec))
            dist_c = min(max(dist, abs(a - b) + 1e-3), (a + b) * 0.9999)
            u = _unit(d_vec) if dist > 1e-9 else fwd
            hand = shoulder + dist_c * u
            cos_alpha = (a * a + dist_c * dist_c - b * b) / (2 * a * dist_c)
            alpha = float(np.arccos(np.clip(cos_alpha, -1.0, 1.0)))
            pref = -up + 0.5 * sign * side_axis
            w = _unit(pref - (pref @ u) * u)
            if float(w @ w) < 1e-18:
                w = _unit(_cross(u, fwd))
            elbow = shoulder + a * (np.cos(alpha) * u + np.sin(alpha) * w)
        seg[f"{side}_upper_arm"] = (shoulder, elbow)
        seg[f"{side}_forearm"] = (elbow, hand)
        seg[f"{side}_hand"] = (hand, hand)
        hip = hip_c + sign * body.hip_y * left
        swing = 0.35 * np.sin(phase + (0.0 if side == "left" else np.pi))
        thigh_dir = _unit((1 - s_seat) * (-up + swing * fwd) + s_seat * fwd)
        knee = hip + body.thigh * thigh_dir
        bend = max(0.0, -np.sin(phase + (0.0 if side == "left" else np.pi))) * 0.5
        ankle = knee + body.shank * _unit(-up + (1 - s_seat) * (swing - bend) * fwd)
        seg[f"{side}_thigh"] = (hip, knee)
        seg[f"{side}_shank"] = (knee, ankle)
    return seg


def _quats_z_to(v: np.ndarray) -> np.ndarray:
    """Quaternions (n, 4) (w, x, y, z) rotating +z onto each direction of v (n, 3)."""
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    q = np.column_stack([1.0 + v[:, 2], -v[:, 1], v[:, 0], np.zeros(len(v))])
    flipped = q[:, 0] < 1e-6
    q[flipped] = (0.0, 1.0, 0.0, 0.0)
    return np.asarray(q / np.linalg.norm(q, axis=1, keepdims=True), dtype=float)


class Human:
    """The partner's body as mocap segments; see the module docstring.

    MuJoCo mocap bodies must be children of the world body, so instead of being attached
    as a dm_control entity (which would nest them in an attachment frame) the segments are
    added straight into the arena's world body as ``human_<segment>``.
    """

    def __init__(self, arena: mjcf.RootElement, body: HumanBody | None = None) -> None:
        self._body = body or HumanBody()
        k = self._body.scale
        skin = (0.85, 0.65, 0.55, 1.0)
        cloth = (0.25, 0.3, 0.55, 1.0)
        lengths = {
            "upper_arm": self._body.upper_arm,
            "forearm": self._body.forearm,
            "thigh": self._body.thigh,
            "shank": self._body.shank,
            "neck": self._body.hip_to_neck - self._body.hip_to_shoulder,
            "torso": self._body.hip_to_shoulder - 0.18 * k,
            "pelvis": 2 * self._body.hip_y,
            "shoulders": 2 * self._body.shoulder_y,
        }
        self._lengths: dict[str, float] = {}
        for name in SEGMENTS:
            seg_body = arena.worldbody.add("body", name=f"human_{name}", mocap=True)
            key = name.split("_", 1)[1] if name.startswith(("right_", "left_")) else name
            radius = _radius(name)
            rgba = skin if key in ("head", "hand", "neck", "forearm") else cloth
            common = dict(
                contype=5, conaffinity=3, rgba=rgba, friction=(0.8, 0.01, 0.001), condim=3, group=0
            )
            if key in ("head", "hand"):
                if key == "hand":
                    seg_body.add(
                        "geom",
                        name=f"human_{name}",
                        type="ellipsoid",
                        size=(radius, radius, radius * 0.7),
                        **common,
                    )
                else:
                    seg_body.add(
                        "geom", name=f"human_{name}", type="sphere", size=(radius,), **common
                    )
                self._lengths[name] = 0.0
            else:
                length = lengths[key]
                seg_body.add(
                    "geom",
                    name=f"human_{name}",
                    type="capsule",
                    size=(radius,),
                    fromto=(0, 0, 0, 0, 0, length),
                    **common,
                )
                self._lengths[name] = length

    @property
    def body(self) -> HumanBody:
        """Body dimensions."""
        return self._body

    def segment_targets(self, pose: HumanPose, floor_z: float) -> tuple[np.ndarray, np.ndarray]:
        """Mocap positions (n, 3) and quaternions (n, 4) of the segments for a pose."""
        seg = solve_pose(self._body, pose, floor_z)
        # Capsules run from the body origin along +z. Head and hands stay level: the hands
        # are flattened ellipsoids, palm up, so that a held object sits on the palm.
        pos = np.array([seg[name][0] for name in SEGMENTS])
        dirs = np.empty((len(SEGMENTS), 3))
        for i, name in enumerate(SEGMENTS):
            if name in ("head", "right_hand", "left_hand"):
                dirs[i] = (0.0, 0.0, 1.0)
            else:
                p0, p1 = seg[name]
                dirs[i] = p1 - p0
        return pos, _quats_z_to(dirs)

    @staticmethod
    def part_points(
        body: HumanBody, pose: HumanPose, floor_z: float
    ) -> dict[str, tuple[np.ndarray, float]]:
        """Ground-truth body parts ``name -> (centre in root frame [m], radius [m])``.

        Names follow the skeleton keypoints of thesis §3.2.2: head, shoulder_center,
        left/right shoulder, elbow, hand, hip_center, left/right hip, knee, ankle.
        """
        seg = solve_pose(body, pose, floor_z)
        out: dict[str, tuple[np.ndarray, float]] = {
            "head": (seg["head"][0], PART_RADII["head"]),
            "shoulder_center": (
                0.5 * (seg["shoulders"][0] + seg["shoulders"][1]),
                PART_RADII["shoulders"],
            ),
            "hip_center": (0.5 * (seg["pelvis"][0] + seg["pelvis"][1]), PART_RADII["pelvis"]),
        }
        for side in ("right", "left"):
            out[f"{side}_shoulder"] = (seg[f"{side}_upper_arm"][0], PART_RADII["upper_arm"])
            out[f"{side}_elbow"] = (seg[f"{side}_upper_arm"][1], PART_RADII["upper_arm"])
            out[f"{side}_hand"] = (seg[f"{side}_hand"][0], PART_RADII["hand"])
            out[f"{side}_hip"] = (seg[f"{side}_thigh"][0], PART_RADII["thigh"])
            out[f"{side}_knee"] = (seg[f"{side}_thigh"][1], PART_RADII["thigh"])
            out[f"{side}_ankle"] = (seg[f"{side}_shank"][1], PART_RADII["shank"])
        return out


def check_point(p: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
    """A finite (3,) point or a :class:`MotionError` naming ``what``."""
    arr = np.asarray(p, dtype=float)
    if arr.shape != (3,):
        raise MotionError(
            f"{what} must be a 3-vector [m] in the robot root frame, got shape {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise MotionError(f"{what} = {arr.tolist()} is not finite; give a point in metres")
    return arr
