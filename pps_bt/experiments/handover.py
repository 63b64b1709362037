"""A dialogue of thesis §4.3 run for real: sim, perception, skills, trees, speech.

:class:`HandoverRun` assembles one task from the public pieces and runs it:

* the **world** (:class:`~pps_bt.sim.World`), seeded, with the partner of
  :meth:`~pps_bt.sim.partner_behaviour.PartnerTrial.sample` (body, seat and, unless
  turned off, its drawn interference) and the props the dialogue's ``world.objects``
  name: on Table 2, or in the partner's right hand when the file says the partner holds
  it;
* the **reactive partner** (:class:`~pps_bt.sim.partner_behaviour.PartnerBehaviour`),
  stepped every control period through :meth:`Runtime.add_reactive`; what the partner
  says decides what it does (asking for an object: it takes what the robot offers;
  "here you go": it offers what it holds);
* **perception** feeding the OPC: the :class:`~pps_bt.perception.PerceptionNode` on the
  left eye (the stand-in keypoint detector lifted on the depth source, the object stage
  with its point clouds); ``perception="oracle"`` writes the partner's parts and the
  props from the simulator's ground truth instead (no rendering), for runs that are not
  about perception;
* the **reactive arms** (:class:`~pps_bt.skills.ReactiveArm`, right with the torso, left
  without), bounded by the PPS of what the OPC holds;
* the **skills** wrapped in :class:`~pps_bt.behaviors.SkillSpec`\\ s for
  :func:`~pps_bt.behaviors.give_tree` and :func:`~pps_bt.behaviors.receive_tree`: goals
  come from the OPC (the object's point cloud and the table height for the grasp, the
  partner's hand for offer and take, the basket for the drop);
* the **dialogue**: a :class:`~pps_bt.dialogue.Conversation` over a
  :class:`~pps_bt.dialogue.DialoguePlayer` plays the file's partner lines; the intent of
  each line heard chooses what happens (give → the give tree, put in the basket → the
  receive tree, stop → :meth:`Runtime.stop`, teach → the label in the OPC, anything else
  → the reply generator's answer or polite refusal, with no motion);
* the :class:`~pps_bt.behaviors.Runtime`, one loop in simulated time for all of it.

A run returns a :class:`HandoverReport`: the transcript, every task with its sub-task
outcomes and times, the dialogue verdict, the closest approach of the robot's geometry
to the partner's head, contacts, tick cost, and where each object really ended (ground
truth). :mod:`pps_bt.experiments.handover_outputs` writes it with its plots, the tree
picture and the video.

Frames and units: robot root frame (x backwards, y to the robot's right, z up) [m];
simulated seconds [s].
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import py_trees

from pps_bt.bags.recording_backend import RecordingBackend
from pps_bt.behaviors import (
    GIVE_SUBTASKS,
    RECEIVE_SUBTASKS,
    TAKEN,
    ContextBehaviour,
    GiveSkills,
    GoalInputs,
    GoalUnavailable,
    HandoverConfig,
    Reach,
    ReceiveSkills,
    Region,
    Runtime,
    SkillSpec,
    ascii_tree,
    find_object,
    give_tree,
    receive_tree,
    set_task,
)
from pps_bt.dialogue import (
    Conversation,
    DialoguePlayer,
    DialogueScript,
    DialogueVerdict,
    Intent,
    IntentParser,
    Vocabulary,
    load_script,
    respond,
    shipped_scripts,
)
from pps_bt.errors import ConfigurationError
from pps_bt.experiments.run_bag import attach_recorder
from pps_bt.knowledge import OPC, Agent, Object, Relation
from pps_bt.sim import BASKET, PROPS, TABLE_TOP_Z, TABLES, World
from pps_bt.sim.partner_behaviour import InterferencePlan, PartnerBehaviour, PartnerTrial
from pps_bt.skills import (
    ArmConfig,
    GraspGoal,
    GraspSkill,
    Observation,
    OfferConfig,
    OfferGoal,
    OfferSkill,
    PlaceGoal,
    PlaceSkill,
    ReactiveArm,
    ReleaseGoal,
    ReleaseSkill,
    TakeGoal,
    TakeSkill,
)
from pps_bt.skills.arm import shared_stimuli
from pps_bt.skills.hand_sense import HandSense
from pps_bt.skills.handover import grips
from pps_bt.skills.handover import holds as opc_holds

__all__ = [
    "PERCEPTIONS",
    "PLACES_TRUE",
    "HandoverReport",
    "HandoverRun",
    "RunSettings",
    "SubTaskRecord",
    "TaskRecord",
    "Timeline",
    "LEG_PARTS",
    "arm_stimuli",
    "find_script",
    "true_place",
]

Behaviour = py_trees.behaviour.Behaviour
Status = py_trees.common.Status

PERCEPTIONS: tuple[str, ...] = ("oracle", "renderer", "rgbd", "stereo")
"""What feeds the OPC: ``oracle`` (the simulator's ground truth, no rendering), or the
perception node on the left eye with the renderer's depth, the depth camera (RGB-D) or
stereo."""

PLACES_TRUE: tuple[str, ...] = ("partner_hand", "robot_hand", "basket", "robot_table",
                                "human_table", "elsewhere")
"""Where an object can end, by the ground truth (the dialogue's places and ``elsewhere``)."""

ROBOT, PARTNER = "icub", "partner"
TABLE_GAZE = (-0.33, 0.10, -0.10)
"""Where the robot looks while idle: Table 2 and its props [m]."""
GIVE_GAZE = (-0.55, -0.08, 0.02)
"""Where it looks once it sets out to give, and while it looks for the object in the
partner's hand: between the offer point and the seated partner's hands [m] (at Table 2
the eyes see neither hand)."""
_GIVE_REACH = Reach((-0.55, 0.0, 0.0), 0.6)
"""Where a seated partner's hand counts as ready for the robot's offer: the partner only
reaches out once the robot holds the object out (the sim's reactive partner), so the
resting hand by the table must count [m]."""


def find_script(name_or_path: str | Path) -> DialogueScript:
    """A dialogue by file path or by the name of a shipped one (``give_octopus``).

    Raises:
        ConfigurationError: neither a readable file nor a shipped name (the shipped ones
            are listed).
    """
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return load_script(p)
    for shipped in shipped_scripts():
        if shipped.stem == str(name_or_path) or shipped.name == str(name_or_path):
            return load_script(shipped)
    names = [s.stem for s in shipped_scripts()]
    raise ConfigurationError(
        f"no dialogue {str(name_or_path)!r}: give a .yaml file or one of {names}")


@dataclass(frozen=True)
class RunSettings:
    """How to run a dialogue.

    Attributes:
        seed: seed of the world (prop poses, textures), the partner and the perception
            noise.
        perception: what feeds the OPC (:data:`PERCEPTIONS`).
        vision_period_s: period of the perception node's vision frames [s].
        time_limit_s: the whole dialogue's simulated-time limit [s].
        task_limit_s: one task's (tree's) limit [s].
        settle_s: how long the run goes on after the last partner line with no task
            running [s] (the robot's last reply).
        interference: let the partner interfere as its trial drew it.
        record: keep the per-period timeline (plots, closest approach).
        video_fps: frames per second of the overview video; 0: no video.
        video_size: (width, height) of the video frames [px].
    """

    seed: int = 0
    perception: str = "rgbd"
    vision_period_s: float = 1.0 / 15.0
    time_limit_s: float = 90.0
    task_limit_s: float = 85.0
    settle_s: float = 1.5
    interference: bool = True
    record: bool = True
    video_fps: float = 0.0
    video_size: tuple[int, int] = (480, 360)

    def __post_init__(self) -> None:
        if self.perception not in PERCEPTIONS:
            raise ConfigurationError(
                f"perception {self.perception!r} unknown: use one of {list(PERCEPTIONS)}")
        for name in ("vision_period_s", "time_limit_s", "task_limit_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigurationError(f"RunSettings.{name} = {v} must be > 0 [s]")
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ConfigurationError(f"RunSettings.settle_s = {self.settle_s} must be >= 0 [s]")
        if not (math.isfinite(self.video_fps) and self.video_fps >= 0):
            raise ConfigurationError(f"RunSettings.video_fps = {self.video_fps} must be >= 0")


# ---------------------------------------------------------------------------- records
@dataclass(frozen=True)
class SubTaskRecord:
    """One sub-task of Tables 4.1/4.2 in a run.

    Attributes:
        name: ``Detect``, ``Plan``, ``Grasp``, ``Give`` / ``Recognise``, ``Localise``,
            ``Receive``, ``Drop``.
        outcome: ``SUCCESS``, ``FAILURE``, ``INTERRUPTED`` (stopped or out of time while
            it ran) or ``not run``.
        start_s, end_s: simulated times it started and ended [s] (NaN if not run).
        message: its last feedback.
    """

    name: str
    outcome: str
    start_s: float
    end_s: float
    message: str

    @property
    def duration_s(self) -> float:
        """How long it ran [s] (NaN if not run)."""
        return self.end_s - self.start_s


@dataclass(frozen=True)
class TaskRecord:
    """One tree the dialogue started.

    Attributes:
        tree: ``give`` or ``receive``.
        object: the task's object.
        line: the partner line that asked for it.
        outcome: the runtime's ``success``, ``failure``, ``stopped`` or ``time_limit``.
        message: the root's (or the stop's) last feedback.
        start_s, end_s: simulated times [s].
        subtasks: the sub-tasks in order.
        ascii: the tree with its final statuses (:func:`~pps_bt.behaviors.ascii_tree`).
        tick_p50_s, tick_p99_s: tick cost, CPU time of the ticking thread [s].
    """

    tree: str
    object: str
    line: str
    outcome: str
    message: str
    start_s: float
    end_s: float
    subtasks: tuple[SubTaskRecord, ...]
    ascii: str
    tick_p50_s: float
    tick_p99_s: float


@dataclass
class Timeline:
    """Per control period, what Figs. 4.4-4.6 plot (lists of equal length).

    Attributes:
        t: simulated time [s].
        dist_m: ``"<robot part>/<partner part>"`` -> surface-to-surface distance of the
            robot's geometry (``right_hand``, ``right_forearm``, ``left_hand``,
            ``left_forearm``) to the partner's ``head``, ``right_hand`` and ``left_hand``
            [m] (MuJoCo geom distances, capped at 1 m).
        head_m: closest distance of any robot arm or torso geometry to the head [m].
        activation: robot part -> the PPS activation of that part [0, 1].
        touch: robot part -> the highest skin pressure on it [0, 1].
        ee_error_m: side -> the hand's distance to its reference [m].
        goal_error_m: side -> the hand's distance to its target's end [m].
        contacts: number of robot-partner geom contacts.
    """

    t: list[float] = field(default_factory=list)
    dist_m: dict[str, list[float]] = field(default_factory=dict)
    head_m: list[float] = field(default_factory=list)
    activation: dict[str, list[float]] = field(default_factory=dict)
    touch: dict[str, list[float]] = field(default_factory=dict)
    ee_error_m: dict[str, list[float]] = field(default_factory=dict)
    goal_error_m: dict[str, list[float]] = field(default_factory=dict)
    contacts: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class HandoverReport:
    """What a run did, judged against its dialogue and the ground truth.

    Attributes:
        dialogue: the dialogue's name; seed, perception: the settings.
        transcript: ``(time_s, speaker, text)`` in time order.
        tasks: each tree run, in order.
        intents: ``(time_s, line, kind, object, action)`` of every partner line.
        verdict_passed: the dialogue's verdict; verdict_summary: its summary;
        verdict_failures: the failed checks as text.
        places: object -> where it really ended (:data:`PLACES_TRUE`).
        closest_head_m: closest distance of the robot's arm or torso geometry to the
            partner's head over the run [m]; closest_head_at_s: when [s].
        head_contacts: control periods with the robot touching the partner's head.
        partner_contacts: periods with any robot-partner contact;
        max_forearm_pressure: highest forearm skin pressure [0, 1].
        tick_p50_s, tick_p99_s: the trees' tick cost over the run [s].
        stop: for a stop: ``said_s`` (the line), ``stopped_s`` (skills cancelled, the arm's
            references set to its measured joints, before the next control period),
            ``said_to_halt_s`` (at most one tree period: the speech channel is polled
            before each tick), ``hand_speed_at_stop_m_s`` and ``hand_drift_0_5s_m`` (the
            hands over the next 0.5 s) [s, m/s, m]; empty otherwise.
        partner_events: ``(time_s, kind, prop, detail)`` of the reactive partner.
        partner_height_m: the partner's height [m]; interference: its drawn plan.
        sim_s, wall_s: simulated and wall-clock duration [s].
        files: output files written (filled by the writer).
    """

    dialogue: str
    seed: int
    perception: str
    transcript: tuple[tuple[float, str, str], ...]
    tasks: tuple[TaskRecord, ...]
    intents: tuple[tuple[float, str, str, str, str], ...]
    verdict_passed: bool
    verdict_summary: str
    verdict_failures: tuple[str, ...]
    places: Mapping[str, str]
    closest_head_m: float
    closest_head_at_s: float
    head_contacts: int
    partner_contacts: int
    max_forearm_pressure: float
    tick_p50_s: float
    tick_p99_s: float
    stop: Mapping[str, float]
    partner_events: tuple[tuple[float, str, str, str], ...]
    partner_height_m: float
    interference: str
    sim_s: float
    wall_s: float
    files: tuple[str, ...] = ()

    def subtask_table(self) -> dict[str, dict[str, Any]]:
        """``sub-task -> {outcome, duration_s}`` over every task (the last of each)."""
        out: dict[str, dict[str, Any]] = {}
        for task in self.tasks:
            for s in task.subtasks:
                out[s.name] = {"outcome": s.outcome, "duration_s": s.duration_s}
        return out

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN as None, times rounded to 1 ms)."""
        def clean(v: Any) -> Any:
            if isinstance(v, float):
                return None if not math.isfinite(v) else round(v, 4)
            if isinstance(v, dict):
                return {str(k): clean(x) for k, x in v.items()}
            if isinstance(v, list | tuple):
                return [clean(x) for x in v]
            return v
        raw = asdict(self)
        raw["places"] = dict(self.places)
        raw["stop"] = dict(self.stop)
        for task, rec in zip(raw["tasks"], self.tasks, strict=True):
            for sub, srec in zip(task["subtasks"], rec.subtasks, strict=True):
                sub["duration_s"] = srec.duration_s
        out: dict[str, Any] = clean(raw)
        return out


# ---------------------------------------------------------------------------- ground truth
def true_place(world: World, prop: str) -> str:
    """Where ``prop`` is, by the simulator (:data:`PLACES_TRUE`)."""
    from pps_bt.sim.partner_behaviour import robot_holds

    if prop in world.human.holding().values():
        return "partner_hand"
    sides: tuple[Literal["right", "left"], ...] = ("right", "left")
    if any(robot_holds(world, side) == prop for side in sides):
        return "robot_hand"
    p = world.prop_pose(prop)[:3, 3]
    (bx, by), (hx, hy, hz) = BASKET["center"], BASKET["half"]
    if abs(p[0] - bx) <= hx and abs(p[1] - by) <= hy and p[2] <= TABLE_TOP_Z + 2 * hz + 0.02:
        return "basket"
    for name, table in TABLES.items():
        (cx, cy), (tx, ty) = table.center[:2], table.half[:2]
        if abs(p[0] - cx) <= tx and abs(p[1] - cy) <= ty and \
                TABLE_TOP_Z < p[2] < TABLE_TOP_Z + 0.2:
            return "robot_table" if name == "table2" else "human_table"
    return "elsewhere"


# ---------------------------------------------------------------------------- perception
class OracleObjects:
    """The props and the partner as the simulator knows them, written to the OPC each
    call: what the perception node would write, without rendering (``perception="oracle"``).

    A prop within 8 cm of a robot hand and in no partner hand keeps its last position
    (the robot's hand hides it from the eyes, as the object stage's robot-hand mask
    does), so the grasp's own lift does not read as the scene changing; who holds it is
    always the truth (the partner's hand seen withdrawing empty).
    """

    def __init__(self, world: World, opc: OPC, props: Sequence[str]) -> None:
        from pps_bt.experiments.bench_perception import part_truth
        from pps_bt.experiments.perception_objects_eval import area_map
        from pps_bt.perception import OracleSkeletons
        from pps_bt.perception.opc_writer import SkeletonWriter

        self.world, self.opc, self.props = world, opc, tuple(props)
        self._areas = area_map()
        self._people = OracleSkeletons(lambda t: {PARTNER: part_truth(world.human.parts(t))})
        self._writer = SkeletonWriter(opc, lifetime_s=0.5)
        self._rng = np.random.default_rng(world.episode_seed)
        self._clouds: dict[str, np.ndarray] = {}

    def tick(self, now_s: float) -> None:
        """Write the partner's parts, the props and who holds them."""
        w, opc = self.world, self.opc
        self._writer.write(self._people.skeletons(now_s))
        held = {prop: side for side, prop in w.human.holding().items() if prop is not None}
        hands = [w.hand_pose("right")[:3, 3], w.hand_pose("left")[:3, 3]]
        for prop in self.props:
            p = w.prop_pose(prop)[:3, 3]
            hidden = min(float(np.linalg.norm(p - h)) for h in hands) < 0.08
            holder = f"{PARTNER}/{held[prop]}_hand" if prop in held else None
            if prop in opc and hidden and prop not in held:
                opc.set(prop, source="oracle.objects", holder=holder)
            elif prop in opc:
                position = (float(p[0]), float(p[1]), float(p[2]))
                opc.set(prop, source="oracle.objects", position=position, present=True,
                        area=self._areas.area_of(p), holder=holder)
            else:
                d = PROPS[prop].dimensions
                position = (float(p[0]), float(p[1]), float(p[2]))
                opc.add(Object(name=prop, position=position, label=prop,
                               area=self._areas.area_of(p),
                               dimensions=(float(d[0]), float(d[1]), float(d[2]))),
                        source="oracle.objects")
                opc.set(prop, source="oracle.objects", holder=holder)
            has = bool(opc.relations(PARTNER, "holds", prop))
            if prop in held and not has and PARTNER in opc:
                opc.add(Relation(subject=PARTNER, verb="holds", object=prop),
                        source="oracle.objects")
            elif prop not in held and has:
                for r in opc.relations(PARTNER, "holds", prop):
                    opc.delete(r.name, source="oracle.objects")

    def point_cloud(self, name: str) -> np.ndarray:
        """(N, 3) points of the prop's whole surface at its true pose [m]."""
        from pps_bt.experiments.grasp_trial import true_cloud

        if name not in self.props:
            raise GoalUnavailable(f"no prop {name!r} in this world")
        return true_cloud(self.world, name, self._rng)


class HandOnHeldObject:
    """A :class:`~pps_bt.perception.PerceptionStage`: the partner's perceived hand closing
    on the object the robot holds out (and staying there ``dwell_s``) is the partner
    holding it too.

    The object stage cannot see that: the robot's own hand is masked out of the image
    around the object it grips. So while the robot's agent notes it holds an object
    (``holding``, written by the tree), the object is kept present at the robot's palm
    (the robot knows where its hand is), a partner hand within ``grip_m`` of the palm
    writes ``partner holds <object>``, and the hand leaving beyond ``release_m`` takes it
    back.

    The belief yields to the eyes: once the object stage *sees* the held object (its
    ``visibility`` ``seen`` this frame) more than ``away_m`` from both palms, it has left
    the hand, and it is no longer kept at the palm while the robot still notes it holds
    it (the grip guard of the tree then sees it away from the palm, clears ``holding``
    and picks it up again where it lies). A held object the object tracker forgot (unseen
    in the hand for its ``forget_s``) is written back at the palm: the robot knows it
    holds it.

    Args:
        world: the backend (the robot's hand poses).
        grip_m: hand-to-palm distance that counts as the partner gripping [m] (the
            object's half width and the hand sphere's radius).
        release_m: distance beyond which it no longer does [m].
        away_m: a held object seen further than this from both palms is not in the
            hand [m] (its centre sits 3-6 cm off the palm).
        dwell_s: how long the partner's hand must stay within ``grip_m`` before it
            counts as holding [s] (a hand passing close while it reaches is not a grip;
            the simulated partner waits 3 s for the robot to let go).
    """

    def __init__(self, world: World, grip_m: float = 0.10, release_m: float = 0.16,
                 away_m: float = 0.15, dwell_s: float = 0.5) -> None:
        self.world, self.grip_m, self.release_m = world, grip_m, release_m
        self.away_m, self.dwell_s = away_m, dwell_s
        self.touched_s: float | None = None
        """The last time [s] a partner hand was within ``grip_m`` of the palm holding
        the object (read by :meth:`SkillFactory.grip`)."""
        self._near_since: float | None = None
        self._away: str | None = None
        self._kept: dict[str, Object] = {}
        self._kept_side = "right"

    def process(self, inputs: Any) -> None:
        """Write or remove ``partner holds <object>``."""
        opc = inputs.opc
        if ROBOT not in opc or PARTNER not in opc:
            return
        held = opc.get(ROBOT).properties.get("holding")
        partner = opc.get(PARTNER)
        if not isinstance(held, str) or not isinstance(partner, Agent):
            self._away = None
            self._kept = {o.name: o for o in opc.objects() if o.label}  # what it would hold
            return
        palms = [self.world.hand_pose("right")[:3, 3], self.world.hand_pose("left")[:3, 3]]
        if held not in opc and self._away != held:
            # the tracker forgot it (unseen in the hand too long): the robot still holds it
            kept = self._kept.get(held)
            p = palms[0 if self._kept_side == "right" else 1]
            opc.add(Object(name=held, position=(float(p[0]), float(p[1]), float(p[2])),
                           label=kept.label if kept is not None else held,
                           dimensions=kept.dimensions if kept is not None else None,
                           colour=kept.colour if kept is not None else None),
                    source="perception.hand_on_object")
        if held in opc and self._away != held:  # what the robot holds is where its hand is
            thing = opc.get(held)
            if isinstance(thing, Object) and thing.position is not None:
                p0 = np.asarray(thing.position)
                palm = min(palms, key=lambda p: float(np.linalg.norm(p - p0)))
                if (thing.properties.get("visibility") == "seen"
                        and float(np.linalg.norm(palm - p0)) > self.away_m):
                    self._away = held  # seen elsewhere: out of the hand
                else:
                    opc.set(held, source="perception.hand_on_object", present=True,
                            position=(float(palm[0]), float(palm[1]), float(palm[2])))
                    self._kept_side = ("right" if palm is palms[0] else "left")
        hands = [np.asarray(partner.body_parts[h].position) for h in ("right_hand", "left_hand")
                 if h in partner.body_parts]
        near = min((float(np.linalg.norm(h - p)) for h in hands for p in palms),
                   default=math.inf)
        now = float(self.world.time)
        if near > self.grip_m:
            self._near_since = None
        elif self._near_since is None:
            self._near_since = now
        if self._near_since is not None:
            self.touched_s = now
        gripping = self._near_since is not None and now - self._near_since >= self.dwell_s
        has = opc.relations(PARTNER, "holds", held)
        if gripping and not has and held in opc:
            opc.add(Relation(subject=PARTNER, verb="holds", object=held),
                    source="perception.hand_on_object")
        elif near > self.release_m and has and all(
                r.stamp is not None and r.stamp.source == "perception.hand_on_object"
                for r in has):
            for r in has:
                opc.delete(r.name, source="perception.hand_on_object")


class EyesPerception:
    """The perception node on the left eye: people (the stand-in keypoint detector lifted
    on the depth) and objects (the object stage), written to the OPC."""

    def __init__(self, world: World, opc: OPC, depth: str, seed: int,
                 vision_period_s: float) -> None:
        from pps_bt.experiments.bench_perception import DEPTH_SOURCES, keypoint_truth
        from pps_bt.experiments.perception_objects_eval import object_stage
        from pps_bt.perception import (
            KeypointSkeletons,
            NodeConfig,
            PerceptionNode,
            ProjectedKeypoints,
            SkeletonLifter,
        )

        make, stereo = DEPTH_SOURCES[depth]
        people = KeypointSkeletons(ProjectedKeypoints(
            truth=lambda t: {PARTNER: keypoint_truth(world.human.parts(t))}, seed=seed),
            SkeletonLifter())
        self.node = PerceptionNode(world, opc, people, make(seed), NodeConfig(
            vision_period_s=vision_period_s, right_camera="right_eye" if stereo else None))
        self.stage = object_stage()
        self.node.add_stage(self.stage)
        self.hand_on_object = HandOnHeldObject(world)
        self.node.add_stage(self.hand_on_object)

    def tick(self, now_s: float) -> None:
        """One control period of the node (it runs what is due)."""
        self.node.tick(now_s)

    def point_cloud(self, name: str) -> np.ndarray:
        """The tracked object's latest cloud (root frame [m])."""
        try:
            return np.asarray(self.stage.point_cloud(name), dtype=float)
        except ConfigurationError as error:
            raise GoalUnavailable(f"no cloud of {name!r}: {error}") from error

    def partner_touched(self) -> float | None:
        """When a partner hand was last seen on the object the robot holds [s]."""
        return self.hand_on_object.touched_s

    def viewpoint(self) -> tuple[float, float, float] | None:
        """The left eye's position of the latest frame [m]."""
        last = self.node.last
        if last is None or last.left is None:
            return None
        p = last.left.T_root_camera[:3, 3]
        return float(p[0]), float(p[1]), float(p[2])


# ---------------------------------------------------------------------------- skills
def basket_region() -> Region:
    """The basket on Table 2 as the drop's target: its footprint (1 cm wider) up to 5 cm
    above its rim [m]; the object stage keeps the basket's volume out of the objects, so
    it hides what it holds."""
    (bx, by), (hx, hy, hz) = BASKET["center"], BASKET["half"]
    return Region("basket", (bx, by, TABLE_TOP_Z + hz), (hx + 0.01, hy + 0.01, hz + 0.05),
                  hides_contents=True)


class _Held:
    """What the robot's last grasp or take left in its hand (side, object pose in the
    hand, closure): the goals of offer, release, put back and drop read it."""

    def __init__(self) -> None:
        self.side: Literal["right", "left"] = "right"
        self.T_hand_object: np.ndarray | None = None
        self.closure = 1.0
        self.p_root_from: np.ndarray | None = None


class SkillFactory:
    """Builds the real skills of the two trees over the run's arms and OPC, their goals
    from the OPC (see the module docstring).

    Args:
        arms: ``side -> ReactiveArm``.
        opc: the robot's OPC (perception's).
        clouds: ``object name -> (N, 3) points`` [m] of the object's perceived surface.
        viewpoint: the camera position of those clouds [m], or None.
        partner_hand: the partner's hand the robot gives to.
        partner_touched: when a partner hand was last seen on the held object [s], or
            None (:attr:`HandOnHeldObject.touched_s`); None: never known.
    """

    def __init__(self, arms: Mapping[str, ReactiveArm], opc: OPC,
                 clouds: Callable[[str], np.ndarray],
                 viewpoint: Callable[[], tuple[float, float, float] | None],
                 partner_hand: str = "right_hand",
                 partner_touched: Callable[[], float | None] | None = None) -> None:
        self.arms, self.opc, self.clouds, self.viewpoint = dict(arms), opc, clouds, viewpoint
        self.partner_touched = partner_touched or (lambda: None)
        self.taken_window_s = 2.0
        self.partner_hand = partner_hand
        self.held = _Held()
        self.offer_config = OfferConfig(partner_reach_m=0.8)
        self.away_m = 0.15
        self.slide_curl = 0.08
        self._hold: Any = None
        self._curl0 = 0.0
        self._palm0 = 0.0
        self._grasp: GraspSkill | None = None
        self._take: TakeSkill | None = None

    # -- give ----------------------------------------------------------------------
    def plan(self, inputs: GoalInputs) -> Callable[[], Sequence[Any]]:
        """The Plan job: the object's cloud read now, the superquadric fitted and the
        grasp poses searched in the worker; returns one grasp goal (GoalUnavailable when
        the object has no cloud)."""
        from pps_bt.grasping import fit_superquadric, grasp_candidates

        name = str(inputs.params["object"])
        found = find_object(inputs.opc, name)
        if found is None or found.position is None:
            raise GoalUnavailable(f"no {name} in the OPC")
        points = self.clouds(found.name)
        viewpoint = self.viewpoint()
        self.held.p_root_from = np.asarray(found.position, dtype=float)
        sides = tuple(self.arms)
        target = found.name

        def job() -> Sequence[Any]:
            from pps_bt.errors import PPSBTError

            try:
                fit = fit_superquadric(points, viewpoint=viewpoint)
                grasps = grasp_candidates(fit.superquadric, sides=sides,  # type: ignore[arg-type]
                                          table_z_m=TABLE_TOP_Z)
            except PPSBTError:
                return []
            if not grasps.candidates:
                return []
            return [GraspGoal(target, superquadric=fit.superquadric, table_z_m=TABLE_TOP_Z)]
        return job

    def grasp(self) -> SkillSpec:
        """The grasp, its goal the Plan job's candidate."""
        def make(context: Any) -> GraspSkill:
            self._grasp = GraspSkill(self.arms, self.opc)
            return self._grasp

        def goal(inputs: GoalInputs) -> GraspGoal:
            if not isinstance(inputs.candidate, GraspGoal):
                raise GoalUnavailable("no grasp candidate left")
            return inputs.candidate
        return SkillSpec(make, goal)

    def _latest_hold(self) -> Any:
        """The result of the latest grasp or take that succeeded, or None."""
        done = [s.result for s in (self._grasp, self._take)
                if s is not None and s.result is not None and s.result.ok]
        return max(done, key=lambda r: r.ended_s) if done else None

    def _update_held(self) -> Any:
        """What is in the hand: the outcome of the latest grasp or take that succeeded
        (returned: that result, or None)."""
        hold = self._latest_hold()
        if hold is None:
            return None
        out = hold.value
        if out is not None and out.side is not None:
            self.held.side = out.side
            self.held.T_hand_object = out.T_hand_object
            self.held.closure = float(out.closure)
        return hold

    def grip(self, inputs: GoalInputs) -> str | None:
        """The trees' grip test (:data:`~pps_bt.behaviors.grip.GripCheck`): None while
        the hand of the latest grasp or take holds the task's object, else why not.

        The hand's sense decides first: fingers that curl on to what an empty hand
        reaches at the grip's closure, with no palm pressure, hold nothing
        (:func:`~pps_bt.skills.handover.grips`). Perception second: the object seen this
        frame more than :attr:`HandOnHeldObject.away_m` from the palm. A partner who
        holds the object (the OPC says so) is no loss: the release follows; nor is a
        grip lost within ``taken_window_s`` (2 s) of a partner hand seen on the object:
        the partner pulled it out of the hand (:data:`~pps_bt.behaviors.grip.TAKEN`).
        """
        name = str(inputs.params["object"])
        if opc_holds(self.opc, PARTNER, name):
            return None
        hold = self._update_held()
        side = self.held.side
        arm = self.arms[side]
        backend = arm.backend
        sense = HandSense(side=side)
        T_root_hand = np.asarray(arm.hand_pose, dtype=float)
        feel = sense.feel(T_root_hand, backend.link_poses(), backend.skin_pressures())
        if hold is not self._hold:  # a new grip: what the fingers felt when it closed
            self._hold = hold
            curl = getattr(hold.value, "curl", None) if hold is not None else None
            self._curl0 = float(curl) if curl is not None else feel.curl
            self._palm0 = feel.palm_pressure
        rise = feel.curl - self._curl0
        # the fingers curling on past where they stopped on the object, the palm no
        # longer pressed: the object slid out (an empty hand at the grip's closure curls
        # 0.1-0.2 short of the empty-hand table, so the table alone misses it)
        slid = rise > self.slide_curl + 0.04 or (
            rise > self.slide_curl and self._palm0 >= 0.2 and feel.palm_pressure < 0.05)
        if slid or not grips(feel, sense, self.held.closure):
            touched = self.partner_touched()
            if touched is not None and float(backend.time) - touched <= self.taken_window_s:
                return TAKEN  # the partner's hand was on it as it left the robot's
            return (f"the {side} hand feels nothing: finger curl {feel.curl:.2f} (held at "
                    f"{self._curl0:.2f}), palm {feel.palm_pressure:.2f}")
        found = find_object(self.opc, name)
        if (found is not None and found.position is not None
                and found.properties.get("visibility") == "seen"):
            d = float(np.linalg.norm(np.asarray(found.position) - T_root_hand[:3, 3]))
            if d > self.away_m:
                return f"the {name} is seen {d:.2f} m from the {side} hand"
        return None

    def offer(self) -> SkillSpec:
        """The offer at the partner's hand."""
        def goal(inputs: GoalInputs) -> OfferGoal:
            self._update_held()
            # the grip's closure: the offer tells an object that slipped out on the way
            # from a held one (an empty hand at a 0.5 closure curls short of fully closed)
            return OfferGoal(self.held.side, str(inputs.params["object"]), PARTNER,
                             self.partner_hand, T_hand_object=self.held.T_hand_object,
                             closure=self.held.closure)
        return SkillSpec(lambda ctx: OfferSkill(self.arms, self.opc, self.offer_config), goal)

    def release(self) -> SkillSpec:
        """Open the hand once the partner holds the object."""
        def goal(inputs: GoalInputs) -> ReleaseGoal:
            return ReleaseGoal(self.held.side, str(inputs.params["object"]), PARTNER,
                               closure=self.held.closure)
        return SkillSpec(lambda ctx: ReleaseSkill(self.arms, self.opc), goal)

    def put_back(self) -> SkillSpec:
        """Put the object back where it was grasped."""
        def goal(inputs: GoalInputs) -> PlaceGoal:
            self._update_held()
            if self.held.p_root_from is None:
                raise GoalUnavailable("where the object came from is not known")
            return PlaceGoal(self.held.side, self.held.p_root_from + (0.0, 0.0, 0.004),
                             self.held.T_hand_object, str(inputs.params["object"]))
        return SkillSpec(lambda ctx: PlaceSkill(self.arms, self.opc), goal)

    def give_skills(self) -> GiveSkills:
        """The robot → human tree's skills."""
        return GiveSkills(self.plan, self.grasp(), self.offer(), self.release(),
                          self.put_back(), grip=self.grip)

    # -- receive -------------------------------------------------------------------
    def take(self) -> SkillSpec:
        """Take the object from the partner's hand."""
        def make(context: Any) -> TakeSkill:
            self._take = TakeSkill(self.arms, self.opc)
            return self._take

        def goal(inputs: GoalInputs) -> TakeGoal:
            # the right arm (it has the torso) takes: the basket the drop goes to is on
            # the robot's right, out of the left arm's reach
            return TakeGoal(str(inputs.params["object"]), PARTNER, side="right")
        return SkillSpec(make, goal)

    def drop(self) -> SkillSpec:
        """Put the held object in the basket."""
        def goal(inputs: GoalInputs) -> PlaceGoal:
            self._update_held()
            name = str(inputs.params["object"])
            (bx, by), (_, _, hz) = BASKET["center"], BASKET["half"]
            height = float(PROPS[name].dimensions[2]) if name in PROPS else 0.06
            spot = np.array([bx, by, TABLE_TOP_Z + 0.01 + height / 2])
            return PlaceGoal(self.held.side, spot, self.held.T_hand_object, name,
                             above_m=2 * hz + 0.04)
        return SkillSpec(lambda ctx: PlaceSkill(self.arms, self.opc), goal)

    def receive_skills(self) -> ReceiveSkills:
        """The human → robot tree's skills: the drop judged by perception (the basket
        region), picked up from where it landed and dropped again."""
        return ReceiveSkills(self.take(), self.drop(), target=basket_region(),
                             grip=self.grip, plan=self.plan, grasp=self.grasp())


# ---------------------------------------------------------------------------- dialogue
@dataclass
class _Task:
    tree: str
    object: str
    line: str


class _Dialogue:
    """Turns each partner line heard into what the robot does (see the module docstring).

    It reads the lines the runtime heard (``context.heard``), in order, once each: during
    a run from a reactive callback (every control period), between runs directly.
    """

    def __init__(self, run: HandoverRun) -> None:
        self.run = run
        self.vocabulary = Vocabulary.from_opc(run.opc)
        self.parser = IntentParser(self.vocabulary)
        self.handled = 0
        self.robot_lines = 0
        self.pending: _Task | None = None
        self.running: _Task | None = None
        self.last_activity_s = 0.0
        self.intents: list[tuple[float, str, str, str, str]] = []
        self.stop_heard_s: float | None = None

    def say(self, text: str) -> None:
        self.run.runtime.context.say(text)
        self.last_activity_s = self.run.world.time

    def step(self, obs: Observation | None = None) -> None:
        """Handle every line heard and not handled yet."""
        context = self.run.runtime.context
        said = context.transcript
        while self.robot_lines < len(said):
            _, who, text = said[self.robot_lines]
            self.robot_lines += 1
            if (who == "robot" and "show it to me" in text.lower()
                    and self.run.partner.state in ("rest", "keeping")):
                self.run.partner.give()  # the partner holds it up to be seen
        heard = context.heard
        while self.handled < len(heard):
            line = heard[self.handled]
            self.handled += 1
            self.handle(line.text, line.time_s)

    def handle(self, text: str, time_s: float) -> None:
        """One partner line: parse it, answer it, act on it."""
        run = self.run
        self.last_activity_s = run.world.time
        intent: Intent = self.parser.parse(text)
        kind = intent.kind
        if kind == "stop":
            self.intents.append((time_s, text, kind, str(intent.object), "stop"))
            self.stop_heard_s = time_s if self.stop_heard_s is None else self.stop_heard_s
            run.runtime.stop(f'partner said "{text}"')
            run.partner.idle()
            self.say(respond(run.opc, intent, self.vocabulary).text)
            run.conversation.event("stop", run.world.time)
            return
        if self.running is not None:
            task = self.running
            if kind == "take" and task.tree == "receive":
                run.partner.give()
                action = "partner gives"
                self.say(respond(run.opc, intent, self.vocabulary).text)
            elif kind in ("greet", "unknown"):  # answered, a refusal never acts
                action = "reply"
                self.say(respond(run.opc, intent, self.vocabulary).text)
            else:
                action = "busy"
                self.say(f"One thing at a time, please: I am busy with the "
                         f"{task.object.upper()}.")
            self.intents.append((time_s, text, kind, str(intent.object), action))
            return
        answer = respond(run.opc, intent, self.vocabulary)
        action = answer.action or "reply"
        if answer.action == "give" and intent.object is not None:
            self.pending = _Task("give", intent.object, text)
        elif answer.action == "receive_and_drop" and intent.object is not None:
            self.pending = _Task("receive", intent.object, text)
        elif (kind == "put_in_basket" and intent.object is not None
              and find_object(run.opc, intent.object) is None):
            # a known object the robot has not seen: the partner asking has it; the
            # receive tree asks to be shown it ("Please show it to me")
            action = "receive_and_drop (look for it)"
            self.pending = _Task("receive", intent.object, text)
        elif answer.action == "label" and intent.object is not None:
            self.parser = self.parser.with_names([intent.object])
            self.vocabulary = self.parser.vocabulary
            self.say(answer.text)
        elif answer.action in (None, "stop", "label"):
            self.say(answer.text)
        else:
            action = f"{answer.action} (not in the sim yet)"
            self.say("Sorry, I cannot do that yet.")
        self.intents.append((time_s, text, kind, str(intent.object), action))

    def finished(self, now: float, settle_s: float) -> bool:
        """Every partner line said, nothing to do, and quiet for ``settle_s`` [s]."""
        player = self.run.conversation.player
        return (player is not None and player.finished and self.pending is None
                and self.handled == len(self.run.runtime.context.heard)
                and now - self.last_activity_s >= settle_s - 1e-9)


class _Idle(ContextBehaviour):
    """The tree between tasks: RUNNING until a task is asked for or the dialogue is over."""

    def __init__(self, dialogue: _Dialogue, settle_s: float) -> None:
        super().__init__("Listen")
        self.dialogue, self.settle_s = dialogue, settle_s

    def update(self) -> Status:
        """SUCCESS once there is something to do or nothing more will come."""
        d = self.dialogue
        if d.pending is not None:
            self.feedback_message = f"asked to {d.pending.tree} the {d.pending.object}"
            return Status.SUCCESS
        if d.finished(self.context.now, self.settle_s):
            self.feedback_message = "the dialogue is over"
            return Status.SUCCESS
        self.feedback_message = "listening"
        return Status.RUNNING


class _SubTasks:
    """Follows the sub-task nodes of a tree after every tick: their start and end times,
    and the dialogue events (``give.success``) as they finish."""

    def __init__(self, names: Sequence[str], emit: Callable[[str, float], None],
                 clock: Callable[[], float],
                 on_start: Callable[[str], None] | None = None) -> None:
        self.names, self.emit, self.clock, self.on_start = tuple(names), emit, clock, on_start
        self.start: dict[str, float] = {}
        self.end: dict[str, float] = {}
        self.outcome: dict[str, str] = {}
        self.message: dict[str, str] = {}
        self._last: dict[str, str] = {}

    def __call__(self, tree: py_trees.trees.BehaviourTree) -> None:
        now = self.clock()
        for node in tree.root.iterate():
            if node.name not in self.names:
                continue
            status = node.status.name
            if status == self._last.get(node.name):
                continue
            self._last[node.name] = status
            if status == "RUNNING" or (status in ("SUCCESS", "FAILURE")
                                       and node.name not in self.start):
                if node.name not in self.start and self.on_start is not None:
                    self.on_start(node.name)
                self.start.setdefault(node.name, now)
            if status in ("SUCCESS", "FAILURE"):
                self.end[node.name] = now
                self.outcome[node.name] = status
                self.message[node.name] = node.feedback_message
                self.emit(f"{node.name.lower()}.{status.lower()}", now)

    def records(self, end_s: float, interrupted: bool) -> tuple[SubTaskRecord, ...]:
        out = []
        for name in self.names:
            if name in self.outcome and not (interrupted and self._last.get(name) == "INVALID"
                                             and name not in self.end):
                out.append(SubTaskRecord(name, self.outcome[name], self.start[name],
                                         self.end[name], self.message.get(name, "")))
            elif name in self.start:
                out.append(SubTaskRecord(name, "INTERRUPTED", self.start[name], end_s, ""))
            else:
                out.append(SubTaskRecord(name, "not run", math.nan, math.nan, ""))
        return tuple(out)


# ---------------------------------------------------------------------------- recording
_HUMAN_PARTS = ("head", "right_hand", "left_hand")
_ROBOT_PARTS = ("right_hand", "right_forearm", "left_hand", "left_forearm")


class _Recorder:
    """Every control period: the geometry distances, PPS activations, touch and hand
    errors of :class:`Timeline`, the robot-partner contacts, and the video frames."""

    def __init__(self, run: HandoverRun, writer: Any = None, fps: float = 0.0) -> None:
        import mujoco

        from pps_bt.experiments.control import robot_geoms

        self.run = run
        w = run.world
        m = w.model
        self.model, self.data = m, w.data
        self.timeline = Timeline(
            dist_m={f"{r}/{h}": [] for r in _ROBOT_PARTS for h in _HUMAN_PARTS},
            activation={r: [] for r in _ROBOT_PARTS}, touch={r: [] for r in _ROBOT_PARTS},
            ee_error_m={"right": [], "left": []}, goal_error_m={"right": [], "left": []})
        self.hand_p: dict[Literal["right", "left"], list[np.ndarray]] = {"right": [],
                                                                         "left": []}

        def gid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name))

        def bid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name))

        self.human = {h: gid(f"human_{h}") for h in _HUMAN_PARTS}
        self.human_bodies = {int(m.geom_bodyid[g]) for g in range(m.ngeom)
                             if (m.geom(g).name or "").startswith("human_")}
        self.head_body = int(m.geom_bodyid[self.human["head"]])
        fingers = ("index", "middle", "ring", "little", "thumb")
        parts: dict[str, set[int]] = {}
        for side in ("right", "left"):
            s = side[0]
            hand = {bid(f"icub/{s}_hand"), bid(f"icub/{s}_hand_dh")} | {
                bid(f"icub/{s}_{f}_{k}") for f in fingers for k in range(3)}
            parts[f"{side}_hand"] = hand - {-1}
            parts[f"{side}_forearm"] = {bid(f"icub/{s}_forearm"), bid(f"icub/{s}_wrist_1")}
        self.robot_part_geoms = {p: tuple(g for g in range(m.ngeom)
                                          if int(m.geom_bodyid[g]) in bodies)
                                 for p, bodies in parts.items()}
        self.robot_all = tuple(sorted(set(robot_geoms(m, "right")) | set(robot_geoms(m, "left"))))
        self.robot_bodies = {int(m.geom_bodyid[g]) for g in self.robot_all}
        self.head_contacts = 0
        self.partner_contacts = 0
        self.writer, self.fps = writer, fps
        self._next_frame = 0.0

    def _distance(self, human_geom: int, geoms: tuple[int, ...]) -> float:
        from pps_bt.experiments.control import min_geom_distance

        return min_geom_distance(self.model, self.data, human_geom, geoms, 1.0)[0]

    def step(self, obs: Observation) -> None:
        """Record one period (the state the controller just saw)."""
        run, tl = self.run, self.timeline
        tl.t.append(float(obs.time))
        for r in _ROBOT_PARTS:
            for h in _HUMAN_PARTS:
                tl.dist_m[f"{r}/{h}"].append(self._distance(self.human[h],
                                                            self.robot_part_geoms[r]))
        tl.head_m.append(self._distance(self.human["head"], self.robot_all))
        poses = run.world.link_poses()
        try:
            stimuli = run.stimuli()
        except Exception:  # noqa: BLE001 - a half-written entity: no stimuli this period
            stimuli = ()
        for side, arm in run.arms.items():
            state = arm.pps.evaluate(poses, stimuli)
            for part in ("hand", "forearm"):
                act = state.activation_of(side, part)  # type: ignore[arg-type]
                if part == "hand":
                    act = max(act, state.activation_of(side, "fingertips"))  # type: ignore[arg-type]
                tl.activation[f"{side}_{part}"].append(float(act))
            st = arm.state
            tl.ee_error_m[side].append(float(st.tracking_error_m) if st else math.nan)
            tl.goal_error_m[side].append(float(st.goal_error_m) if st else math.nan)
            self.hand_p[arm.side].append(np.asarray(run.world.hand_pose(arm.side)[:3, 3]).copy())
        skin = obs.skin
        for side in ("right", "left"):
            s = side[0]
            tl.touch[f"{side}_hand"].append(max(
                (v for k, v in skin.items() if k.startswith(f"{s}_palm")), default=0.0))
            tl.touch[f"{side}_forearm"].append(max(
                (v for k, v in skin.items() if k.startswith(f"{s}_forearm")), default=0.0))
        n, head = 0, False
        gb = self.model.geom_bodyid
        for c in self.data.contact[: self.data.ncon]:
            a, b = int(gb[c.geom1]), int(gb[c.geom2])
            if (a in self.robot_bodies and b in self.human_bodies) or \
                    (b in self.robot_bodies and a in self.human_bodies):
                n += 1
                head = head or self.head_body in (a, b)
        tl.contacts.append(n)
        self.partner_contacts += int(n > 0)
        self.head_contacts += int(head)
        if self.writer is not None and obs.time + 1e-9 >= self._next_frame:
            width, height = run.settings.video_size
            self.writer.append_data(run.world.render("overview", width, height))
            self._next_frame += 1.0 / self.fps


