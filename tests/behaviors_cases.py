"""Scripted worlds for the behaviour tests: an OPC on a scripted backend's clock, a
partner, props, and the skills of both handover trees as scripted skills."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pps_bt.behaviors import (
    GiveSkills,
    GoalInputs,
    GoalUnavailable,
    ReceiveSkills,
    Runtime,
    SkillSpec,
    TaskContext,
    clear_task,
    find_object,
    set_task,
)
from pps_bt.behaviors.testing import Outcome, ScriptedBackend, ScriptedSkill
from pps_bt.knowledge import OPC, Agent, BodyPart, Object, Relation
from pps_bt.skills.skill import FailureReason

IN_REACH = (-0.35, 0.10, 0.15)    # a partner hand the robot can meet [m, root frame]
AWAY = (-1.20, 0.40, 0.10)        # a partner hand out of reach


def add_partner(opc: OPC, right: tuple[float, float, float] = IN_REACH,
                left: tuple[float, float, float] = (-0.9, -0.3, 0.1)) -> None:
    opc.add(Agent(name="partner", body_parts={
        "head": BodyPart((-1.0, 0.0, 0.5), 0.9), "right_hand": BodyPart(right, 0.9),
        "left_hand": BodyPart(left, 0.9)}, properties={"valence": 0.0}),
        source="perception.skeleton")


def move_hand(opc: OPC, hand: str, p: tuple[float, float, float]) -> None:
    agent = opc.get("partner")
    assert isinstance(agent, Agent)
    parts = dict(agent.body_parts)
    parts[hand] = BodyPart(p, 0.9)
    opc.set("partner", source="perception.skeleton", body_parts=parts)


def holds(opc: OPC, who: str, obj: str) -> None:
    for r in opc.relations():
        if r.verb == "holds" and r.object == obj:
            opc.delete(r.name)
    opc.add(Relation(subject=who, verb="holds", object=obj), source="test")


def release(opc: OPC, obj: str) -> None:
    for r in opc.relations():
        if r.verb == "holds" and r.object == obj:
            opc.delete(r.name)


@dataclass
class Scripted:
    """One scripted world: backend, OPC, runtime and the scripted skills by name."""

    backend: ScriptedBackend
    opc: OPC
    runtime: Runtime
    skills: dict[str, ScriptedSkill] = field(default_factory=dict)
    events: list[tuple[float, Callable[[], None]]] = field(default_factory=list)
    plans: list[float] = field(default_factory=list)

    @property
    def context(self) -> TaskContext:
        return self.runtime.context

    def at(self, time_s: float, action: Callable[[], None]) -> None:
        """Run ``action`` in the first period at or after ``time_s``."""
        self.events.append((time_s, action))
        self.events.sort(key=lambda e: e[0])

    def spec(self, name: str, outcomes: list[Outcome],
             goal: Callable[[GoalInputs], Any] | None = None) -> SkillSpec:
        skill = ScriptedSkill(name, outcomes)
        self.skills[name] = skill
        return SkillSpec(make=lambda ctx: skill, goal=goal or (lambda inputs: inputs.params))


def scripted(speech: Any = None, threads: int = 0) -> Scripted:
    clear_task()
    backend = ScriptedBackend()
    opc = OPC(clock=lambda: backend.time)
    opc.add(Agent(name="icub"), source="test")
    runtime = Runtime(backend, opc, speech=speech, worker_threads=threads)
    world = Scripted(backend, opc, runtime)

    def before_step(b: ScriptedBackend) -> None:
        while world.events and world.events[0][0] <= b.time + 1e-9:
            world.events.pop(0)[1]()

    backend.before_step = before_step
    return world


def object_goal(inputs: GoalInputs) -> tuple[float, ...]:
    found = find_object(inputs.opc, inputs.params["object"])
    if found is None or found.position is None:
        raise GoalUnavailable(f"no {inputs.params['object']} in the OPC")
    return found.position


def give_world(grasp: list[Outcome] | None = None, offer: list[Outcome] | None = None,
               partner_takes_after_s: float | None = 1.0, octopus: bool = True,
               speech: Any = None, n_candidates: int = 3,
               threads: int = 0) -> tuple[Scripted, GiveSkills]:
    """The robot → human world: an octopus on the robot's table, a partner in reach who
    takes the offered object ``partner_takes_after_s`` after the offer (None: never)."""
    w = scripted(speech, threads)
    set_task(object="octopus")
    if octopus:
        w.opc.add(Object(name="octopus", position=(-0.30, -0.20, 0.02), area="robot",
                         valence=0.0), source="perception.objects")
    add_partner(w.opc)

    def plan(inputs: GoalInputs) -> Callable[[], list[str]]:
        w.plans.append(inputs.time_s)
        return lambda: [f"candidate {k}" for k in range(n_candidates)]

    def grasped(goal: Any) -> None:
        holds(w.opc, "icub", "octopus")

    def offered(goal: Any) -> None:
        if partner_takes_after_s is not None:
            w.at(w.backend.time + partner_takes_after_s, lambda: holds(w.opc, "partner", "octopus"))

    def released(goal: Any) -> None:
        assert any(r.subject == "partner" and r.object == "octopus" for r in w.opc.relations())

    skills = GiveSkills(
        plan=plan,
        grasp=w.spec("grasp", grasp or [Outcome(5, effect=grasped)],
                     goal=lambda inputs: inputs.candidate),
        offer=w.spec("offer", offer or [Outcome(10, effect=offered)]),
        release=w.spec("release", [Outcome(2, effect=released)]),
        put_back=w.spec("put_back", [Outcome(5, effect=lambda g: release(w.opc, "octopus"))]),
    )
    return w, skills


def receive_world(partner_shows_at_s: float | None = 0.0, take: list[Outcome] | None = None,
                  speech: Any = None) -> tuple[Scripted, ReceiveSkills]:
    """The human → robot world: the partner holds the duck in the right hand (from
    ``partner_shows_at_s``; None: never)."""
    w = scripted(speech)
    set_task(object="duck")
    add_partner(w.opc)

    def show() -> None:
        w.opc.add(Object(name="duck", position=(-0.36, 0.11, 0.17), area="human"),
                  source="perception.objects")
        holds(w.opc, "partner", "duck")

    if partner_shows_at_s is not None:
        if partner_shows_at_s <= 0:
            show()
        else:
            w.at(partner_shows_at_s, show)

    def taken(goal: Any) -> None:
        holds(w.opc, "icub", "duck")

    skills = ReceiveSkills(
        take=w.spec("take", take or [Outcome(10, effect=taken)], goal=object_goal),
        drop=w.spec("drop", [Outcome(10, effect=lambda g: release(w.opc, "duck"))]),
    )
    return w, skills


class Clock:
    """A settable simulated clock [s]."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@dataclass
