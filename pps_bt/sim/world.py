"""The handover world: iCub, partner, tables, basket and props, stepped in simulated time.

:class:`World` composes the entities with dm_control's ``mjcf`` and runs them with a
dm_env-style ``reset``/``step``. One ``step`` is one control period (20 ms by default) of
2 ms physics ticks; on those ticks a :class:`~pps_bt.sim.clock.MultiRateClock` samples
touch (10 ms) and says when an eye frame is due (1/30 s). The partner's mocap segments are
interpolated over the ticks of each period. Everything random (prop poses, the partner's
height, motion jitter) comes from the seed, and MuJoCo is deterministic, so the same seed
gives the same run, bit for bit.

:class:`World` implements :class:`pps_bt.robot.RobotBackend`, the observations and
commands that controllers, skills, perception and trees use: joint positions and
velocities, link and hand poses, eye images with their intrinsics and poses, skin
pressures; joint references, hand closure, gaze and ``step``. Everything else here is a
sim-only extra: ground truth for tests, evaluation and the oracle (``world.human.parts()``,
:meth:`World.prop_pose`, :meth:`World.taxel_forces`, segmentation images) and the means of
staging a scene (props, the skin probe, single fingers). All poses are in the robot root
frame, which is the world frame here [m]; joint values [rad].
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import dm_env
import mujoco
import numpy as np
from dm_control import mjcf

from pps_bt.errors import ConfigurationError
from pps_bt.robot import (
    ARM_JOINTS,
    NECK_JOINTS,
    TORSO_JOINTS,
    CameraFrame,
    Side,
    fixed_frame,
    joint_limits,
)
from pps_bt.sim.arena import (
    BASKET,
    FLOOR_Z,
    PROBE_PARK,
    TABLE_TOP_Z,
    TABLES,
    build_arena,
)
from pps_bt.sim.clock import MultiRateClock
from pps_bt.sim.errors import UnknownNameError, UnknownPropError
from pps_bt.sim.eyes import EyeRenderer
from pps_bt.sim.gaze import MJ_TO_CV, GazeSolver
from pps_bt.sim.hand import FINGERS
from pps_bt.sim.human import PART_RADII, SEGMENTS, Human, HumanBody
from pps_bt.sim.icub import ICub
from pps_bt.sim.partner import Partner
from pps_bt.sim.props import PROPS, build_prop, prop_spec
from pps_bt.sim.textures import Look, dress, scene_look

__all__ = ["WorldConfig", "World", "HOME_POSTURE", "TOUCH_FULL_SCALE_N"]

HOME_POSTURE: dict[str, float] = {
    "torso_pitch": 0.1,
    "torso_roll": 0.0,
    "torso_yaw": 0.0,
    "neck_pitch": -0.35,
    "neck_roll": 0.0,
    "neck_yaw": 0.0,
    **{f"{s}_shoulder_pitch": -0.6 for s in "rl"},
    **{f"{s}_shoulder_roll": 0.3 for s in "rl"},
    **{f"{s}_shoulder_yaw": 0.0 for s in "rl"},
    **{f"{s}_elbow": 1.75 for s in "rl"},
    **{f"{s}_wrist_prosup": 0.0 for s in "rl"},
    **{f"{s}_wrist_pitch": 0.0 for s in "rl"},
    **{f"{s}_wrist_yaw": 0.0 for s in "rl"},
}
"""Rest posture [rad]: arms bent in front of the robot, head looking down at Table 2."""

TOUCH_FULL_SCALE_N = 5.0
"""Normal force [N] at which a taxel's pressure reads 1 (the skin's saturation)."""

_PROP_REGION = {"x": (-0.42, -0.29), "y": (-0.05, 0.24)}  # on Table 2, clear of the basket
_FINGER_MAX = {"thumb": 3.0, "index": 4.8, "middle": 4.8, "ring": 4.8, "little": 4.8}
_FINGER_MIN = {"thumb": -0.4, "index": 0.0, "middle": 0.0, "ring": 0.0, "little": 0.0}


@dataclass(frozen=True)
class WorldConfig:
    """How to build and run a world.

    Attributes:
        seed: seed of everything random; ``reset(seed)`` may override it per episode.
        physics_dt: physics step [s].
        control_dt: control period = one ``step()`` [s] (a multiple of ``physics_dt``).
        touch_dt: skin sampling period [s].
        vision_dt: eye camera period [s].
        props: which props to put in the world.
        randomise: draw prop poses (and, when ``human_height`` is None, the partner's
            height) from the seed; otherwise use the nominal layout.
        human_height: the partner's height [m]; None: 1.75 m, or random in 1.60-1.90 m.
        human_body: the partner's whole body (height and proportions, e.g. from
            :meth:`~pps_bt.sim.partner_draw.PartnerDraw.body`); overrides ``human_height``.
        partner_start: partner root (x, y, yaw) at reset [m, m, rad].
        partner_seated: the partner starts seated by the tables (thesis §4.3), else standing.
        partner_holds: a prop in the partner's right hand at reset, or None.
        render_eyes: render both eye images into the observation when a frame is due.
        eyes_see_robot_meshes: draw the robot's own body meshes (273k faces) in the eye
            images. Off by default: eye frames then cost 2.5x less on a software renderer,
            the hands (primitives) still show, and perception masks the robot anyway.
        eyes: build the eye cameras; skin: build the touch sensors.
    """

    seed: int = 0
    physics_dt: float = 0.002
    control_dt: float = 0.02
    touch_dt: float = 0.01
    vision_dt: float = 1.0 / 30.0
    props: tuple[str, ...] = tuple(PROPS)
    randomise: bool = True
    human_height: float | None = None
    human_body: HumanBody | None = None
    partner_start: tuple[float, float, float] = (-0.95, 0.0, 0.0)
    partner_seated: bool = True
    partner_holds: str | None = None
    render_eyes: bool = False
    eyes_see_robot_meshes: bool = False
    eyes: bool = True
    skin: bool = True

    def __post_init__(self) -> None:
        for name in self.props:
            prop_spec(name)
        if len(set(self.props)) != len(self.props):
            raise ConfigurationError(f"props {self.props} name a prop twice")
        if self.partner_holds is not None and self.partner_holds not in self.props:
            raise UnknownPropError(
                f"partner_holds={self.partner_holds!r} is not among the world's props {self.props}"
            )
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigurationError(
                f"control_dt {self.control_dt} s must be a whole multiple of "
                f"physics_dt {self.physics_dt} s"
            )
        if not np.isfinite(self.partner_start).all():
            raise ConfigurationError(f"partner_start {self.partner_start} must be finite")


class World:
    """The simulated handover world (see the module docstring)."""

    def __init__(self, config: WorldConfig | None = None) -> None:
        self.config = config or WorldConfig()
        cfg = self.config
        rng = np.random.default_rng(cfg.seed)
        height = cfg.human_height
        if height is None and cfg.human_body is None:
            height = float(rng.uniform(1.60, 1.90)) if cfg.randomise else 1.75
        self.robot = ICub(eyes=cfg.eyes, skin=cfg.skin)
        arena = build_arena()
        arena.option.timestep = cfg.physics_dt
        arena.attach(self.robot.mjcf_model)
        body = cfg.human_body if cfg.human_body is not None else HumanBody(height or 1.75)
        self._human_entity = Human(arena, body)
        self._prop_models = {}
        for name in cfg.props:
            model = build_prop(prop_spec(name))
            frame = arena.attach(model)
            frame.add("freejoint", name=f"{name}_free")
            self._prop_models[name] = model
        for name in cfg.props:
            for side in ("right", "left"):
                for seg in (f"{side}_hand", f"{side}_forearm"):
                    arena.contact.add("exclude", body1=f"human_{seg}", body2=f"{name}/body")
                arena.equality.add(
                    "weld",
                    name=f"hold_{name}_{side}",
                    body1=f"{name}/body",
                    body2=f"human_{side}_hand",
                    active=False,
                    solref=(0.01, 1.0),
                )
        self.look: Look = scene_look(cfg.seed, {n: prop_spec(n).rgba for n in cfg.props})
        """The scene's seeded textures (:mod:`pps_bt.sim.textures`)."""
        dress(arena, self._prop_models, self.look)
        self._arena = arena
        self.physics = mjcf.Physics.from_mjcf_model(arena)
        self.model: mujoco.MjModel = self.physics.model.ptr
        self.data: mujoco.MjData = self.physics.data.ptr
        self._index()
        self._n_sub = round(cfg.control_dt / cfg.physics_dt)
        self.clock = MultiRateClock(
            cfg.physics_dt, {"touch": cfg.touch_dt, "vision": cfg.vision_dt}
        )
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._eye_renderers: dict[tuple[int, int], EyeRenderer] = {}
        self._eye_option = mujoco.MjvOption()
        if not cfg.eyes_see_robot_meshes:
            self._eye_option.geomgroup[1] = 0  # the robot's meshes are geom group 1
        self._episode_rng = rng
        self.human: Partner
        self.reset()

    # ------------------------------------------------------------------ indexing
    def _index(self) -> None:
        m = self.model
        self._joint_names: tuple[str, ...] = self.robot.servoed_joints
        self._joint_index = {j: i for i, j in enumerate(self._joint_names)}
        self._servo_act = np.array([m.actuator(f"icub/{j}").id for j in self._joint_names])
        self._joint_qadr = {
            m.joint(i).name.removeprefix("icub/"): int(m.jnt_qposadr[i])
            for i in range(m.njnt)
            if m.joint(i).name.startswith("icub/")
        }
        self._joint_vadr = {
            m.joint(i).name.removeprefix("icub/"): int(m.jnt_dofadr[i])
            for i in range(m.njnt)
            if m.joint(i).name.startswith("icub/")
        }
        self._servo_qadr = np.array([self._joint_qadr[j] for j in self._joint_names])
        self._servo_vadr = np.array([self._joint_vadr[j] for j in self._joint_names])
        self._finger_act = {
            side: {f: m.actuator(f"icub/{side[0]}_{f}").id for f in FINGERS}
            for side in ("right", "left")
        }
        self._taxel_names = tuple(t.name for t in self.robot.taxels)
        self._taxel_adr = np.array(
            [m.sensor_adr[m.sensor(f"icub/{n}").id] for n in self._taxel_names], dtype=int
        )
        self._link_ids = {
            m.body(i).name.removeprefix("icub/"): i
            for i in range(m.nbody)
            if m.body(i).name.startswith("icub/") and m.body(i).name != "icub/"
        }
        ids = [int(m.body_mocapid[m.body(f"human_{s}").id]) for s in SEGMENTS]
        # The segments are added in order, so their mocap ids are contiguous: use a slice.
        contiguous = ids == list(range(ids[0], ids[0] + len(ids)))
        self._mocap: slice | np.ndarray = (
            slice(ids[0], ids[0] + len(ids)) if contiguous else np.array(ids)
        )
        self._prop_body = {n: m.body(f"{n}/body").id for n in self.config.props}
        self._prop_qadr = {
            n: int(m.jnt_qposadr[m.joint(f"{n}/{n}_free/").id]) for n in self.config.props
        }
        self._prop_vadr = {
            n: int(m.jnt_dofadr[m.joint(f"{n}/{n}_free/").id]) for n in self.config.props
        }
        self._weld = {
            (n, s): m.equality(f"hold_{n}_{s}").id
            for n in self.config.props
            for s in ("right", "left")
        }
        self._limits = joint_limits()
        self._lo = np.array([self._limits[j][0] for j in self._joint_names])
        self._hi = np.array([self._limits[j][1] for j in self._joint_names])
        self._probe = int(m.body_mocapid[m.body("probe").id])
        self._T_hand_dh = {
            side: fixed_frame(f"{side[0]}_hand_dh_frame")[1] for side in ("right", "left")
        }
        self._eyes = {e.name: e for e in self.robot.eyes}
        self._eye_cam = {name: m.camera(f"icub/{name}").id for name in self._eyes}
        self._gaze = GazeSolver(m, self._eye_cam) if self._eyes else None
        self._neck_idx = np.array([self._joint_index[j] for j in NECK_JOINTS])
        self._torso_qadr = np.array([self._joint_qadr[j] for j in TORSO_JOINTS])

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None) -> dm_env.TimeStep:
        """Start an episode: robot at home, props laid out, partner at its start pose.

        Args:
            seed: seed of this episode's randomness (prop poses); default: the config's.
        """
        cfg = self.config
        rng = np.random.default_rng(cfg.seed if seed is None else seed)
        self.episode_seed = cfg.seed if seed is None else seed
        self.rng = rng
        mujoco.mj_resetData(self.model, self.data)
        self.data.eq_active[:] = 0
        self.clock.reset()
        self.human = Partner(
            self._human_entity,
            FLOOR_Z,
            cfg.partner_start,
            lambda: self.time,
            cfg.props,
            seated=cfg.partner_seated,
        )
        for name, q in HOME_POSTURE.items():
            self.data.qpos[self._joint_qadr[name]] = q
        self._targets = np.array([HOME_POSTURE[j] for j in self._joint_names])
        self.data.ctrl[self._servo_act] = self._targets
        self._gaze_target: np.ndarray | None = None
        for side in ("right", "left"):
            self.set_hand_closure(side, 0.0)
        self._layout_props(rng)
        mujoco.mj_kinematics(self.model, self.data)
        pos, quat = self.human.mocap_targets(0.0)
        self.data.mocap_pos[self._mocap] = pos
        self.data.mocap_quat[self._mocap] = quat
        self._mocap_now = (pos, quat)
        if cfg.partner_holds is not None:
            self._place_in_partner_hand(cfg.partner_holds, "right")
        mujoco.mj_forward(self.model, self.data)
        self._events_done = 0
        self._touch = np.zeros(len(self._taxel_names))
        self._sample_touch()
        return dm_env.restart(self._observation(vision_due=True))

    def _layout_props(self, rng: np.random.Generator) -> None:
        placed: list[np.ndarray] = []
        for k, name in enumerate(self.config.props):
            spec = prop_spec(name)
            z = TABLE_TOP_Z + spec.dimensions[2] / 2 + 0.002
            if self.config.randomise:
                for _ in range(200):
                    xy = np.array(
                        [rng.uniform(*_PROP_REGION["x"]), rng.uniform(*_PROP_REGION["y"])]
                    )
                    if all(np.linalg.norm(xy - p) > 0.09 for p in placed):
                        break
                yaw = float(rng.uniform(-np.pi, np.pi))
            else:
                xy = np.array([-0.38 + 0.07 * (k % 2), -0.04 + 0.065 * k])
                yaw = 0.0
            placed.append(xy)
            self.set_prop_pose(
                name, (xy[0], xy[1], z), (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
            )

    def _place_in_partner_hand(self, prop: str, side: Literal["right", "left"]) -> None:
        hand = self.data.mocap_pos[self._mocap][SEGMENTS.index(f"{side}_hand")]
        spec = prop_spec(prop)
        # The object sits upright on the (level, palm-up) hand.
        lift = PART_RADII["hand"] * 0.7 + spec.dimensions[2] / 2 + 0.002
        self.set_prop_pose(prop, hand + np.array([0.0, 0.0, lift]))
        mujoco.mj_kinematics(self.model, self.data)
        self._grab(prop, side)

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        """Simulated time since reset [s]."""
        return float(self.data.time)

    @property
    def control_dt(self) -> float:
        """Control period [s]: the time one ``step()`` advances."""
        return self.config.control_dt

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The servoed joints (URDF names): torso 3, neck 3, right arm 7, left arm 7."""
        return self._joint_names

    def action_spec(self) -> dm_env.specs.BoundedArray:
        """Joint references [rad] of :attr:`joint_names`, in that order."""
        return dm_env.specs.BoundedArray(
            (len(self._lo),), np.float64, self._lo.copy(), self._hi.copy(), name="q_ref"
        )

    def step(self, action: np.ndarray | None = None) -> dm_env.TimeStep:
        """Advance one control period.

        Args:
            action: joint references [rad] for :attr:`joint_names`, in that order (the
                dm_env form of :meth:`set_joint_references`; None keeps the current ones).
                While a gaze target is set, its neck entries must equal the current neck
                references (:meth:`joint_references`): the gaze drives the neck.

        Returns:
            a dm_env TimeStep whose observation holds ``time``, ``qpos`` (the joints'
            positions in :attr:`joint_names` order), ``touch`` (the skin pressures in
            :attr:`taxel_names` order) and, with ``render_eyes``, the eye images when due.
        """
        if action is not None:
            a = np.asarray(action, dtype=float)
            if a.shape != (len(self._joint_names),):
                raise ConfigurationError(
                    f"action must have shape ({len(self._joint_names)},) "
                    "in joint_names order, "
                    f"got {a.shape}"
                )
            if self._gaze_target is not None:
                neck = self._neck_idx
                if not np.array_equal(a[neck], self._targets[neck]):
                    raise ConfigurationError(
                        "the gaze drives the neck: keep the action's neck entries at "
                        "joint_references(), or call set_gaze(None) first; nothing was applied"
                    )
            self._set_targets_array(a)
        if self._gaze_target is not None:
            self._aim_gaze()
        m, d = self.model, self.data
        t0 = self.time
        n = self._n_sub
        p0, q0 = self._mocap_now
        p1, q1 = self.human.mocap_targets(t0 + self.config.control_dt)
        moving = not (np.array_equal(p0, p1) and np.array_equal(q0, q1))
        dp, dq = (p1 - p0) / n, (q1 - q0) / n
        events = self.human.schedule.events
        next_event = events[self._events_done].time if self._events_done < len(events) else np.inf
        mocap_pos, mocap_quat, sl = d.mocap_pos, d.mocap_quat, self._mocap
        vision_due = False
        for k in range(n):
            if self.time + 1e-9 >= next_event:
                self._process_events(self.time)
                next_event = (
                    events[self._events_done].time if self._events_done < len(events) else np.inf
                )
            if moving:
                mocap_pos[sl] = p0 + (k + 1) * dp
                q = q0 + (k + 1) * dq
                mocap_quat[sl] = q / np.sqrt(np.einsum("ij,ij->i", q, q))[:, None]
            mujoco.mj_step(m, d)
            fired = self.clock.advance()
            if "touch" in fired:
                self._sample_touch()
            if "vision" in fired:
                vision_due = True
        self._mocap_now = (p1, q1)
        # mj_step leaves the poses of the tick's start beside the integrated joints: pose
        # the bodies and cameras at the joints, so every observation is of one instant.
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        return dm_env.transition(0.0, self._observation(vision_due))

    def _process_events(self, t: float) -> None:
        events = self.human.schedule.events
        while self._events_done < len(events) and events[self._events_done].time <= t + 1e-9:
            ev = events[self._events_done]
            if ev.kind == "grab":
                self._grab(ev.prop, ev.side)
            else:
                self._release(ev.prop, ev.side)
            self._events_done += 1

    def partner_grab(self, prop: str, side: Literal["right", "left"]) -> None:
        """Weld ``prop`` to the partner's hand now, where it is (a reactive partner's grab).

        The timed form is :func:`pps_bt.sim.motion.grab`; this one is for closed loops that
        decide each period (:mod:`pps_bt.sim.partner_behaviour`). The prop keeps its pose
        relative to the hand from here on; nothing checks that the hand touches it.

        Raises:
            UnknownPropError: ``prop`` is not in this world.
            UnknownNameError: ``side`` is not ``right`` or ``left``.
        """
        self._check_partner_side(prop, side)
        mujoco.mj_kinematics(self.model, self.data)
        self._grab(prop, side)

    def partner_release(self, prop: str, side: Literal["right", "left"]) -> None:
        """Let ``prop`` go from the partner's hand now (it then falls or stays where held)."""
        self._check_partner_side(prop, side)
        self._release(prop, side)

    def _check_partner_side(self, prop: str, side: str) -> None:
        self._prop(prop)
        if side not in ("right", "left"):
            raise UnknownNameError(f"partner hand side {side!r} must be 'right' or 'left'")

    def _grab(self, prop: str, side: str) -> None:
        eq = self._weld[(prop, side)]
        b1 = self._prop_body[prop]
        b2 = self.model.body(f"human_{side}_hand").id
        p1, p2 = self.data.xpos[b1], self.data.xpos[b2]
        q1, q2 = self.data.xquat[b1], self.data.xquat[b2]
        R1 = self.data.xmat[b1].reshape(3, 3)
        q1_inv = np.zeros(4)
        mujoco.mju_negQuat(q1_inv, q1)
        rel_q = np.zeros(4)
        mujoco.mju_mulQuat(rel_q, q1_inv, q2)
        self.model.eq_data[eq, 0:3] = 0.0
        self.model.eq_data[eq, 3:6] = R1.T @ (p2 - p1)
        self.model.eq_data[eq, 6:10] = rel_q
        self.model.eq_data[eq, 10] = 1.0
        self.data.eq_active[eq] = 1
        self.human._set_holding(side, prop)

    def _release(self, prop: str, side: str) -> None:
        self.data.eq_active[self._weld[(prop, side)]] = 0
        if self.human.holding()[side] == prop:
            self.human._set_holding(side, None)

    def _sample_touch(self) -> None:
        self._touch = self.data.sensordata[self._taxel_adr].copy()

    def _observation(self, vision_due: bool) -> dict[str, np.ndarray]:
        obs = {
            "time": np.array(self.time),
            "qpos": self.data.qpos[self._servo_qadr].copy(),
            "touch": np.minimum(self._touch / TOUCH_FULL_SCALE_N, 1.0),
        }
        if vision_due and self.config.render_eyes and self.robot.eyes:
            for eye in self.robot.eyes:
                obs[eye.name] = self.render(f"icub/{eye.name}", eye.width, eye.height)
        return obs

    # ------------------------------------------------------------------ commands
    def _set_targets_array(self, q: np.ndarray) -> None:
        if not np.isfinite(q).all():
            raise ConfigurationError(
                "joint references contain NaN or inf; nothing was applied"
            )
        self._targets = np.clip(q, self._lo, self._hi)
        self.data.ctrl[self._servo_act] = self._targets

    def set_joint_references(self, refs: Mapping[str, float]) -> None:
        """Set position-direct servo references ``name -> [rad]``; others keep theirs.

        References are clipped to the URDF joint limits. Unknown names, non-finite values
        or neck joints while a gaze target is set raise, and then nothing is applied.
        """
        q = self._targets.copy()
        for name, value in refs.items():
            i = self._joint_index.get(name)
            if i is None:
                raise UnknownNameError(
                    f"{name!r} is not a servoed joint; servoed joints: {list(self._joint_names)}"
                    "; nothing was applied"
                )
            if not np.isfinite(value):
                raise ConfigurationError(f"reference for {name} is {value}; nothing was applied")
            if self._gaze_target is not None and name in NECK_JOINTS:
                raise ConfigurationError(
                    f"{name} follows the gaze target: call set_gaze(None) before setting "
                    "neck references; nothing was applied"
                )
            q[i] = value
        self._set_targets_array(q)

    def joint_references(self) -> dict[str, float]:
        """Current servo references ``name -> [rad]`` (what the servos track)."""
        return dict(zip(self._joint_names, self._targets.tolist(), strict=True))

    def set_hand_closure(self, side: Side, closure: float) -> None:
        """Close a whole hand: 0 open, 1 fully closed (every finger and the thumb)."""
        self.set_fingers(side, {f: closure for f in FINGERS})

    def set_fingers(self, side: str, closures: Mapping[str, float]) -> None:
        """Close single fingers: ``{finger: closure in [0, 1]}`` (thumb, index, ... little)."""
        if side not in self._finger_act:
            raise UnknownNameError(f"hand side {side!r} must be 'right' or 'left'")
        for finger, c in closures.items():
            if finger not in FINGERS:
                raise UnknownNameError(f"unknown finger {finger!r}; fingers: {list(FINGERS)}")
            if not np.isfinite(c) or not 0.0 <= c <= 1.0:
                raise ConfigurationError(f"closure of {finger} must be in [0, 1], got {c}")
        for finger, c in closures.items():
            lo, hi = _FINGER_MIN[finger], _FINGER_MAX[finger]
            self.data.ctrl[self._finger_act[side][finger]] = lo + c * (hi - lo)

    def set_gaze(self, p_root: Sequence[float] | np.ndarray | None) -> None:
        """Look at ``p_root`` [m]: the neck keeps the eyes' optical axes on it.

        The iCub's eyes are fixed in the head here, so the neck turns (pitch and yaw; roll
        stays at 0) until the axis through the midpoint of the eyes, parallel to both
        optical axes, passes through the point; each eye then sees it off its image centre
        by half the 68 mm baseline (about 17 px at 0.5 m). The neck references are solved
        again every :meth:`step` (the torso moves the head) and clipped to the joint
        limits, so a point the neck cannot reach is looked at as closely as it can.
        While a point is set the gaze owns the neck (neck references are refused).

        Args:
            p_root: (3,) fixation point [m]; None releases the neck, which holds its
                last reference.
        """
        if p_root is None:
            self._gaze_target = None
            return
        if self._gaze is None:
            raise ConfigurationError("this world has no eyes (WorldConfig(eyes=False))")
        p = np.asarray(p_root, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ConfigurationError(f"gaze point must be a finite 3-vector [m], got {p_root}")
        self._gaze_target = p.copy()
        self._aim_gaze()

    def _aim_gaze(self) -> None:
        assert self._gaze is not None and self._gaze_target is not None
        neck, torso = self._neck_idx, self.data.qpos[self._torso_qadr]
        q = self._targets.copy()
        q[neck] = self._gaze.solve(self._gaze_target, torso, self._targets[neck])
        self._set_targets_array(q)

    # ------------------------------------------------------------------ observations
    def joint_positions(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Measured joint positions ``name -> [rad]`` of :attr:`joint_names` (all: None)."""
        return self._read(self.data.qpos, self._servo_qadr, names)

    def joint_velocities(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Measured joint velocities ``name -> [rad/s]`` of :attr:`joint_names` (all: None)."""
        return self._read(self.data.qvel, self._servo_vadr, names)

    def _read(
        self, values: np.ndarray, adr: np.ndarray, names: Iterable[str] | None
    ) -> dict[str, float]:
        if names is None:
            return dict(zip(self._joint_names, values[adr].tolist(), strict=True))
        if isinstance(names, str):
            raise ConfigurationError(
                f"joint names must be a sequence of names, e.g. [{names!r}], not a string"
            )
        out = {}
        for name in names:
            i = self._joint_index.get(name)
            if i is None:
                raise UnknownNameError(
                    f"unknown joint {name!r}; joints: {list(self._joint_names)}"
                )
            out[name] = float(values[adr[i]])
        return out

    def hand_pose(self, side: Side) -> np.ndarray:
        """``T_root_hand`` (4, 4) of the URDF frame ``{r,l}_hand_dh_frame`` [m].

        Origin on the palm, x along the fingers, z out of the right palm (into the left
        one); the palm taxels and the articulated hand are built in this frame.
        """
        if side not in self._T_hand_dh:
            raise UnknownNameError(f"hand side {side!r} must be 'right' or 'left'")
        T_root_hand: np.ndarray = self.link_pose(f"{side[0]}_hand") @ self._T_hand_dh[side]
        return T_root_hand

    @property
    def camera_names(self) -> tuple[str, ...]:
        """The eye cameras :meth:`camera` serves: ``("left_eye", "right_eye")``."""
        return tuple(self._eyes)

    def camera(self, name: str, depth: bool = False) -> CameraFrame:
        """Render an eye now (320 x 240) with its intrinsics and pose.

        ``T_root_camera`` is in the OpenCV convention (z along the optical axis, x right,
        y down; MuJoCo's cameras look along their -z with y up); ``depth`` adds the
        distance along the optical axis of each pixel [m].
        """
        if name not in self._eyes:
            raise UnknownNameError(f"no camera {name!r}; cameras: {list(self._eyes)}")
        eye, cam = self._eyes[name], self._eye_cam[name]
        T = np.eye(4)
        T[:3, :3] = self.data.cam_xmat[cam].reshape(3, 3) @ MJ_TO_CV
        T[:3, 3] = self.data.cam_xpos[cam]
        image, d = self._eye_renderer(eye.width, eye.height).render(self.data, cam, depth)
        return CameraFrame(name, image, eye.intrinsics, T, self.time, d)

    def _eye_renderer(self, width: int, height: int) -> EyeRenderer:
        key = (width, height)
        if key not in self._eye_renderers:
            pair = tuple(self._eye_cam[e.name] for e in self.robot.eyes)
            self._eye_renderers[key] = EyeRenderer(
                self.model, width, height, self._eye_option,
                pair=(pair[0], pair[1]) if len(pair) == 2 else None,
            )
        return self._eye_renderers[key]

    def link_poses(self) -> dict[str, np.ndarray]:
        """``link -> (4, 4) T_root_link`` for every robot body (URDF link names).

        Built in one vectorised copy (ten times faster than link by link; the recorder
        and both arms read it every period): each call gets a fresh (N, 4, 4) array and
        its values are views of it, so a caller may change its own poses freely.
        """
        ids = list(self._link_ids.values())
        T = np.zeros((len(ids), 4, 4))
        T[:, :3, :3] = self.data.xmat[ids].reshape(-1, 3, 3)
        T[:, :3, 3] = self.data.xpos[ids]
        T[:, 3, 3] = 1.0
        return dict(zip(self._link_ids, T, strict=True))

    def link_pose(self, name: str) -> np.ndarray:
        """(4, 4) pose of one robot link in the root frame."""
        if name not in self._link_ids:
            raise UnknownNameError(f"unknown robot link {name!r}; links: {sorted(self._link_ids)}")
        i = self._link_ids[name]
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[i].reshape(3, 3)
        T[:3, 3] = self.data.xpos[i]
        return T

    # ------------------------------------------------------------------ props (ground truth)
    @property
    def prop_names(self) -> tuple[str, ...]:
        """The props in this world."""
        return self.config.props

    def _prop(self, name: str) -> int:
        if name not in self._prop_body:
            raise UnknownPropError(f"unknown prop {name!r}; this world has {list(self._prop_body)}")
        return int(self._prop_body[name])

    def prop_pose(self, name: str) -> np.ndarray:
        """(4, 4) pose of a prop (its bounding-box centre) in the root frame."""
        i = self._prop(name)
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[i].reshape(3, 3)
        T[:3, 3] = self.data.xpos[i]
        return T

    def prop_velocity(self, name: str) -> np.ndarray:
        """(6,) linear [m/s] and angular [rad/s] velocity of a prop (free-joint dofs)."""
        self._prop(name)
        v = self._prop_vadr[name]
        return np.array(self.data.qvel[v : v + 6], dtype=float)

    def set_prop_pose(
        self, name: str, p_root: Sequence[float], quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0)
    ) -> None:
        """Teleport a prop (position [m], quaternion wxyz) and zero its velocity."""
        self._prop(name)
        p = np.asarray(p_root, dtype=float)
        q = np.asarray(quat, dtype=float)
        if (
            p.shape != (3,)
            or q.shape != (4,)
            or not (np.isfinite(p).all() and np.isfinite(q).all())
        ):
            raise ConfigurationError(
                f"prop pose needs a finite 3-vector and quaternion, got {p_root}, {quat}"
            )
        if np.linalg.norm(q) < 1e-9:
            raise ConfigurationError("prop quaternion must not be zero")
        a = self._prop_qadr[name]
        self.data.qpos[a : a + 3] = p
        self.data.qpos[a + 3 : a + 7] = q / np.linalg.norm(q)
        v = self._prop_vadr[name]
        self.data.qvel[v : v + 6] = 0.0

    # ------------------------------------------------------------------ skin
    @property
    def taxel_names(self) -> tuple[str, ...]:
        """Taxel names in the order of the ``touch`` observation."""
        return self._taxel_names

    def taxel_forces(self) -> dict[str, float]:
        """Normal contact force [N] on each taxel at the last touch sample (10 ms)."""
        return dict(zip(self._taxel_names, self._touch.tolist(), strict=True))

    def skin_pressures(self) -> dict[str, float]:
        """Pressure of each taxel normalised to [0, 1] (1 = :data:`TOUCH_FULL_SCALE_N`) at
        the last touch sample (10 ms)."""
        p = np.minimum(self._touch / TOUCH_FULL_SCALE_N, 1.0)
        return dict(zip(self._taxel_names, p.tolist(), strict=True))

    def set_probe(self, p_root: Sequence[float] | np.ndarray | None) -> None:
        """Move the 1 cm skin probe (a mocap sphere) to ``p_root`` [m]; None parks it."""
        p = np.asarray(PROBE_PARK if p_root is None else p_root, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ConfigurationError(f"probe position must be a finite 3-vector [m], got {p_root}")
        self.data.mocap_pos[self._probe] = p

    def contacts(self, body_a: str, body_b: str) -> int:
        """Number of active contacts between two bodies (full MJCF names, e.g. 'duck/body')."""
        ia, ib = self.model.body(body_a).id, self.model.body(body_b).id
        n = 0
        for c in self.data.contact[: self.data.ncon]:
            ba, bb = self.model.geom_bodyid[c.geom1], self.model.geom_bodyid[c.geom2]
            n += int({ba, bb} == {ia, ib})
        return n

    # ------------------------------------------------------------------ rendering
    def render(
        self,
        camera: str,
        width: int | None = None,
        height: int | None = None,
        depth: bool = False,
        segmentation: bool = False,
    ) -> np.ndarray:
        """Render a camera: (h, w, 3) uint8 colour, (h, w) depth [m], or segmentation.

        With ``segmentation`` the image is (h, w, 2) int32 of (object id, object type):
        geom ids where the type is ``mjOBJ_GEOM``, -1 for background (ground truth; the
        robot's own view is :meth:`camera`).

        Cameras: ``icub/left_eye``, ``icub/right_eye`` and the external ones of
        :data:`pps_bt.sim.arena.EXTERNAL_CAMERAS` (``overview``, ``top``, ``partner_view``).
        The size defaults to the eye's own (320 x 240) for an eye, 640 x 480 otherwise.
        """
        try:
            cam = self.model.camera(camera).id
        except KeyError:
            names = [self.model.camera(i).name for i in range(self.model.ncam)]
            raise UnknownNameError(f"unknown camera {camera!r}; cameras: {names}") from None
        eye = self._eyes.get(camera.removeprefix("icub/"))
        if width is None:
            width = eye.width if eye else 640
        if height is None:
            height = eye.height if eye else 480
        if eye is not None:  # the eyes' own renderer: what camera() sees (sim/eyes.py)
            r = self._eye_renderer(width, height)
            if segmentation:
                return r.segment(self.data, cam)
            image, d = r.render(self.data, cam, depth)
            return d if d is not None else image
        return self._draw(cam, width, height, depth, segmentation)

    def render_free(
        self,
        lookat: Sequence[float] | np.ndarray,
        distance: float = 0.6,
        azimuth: float = 90.0,
        elevation: float = -25.0,
        width: int = 640,
        height: int = 480,
    ) -> np.ndarray:
        """Render from a free camera orbiting ``lookat`` [m] (azimuth, elevation in degrees)."""
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = np.asarray(lookat, dtype=float)
        cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
        return self._draw(cam, width, height)

    def _draw(
        self,
        camera: int | mujoco.MjvCamera,
        width: int,
        height: int,
        depth: bool = False,
        segmentation: bool = False,
    ) -> np.ndarray:
        """Render one image with a renderer cached per image size."""
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.model, height, width)
        r = self._renderers[key]
        r.disable_segmentation_rendering()
        r.disable_depth_rendering()
        if depth:
            r.enable_depth_rendering()
        elif segmentation:
            r.enable_segmentation_rendering()
        r.update_scene(self.data, camera=camera)
        image: np.ndarray = r.render()
        return image

    def close(self) -> None:
        """Free the renderers' GL contexts."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
        for e in self._eye_renderers.values():
            e.close()
        self._eye_renderers.clear()

    # ------------------------------------------------------------------ description
    def info(self) -> dict[str, Any]:
        """A JSON-ready description: joints with limits, actuators, cameras, taxels, props."""
        m = self.model
        joints = []
        for i in range(m.njnt):
            name = m.joint(i).name
            if not name.startswith("icub/"):
                continue
            joints.append(
                {
                    "name": name.removeprefix("icub/"),
                    "range_rad": m.jnt_range[i].tolist(),
                    "servoed": name.removeprefix("icub/") in self._joint_names,
                }
            )
        actuators = [
            {"name": m.actuator(i).name, "ctrl_range": m.actuator_ctrlrange[i].tolist()}
            for i in range(m.nu)
        ]
        cameras = []
        for i in range(m.ncam):
            name = m.camera(i).name
            eye = {f"icub/{e.name}": e for e in self.robot.eyes}.get(name)
            w, h = (eye.width, eye.height) if eye else (640, 480)
            f = 0.5 * h / np.tan(np.deg2rad(m.cam_fovy[i]) / 2)
            cameras.append(
                {
                    "name": name,
                    "width": w,
                    "height": h,
                    "fovy_deg": float(m.cam_fovy[i]),
                    "K": [[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]],
                }
            )
        taxels: dict[str, list[str]] = {}
        for t in self.robot.taxels:
            taxels.setdefault(f"{t.side}_{t.part}", []).append(t.name)
        props = []
        for name in self.config.props:
            spec = prop_spec(name)
            props.append(
                {
                    "name": name,
                    "colour": spec.colour,
                    "dimensions_m": list(spec.dimensions),
                    "mass_kg": spec.mass,
                    "position_m": self.prop_pose(name)[:3, 3].round(4).tolist(),
                }
            )
        return {
            "timestep_s": {
                "physics": self.config.physics_dt,
                "control": self.config.control_dt,
                "touch": self.config.touch_dt,
                "vision": self.config.vision_dt,
            },
            "joints": joints,
            "actuators": actuators,
            "cameras": cameras,
            "taxels": taxels,
            "props": props,
            "tables": {
                n: {"center_m": list(t.center), "half_m": list(t.half), "top_z_m": TABLE_TOP_Z}
                for n, t in TABLES.items()
            },
            "basket": {"center_m": list(BASKET["center"]), "half_m": list(BASKET["half"])},
            "partner_height_m": self.human.height,
            "arm_joints": {s: list(ARM_JOINTS[s]) for s in ARM_JOINTS},
        }


if TYPE_CHECKING:  # mypy checks that World implements the backend protocol
    from pps_bt.robot import RobotBackend

    _: type[RobotBackend] = World
