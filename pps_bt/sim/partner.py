"""The partner at run time: its motion schedule, its pose now, what it holds.

:class:`Partner` is what experiments and trees talk to (``world.human``): ``play`` adds
motions and prop events (validated at once, so a bad script fails before the run),
``parts()`` gives the ground-truth body parts now, ``holding()`` what each hand holds.
The world calls :meth:`Partner.mocap_targets` each control period and interpolates the
mocap segments over the physics substeps in between.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from pps_bt.sim.errors import MotionError
from pps_bt.sim.human import Human, HumanBody, HumanPose, check_point, solve_pose, upright_shoulder
from pps_bt.sim.motion import Motion, PropEvent, Schedule

__all__ = ["Partner", "WORKSPACE_BOUNDS"]

WORKSPACE_BOUNDS = np.array([[-3.5, 1.0], [-3.0, 3.0], [-0.732, 1.6]])
"""Where the partner's targets may lie: (x, y, z) min/max in the root frame [m]."""

_LEAN_REACH = 0.35  # extra reach [m] the partner gets by leaning the trunk
_MAX_LEAN_RAD = float(np.deg2rad(45.0))  # the furthest forward a seated trunk leans


class Partner:
    """The scripted human partner of a :class:`~pps_bt.sim.world.World`."""

    def __init__(
        self,
        entity: Human,
        floor_z: float,
        root: tuple[float, float, float],
        clock: Callable[[], float],
        prop_names: Iterable[str],
        seated: bool = False,
    ) -> None:
        self._entity = entity
        self._floor_z = floor_z
        self._clock = clock
        self._props = frozenset(prop_names)
        self.schedule = Schedule(root, 1.0 if seated else 0.0)
        self._holding: dict[str, str | None] = {"right": None, "left": None}
        self._rest_cache: tuple[object, dict[str, tuple[np.ndarray, np.ndarray]]] = (None, {})
        self._version = 0  # bumped by play() and steer(): cached answers are per version
        self._steered: dict[str, np.ndarray] = {}
        self._parts_cache: tuple[object, dict[str, tuple[np.ndarray, float]]] = (None, {})
        self._pose_cache: tuple[object, tuple[np.ndarray, np.ndarray]] = (
            None,
            (np.zeros((0, 3)), np.zeros((0, 4))),
        )

    @property
    def body(self) -> HumanBody:
        """The partner's body dimensions."""
        return self._entity.body

    @property
    def height(self) -> float:
        """The partner's height [m]."""
        return self._entity.body.height

    def play(self, *items: Motion | PropEvent | Iterable[Motion | PropEvent]) -> None:
        """Schedule motions and prop events (or lists of them, as the factories return).

        Raises:
            MotionError: a target outside the workspace or out of the partner's reach, an
                unknown prop; nothing is scheduled then.
        """
        flat: list[Motion | PropEvent] = []
        for item in items:
            if isinstance(item, Motion | PropEvent):
                flat.append(item)
            else:
                flat.extend(item)
        for item in flat:
            self._validate(item)
        self._version += 1
        for item in flat:
            if isinstance(item, Motion):
                self.schedule.add(item)
            else:
                self.schedule.add_event(item)

    def steer(self, channel: str, point: Iterable[float] | np.ndarray | None) -> None:
        """Hold a point channel (``head``, ``right_hand``, ``left_hand``) at ``point`` [m].

        For closed loops (a head that pursues the arm, :class:`~pps_bt.sim.motion.Pursuit`):
        the steered value replaces the scheduled one at every time until ``steer(channel,
        None)`` hands the channel back to the schedule. A head point is a lean target
        (the head centre goes to it when it lies at ``body.hip_to_head`` from the hip).
        """
        if channel not in ("head", "right_hand", "left_hand"):
            raise MotionError(
                f"steer channel {channel!r} must be 'head', 'right_hand' or 'left_hand'"
            )
        self._version += 1
        if point is None:
            self._steered.pop(channel, None)
        else:
            self._steered[channel] = check_point(np.asarray(point, dtype=float), channel)

    def _validate(self, item: Motion | PropEvent) -> None:
        if isinstance(item, PropEvent):
            if item.prop not in self._props:
                raise MotionError(
                    f"prop event names unknown prop {item.prop!r}; "
                    f"the world has {sorted(self._props)}"
                )
            return
        if item.target is None:
            return
        target = np.asarray(item.target)
        lo, hi = WORKSPACE_BOUNDS[:, 0], WORKSPACE_BOUNDS[:, 1]
        check = target if item.channel != "root" else np.array([target[0], target[1], 0.0])
        if ((check < lo) | (check > hi)).any():
            raise MotionError(
                f"{item.channel} target {target.tolist()} is outside the workspace "
                f"x {WORKSPACE_BOUNDS[0].tolist()}, y {WORKSPACE_BOUNDS[1].tolist()}, "
                f"z {WORKSPACE_BOUNDS[2].tolist()} m (root frame)"
            )
        if item.channel in ("right_hand", "left_hand"):
            later = item.start + 1e3  # where (and how) the partner ends up
            root, _ = self.schedule.root(later)
            side = item.channel.split("_")[0]
            shoulder = upright_shoulder(
                self._entity.body, root, side, self._floor_z, self.schedule.seat(later)
            )
            dist = float(np.linalg.norm(target - shoulder))
            reach = self._entity.body.arm_reach + _LEAN_REACH
            if dist > reach:
                raise MotionError(
                    f"{item.channel} target {np.round(target, 3).tolist()} is {dist:.2f} m from "
                    f"the partner's shoulder, beyond its reach of {reach:.2f} m: walk closer "
                    f"first or pick a nearer target"
                )

    def pose_at(self, t: float, unsteer: Iterable[str] = ()) -> HumanPose:
        """The partner's posture at time t [s] (pure: does not depend on the past).

        Args:
            t: time [s].
            unsteer: steered channels to leave out: the posture as if they were handed
                back with ``steer(channel, None)`` (the schedule drives them).
        """
        root, walked = self.schedule.root(t)
        pose = HumanPose(root=root, walk_phase=walked / 0.35 * np.pi, seat=self.schedule.seat(t))

        def rest_of(part: str) -> np.ndarray:
            key = (float(root[0]), float(root[1]), float(root[2]), pose.walk_phase, pose.seat)
            if self._rest_cache[0] != key:
                self._rest_cache = (
                    key,
                    solve_pose(
                        self._entity.body,
                        HumanPose(root=root, walk_phase=pose.walk_phase, seat=pose.seat),
                        self._floor_z,
                    ),
                )
            return self._rest_cache[1][part][0]

        pose.right_hand = self.schedule.point("right_hand", t, lambda: rest_of("right_hand"))
        pose.left_hand = self.schedule.point("left_hand", t, lambda: rest_of("left_hand"))
        pose.head = self.schedule.point("head", t, lambda: rest_of("head"))
        for channel, point in self._steered.items():
            if channel not in unsteer:
                setattr(pose, channel, point.copy())
        if pose.head is None and (pose.right_hand is not None or pose.left_hand is not None):
            pose.head = self._auto_lean(pose)
        return pose

    def _auto_lean(self, pose: HumanPose) -> np.ndarray | None:
        """Lean forward when a hand target is beyond the upright reach (people do).

        The trunk tilts about the hips by the smallest angle (up to
        :data:`_MAX_LEAN_RAD`, solved in closed form) that brings the shoulder within 97 %
        of the arm's reach of the target: the shoulder moves ``hip_to_shoulder * sin(phi)``
        forward, and the head, which :func:`~pps_bt.sim.human.solve_pose` keeps on the
        trunk's axis, ``hip_to_head * sin(phi)``. The returned point is the head on that axis.
        """
        body = self._entity.body
        root, seat = pose.root, pose.seat
        fwd = np.array([np.cos(root[2]), np.sin(root[2]), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        reach = 0.97 * body.arm_reach
        targets = []
        for side in ("right", "left"):
            target = getattr(pose, f"{side}_hand")
            if target is None:
                continue
            shoulder = upright_shoulder(body, root, side, self._floor_z, seat)
            if float(np.linalg.norm(np.asarray(target) - shoulder)) > reach:
                targets.append((np.asarray(target, dtype=float), shoulder))
        if not targets:
            return None

        # |t - s(phi)| = reach with s(phi) = s0 + L (sin(phi) fwd + (cos(phi) - 1) up):
        # A sin(phi) + B cos(phi) = C, with r = t - s0 + L up, A = r.fwd, B = r.up
        L = body.hip_to_shoulder
        phi = 0.0
        for t, s0 in targets:
            r = t - s0 + L * up
            A, B = float(r @ fwd), float(r @ up)
            C = (float(r @ r) + L * L - reach * reach) / (2.0 * L)
            norm = float(np.hypot(A, B))
            if norm <= C:  # out of reach even at the best angle: lean fully
                phi = _MAX_LEAN_RAD
                break
            phi = max(phi, float(np.arctan2(A, B) - np.arccos(max(C / norm, -1.0))))
        phi = min(max(phi, 0.0), _MAX_LEAN_RAD)
        hip_z = self._floor_z + (1 - seat) * body.hip_z + seat * body.seat_hip_z
        hip = np.array([root[0], root[1], hip_z])
        return np.asarray(hip + body.hip_to_head * (np.sin(phi) * fwd + np.cos(phi) * up),
                          dtype=float)

    def mocap_targets(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Mocap positions (n, 3) and quaternions (n, 4) of the segments at time t.

        The partner is still most of the time: a pose equal to the last one reuses its
        segments instead of solving the body again.
        """
        pose = self.pose_at(t)
        key = tuple(
            None if v is None else tuple(np.asarray(v).tolist())
            for v in (pose.root, pose.right_hand, pose.left_hand, pose.head)
        ) + (pose.walk_phase, pose.seat)
        if self._pose_cache[0] != key:
            self._pose_cache = (key, self._entity.segment_targets(pose, self._floor_z))
        pos, quat = self._pose_cache[1]
        return pos.copy(), quat.copy()

    def parts(self, t: float | None = None) -> dict[str, tuple[np.ndarray, float]]:
        """Ground-truth body parts ``name -> (centre [m], radius [m])`` at time t (default now)."""
        when = self._clock() if t is None else t
        # Pure in (time, schedule): controllers and loggers ask several times per period.
        key = (when, self._version)
        if self._parts_cache[0] != key:
            parts = Human.part_points(self._entity.body, self.pose_at(when), self._floor_z)
            self._parts_cache = (key, parts)
        return {name: (p.copy(), r) for name, (p, r) in self._parts_cache[1].items()}

    def unsteered_parts(
        self, t: float | None = None, channels: Iterable[str] | None = None
    ) -> dict[str, tuple[np.ndarray, float]]:
        """Body parts ``name -> (centre [m], radius [m])`` with steered channels handed back.

        Where the parts would be at time t (default now) were ``channels`` (default: every
        steered one) handed back with ``steer(channel, None)``: the rest a closed loop
        returns a hand or the head to. A head handed back still leans for a far hand.
        """
        when = self._clock() if t is None else t
        drop = tuple(self._steered) if channels is None else tuple(channels)
        pose = self.pose_at(when, unsteer=drop)
        parts = Human.part_points(self._entity.body, pose, self._floor_z)
        return {name: (p.copy(), r) for name, (p, r) in parts.items()}

    def steered(self) -> dict[str, np.ndarray]:
        """The channels held by :meth:`steer` now: ``channel -> point`` [m]."""
        return {c: p.copy() for c, p in self._steered.items()}

    def holding(self) -> dict[str, str | None]:
        """Which prop each hand holds (``None``: empty)."""
        return dict(self._holding)

    def _set_holding(self, side: str, prop: str | None) -> None:
        self._holding[side] = prop

    @staticmethod
    def check_target(p: Iterable[float], what: str = "target") -> np.ndarray:
        """Validate a point given by a user [m]; raises :class:`MotionError` on NaN/shape."""
        return check_point(list(p), what)