# ---------------------------------------------------------------------------- the run
LEG_PARTS: frozenset[str] = frozenset({"left_hip", "right_hip", "left_knee", "right_knee",
                                       "left_ankle", "right_ankle"})
"""Body parts left out of the arms' PPS: a seated partner's legs are under Table 2,
behind its top, where the arm cannot go; their receptive-field activation (a knee 20 cm
below a fingertip reaching over the table) would only hold a grasp back."""


def arm_stimuli(opc: OPC) -> Callable[[], Sequence[Any]]:
    """The stimuli of the arms' PPS each period: the OPC's people (legs left out, see
    :data:`LEG_PARTS`; agents without a valence at 0) and present objects."""
    from pps_bt.pps import stimuli_from_opc

    def stimuli() -> Sequence[Any]:
        return [s for s in stimuli_from_opc(opc, default_agent_valence=0.0)
                if s.name.rsplit("/", 1)[-1] not in LEG_PARTS]
    return stimuli


def _no_viewpoint() -> tuple[float, float, float] | None:
    return None


class HandoverRun:
    """One dialogue in the sim (see the module docstring).

    Args:
        script: the dialogue.
        settings: seed, perception, limits, video.
        video_path: where the overview video goes (used when ``settings.video_fps`` > 0).
    """

    def __init__(self, script: DialogueScript, settings: RunSettings | None = None,
                 video_path: Path | None = None) -> None:
        self.script = script
        self.settings = cfg = settings or RunSettings()
        props = [o.name for o in script.world if o.name in PROPS]
        held = [o.name for o in script.world if o.name in PROPS and o.holder == PARTNER]
        self.props = tuple(props)
        self.trial = PartnerTrial.sample(cfg.seed)
        self.world = World(self.trial.world_config(
            seed=cfg.seed, props=self.props, partner_holds=held[0] if held else None))
        self.world.reset(cfg.seed)
        w = self.world
        self.opc = OPC(clock=lambda: float(w.time))
        self.opc.add(Agent(name=ROBOT), source="robot")
        plan = self.trial.plan if cfg.interference else InterferencePlan()
        self.partner = PartnerBehaviour(w, plan=plan)
        self.partner.look_at_robot_hand()
        self.perception: OracleObjects | EyesPerception
        if cfg.perception == "oracle":
            self.perception = OracleObjects(w, self.opc, self.props)
            viewpoint: Callable[[], tuple[float, float, float] | None] = _no_viewpoint
        else:
            eyes = EyesPerception(w, self.opc, cfg.perception, cfg.seed, cfg.vision_period_s)
            self.perception = eyes
            viewpoint = eyes.viewpoint
        self.stimuli = shared_stimuli(arm_stimuli(self.opc), self.opc)  # both arms, once
        # the robot as the arms, skills and trees drive it: recorded by attach_recorder
        self.backend = b = RecordingBackend(w)
        self.arms: dict[str, ReactiveArm] = {
            "right": ReactiveArm(b, ArmConfig(side="right"), stimuli=self.stimuli),
            "left": ReactiveArm(b, ArmConfig(side="left", with_torso=False),
                                stimuli=self.stimuli)}
        touched = (self.perception.partner_touched
                   if isinstance(self.perception, EyesPerception) else None)
        self.factory = SkillFactory(self.arms, self.opc, self.perception.point_cloud, viewpoint,
                                    partner_touched=touched)
        self.conversation = Conversation(DialoguePlayer(script))
        self.runtime = Runtime(b, self.opc, speech=self.conversation)
        self.runtime.add_perception(self.perception.tick, name="perception")
        for side, arm in self.arms.items():
            self.runtime.add_arm(arm, name=f"{side} arm")
        self.runtime.add_reactive(lambda obs: self.partner.step(), name="partner")
        self.dialogue = _Dialogue(self)
        self.runtime.add_reactive(self.dialogue.step, name="dialogue")
        self._writer: Any = None
        if cfg.video_fps > 0 and video_path is not None:
            import imageio.v2 as imageio

            video_path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = imageio.get_writer(video_path, fps=cfg.video_fps,
                                              macro_block_size=1)
        self.recorder = _Recorder(self, self._writer, cfg.video_fps) if cfg.record else None
        if self.recorder is not None:
            self.runtime.add_reactive(self.recorder.step, name="recorder")
        self.trees: list[tuple[str, Behaviour]] = []
        self.tasks: list[TaskRecord] = []
        self._tick_costs: list[float] = []
        self.stopped_s: float | None = None
        w.set_gaze(TABLE_GAZE)
        # the run's bag, runs/<dialogue>/bag (pps_bt.bags; registered last, it sees each period)
        self.bag = attach_recorder(self, video_path.parent / "bag") if video_path else None

    def _tree(self, task: _Task) -> tuple[Behaviour, tuple[str, ...]]:
        if task.tree == "give":
            cfg = HandoverConfig(give_hand=self.factory.partner_hand, reach=_GIVE_REACH,
                                 search_gaze=TABLE_GAZE)
            return give_tree(self.factory.give_skills(), cfg), GIVE_SUBTASKS
        # looked for 1 s before asking to be shown it: the answer is due within 3 s
        cfg = HandoverConfig(find_timeout_s=1.0, search_gaze=TABLE_GAZE)
        return receive_tree(self.factory.receive_skills(), cfg), RECEIVE_SUBTASKS

    def _subtask_started(self, name: str) -> None:
        """The partner's side of a sub-task: once the robot sets out to give (the object
        in its hand), the partner waits to take what it holds out. The eyes go to the
        partner's hands when the robot gives and when it looks for what the partner
        holds (from Table 2 they see neither the lap nor the handover point)."""
        if name == "Give":
            self.partner.take()
        if name in ("Give", "Recognise") and self.settings.perception != "oracle":
            self.backend.set_gaze(GIVE_GAZE)  # the eyes on the partner's hands

    def _run_task(self, task: _Task, time_limit_s: float) -> TaskRecord:
        set_task(object=task.object)
        root, names = self._tree(task)
        bt = py_trees.trees.BehaviourTree(root)
        follow = _SubTasks(names, self.conversation.event, lambda: float(self.world.time),
                           self._subtask_started)
        bt.add_post_tick_handler(follow)
        if self.bag is not None:
            bt.add_post_tick_handler(self.bag.on_tick)
        self.dialogue.running = task
        t0 = float(self.world.time)
        try:
            result = self.runtime.run(bt, time_limit_s=time_limit_s)
        finally:
            self.dialogue.running = None
        self._tick_costs.extend(c for _, c in result.tick_record)
        if result.outcome == "stopped" and self.stopped_s is None:
            self.stopped_s = self.runtime.stopped_at_s
        self.trees.append((task.tree, root))
        interrupted = result.outcome in ("stopped", "time_limit")
        rec = TaskRecord(task.tree, task.object, task.line, result.outcome, result.message,
                         t0, result.end_s, follow.records(result.end_s, interrupted),
                         ascii_tree(root), result.tick_stats.p50_s, result.tick_stats.p99_s)
        self.tasks.append(rec)
        self.dialogue.last_activity_s = float(self.world.time)
        return rec

    def run(self) -> HandoverReport:
        """Play the dialogue to its end (or the time limit) and judge it."""
        cfg, w = self.settings, self.world
        wall0 = _time.perf_counter()
        end = float(w.time) + cfg.time_limit_s
        idle = _Idle(self.dialogue, cfg.settle_s)
        try:
            while float(w.time) < end - 1e-9:
                if self.dialogue.pending is not None:
                    task, self.dialogue.pending = self.dialogue.pending, None
                    self._run_task(task, min(cfg.task_limit_s, end - float(w.time)))
                    self.dialogue.step()
                    continue
                if self.dialogue.finished(float(w.time), cfg.settle_s):
                    break
                self.runtime.run(idle, time_limit_s=end - float(w.time))
                self.dialogue.step()
        finally:
            if self._writer is not None:
                self._writer.close()
            if self.bag is not None:
                self.bag.close()
        return self._report(_time.perf_counter() - wall0)

    # -- the report ----------------------------------------------------------------
    def places(self) -> dict[str, str]:
        """Object -> where it is now, by the ground truth."""
        return {p: true_place(self.world, p) for p in self.props}

    def _stop_figures(self) -> dict[str, float]:
        heard = self.dialogue.stop_heard_s
        stopped = self.stopped_s
        rec = self.recorder
        if heard is None or stopped is None or rec is None:
            return {}
        t = np.asarray(rec.timeline.t)
        k0 = int(np.searchsorted(t, stopped))
        k1 = int(np.searchsorted(t, stopped + 0.5))
        out = {"said_s": heard, "stopped_s": stopped, "said_to_halt_s": stopped - heard}
        if k0 < len(t):
            k1 = min(k1, len(t) - 1)
            out["hand_drift_0_5s_m"] = max(
                float(np.linalg.norm(p[k1] - p[k0])) for p in rec.hand_p.values())
            if k0 > 0:
                dt = float(t[k0] - t[k0 - 1]) or 1.0
                out["hand_speed_at_stop_m_s"] = max(
                    float(np.linalg.norm(p[k0] - p[k0 - 1])) / dt for p in rec.hand_p.values())
        return out

    def _report(self, wall_s: float) -> HandoverReport:
        places = self.places()
        player = self.conversation.player
        assert player is not None
        verdict: DialogueVerdict = player.verdict(places)
        transcript = tuple((u.time_s, u.speaker, u.text) for u in self.conversation.transcript())
        rec = self.recorder
        if rec is not None and rec.timeline.head_m:
            k = int(np.argmin(rec.timeline.head_m))
            closest, at = float(rec.timeline.head_m[k]), float(rec.timeline.t[k])
            fore = [x for p in ("right_forearm", "left_forearm") for x in rec.timeline.touch[p]]
            max_fore = max(fore, default=0.0)
        else:
            closest, at, max_fore = math.nan, math.nan, math.nan
        costs = np.asarray(self._tick_costs)
        report = self.partner.report()
        events = tuple((e.time_s, e.kind, e.prop or "", e.detail) for e in report.events)
        plan = self.trial.plan if self.settings.interference else InterferencePlan()
        inter = ", ".join(f"{i.kind} at {i.at_s:.1f} s for {i.hold_s:.1f} s"
                          for i in plan.interferences) or "none"
        return HandoverReport(
            dialogue=self.script.name, seed=self.settings.seed,
            perception=self.settings.perception, transcript=transcript,
            tasks=tuple(self.tasks), intents=tuple(self.dialogue.intents),
            verdict_passed=verdict.passed, verdict_summary=verdict.summary(),
            verdict_failures=tuple(f"{c.name}: {c.detail}" for c in verdict.failures()),
            places=places, closest_head_m=closest, closest_head_at_s=at,
            head_contacts=rec.head_contacts if rec else 0,
            partner_contacts=rec.partner_contacts if rec else 0,
            max_forearm_pressure=float(max_fore),
            tick_p50_s=float(np.percentile(costs, 50)) if costs.size else math.nan,
            tick_p99_s=float(np.percentile(costs, 99)) if costs.size else math.nan,
            stop=self._stop_figures(), partner_events=events,
            partner_height_m=float(self.world.human.height), interference=inter,
            sim_s=float(self.world.time), wall_s=wall_s)

    def close(self) -> None:
        """Stop the worker threads and free the world."""
        self.runtime.close()
        self.world.close()
        self.opc.close()