class Manual:
    """A task context on a hand-driven clock: tick a behaviour, step the skills, advance."""

    clock: Clock
    opc: OPC
    context: TaskContext

    def period(self, dt: float = 0.02) -> None:
        """One control period: step the active skills, advance the clock."""
        from pps_bt.skills.skill import Observation
        self.context.skills.step(Observation(time=self.clock.t, q={}))
        self.clock.t = round(self.clock.t + dt, 9)


def manual(speech: Any = None, gaze: Any = None) -> Manual:
    clear_task()
    clock = Clock()
    opc = OPC(clock=clock)
    opc.add(Agent(name="icub"), source="test")
    context = TaskContext(opc=opc, clock=clock, speech=speech, gaze=gaze)
    return Manual(clock, opc, context)


def setup_all(node: Any, m: Manual) -> Any:
    """``setup(context=...)`` on every node of a subtree (as ``tree.setup`` does)."""
    for n in node.iterate():
        n.setup(context=m.context)
    return node


def tick(node: Any) -> str:
    """Tick once; the status's name."""
    node.tick_once()
    return str(node.status.name)


__all__ = ["AWAY", "IN_REACH", "Clock", "FailureReason", "Manual", "Outcome", "ScriptedSkill",
           "add_partner", "give_world", "holds", "manual", "move_hand", "receive_world",
           "release", "scripted", "setup_all", "tick"]
