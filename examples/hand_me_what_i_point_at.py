"""A task a user wrote: hand me whatever I point at.

The partner points at an object on the robot's table; the object nearest to the pointing
ray (elbow → hand, from the skeleton perception writes into the OPC) becomes the task's
object, and the robot → human handover tree of §4.3.2 (``give_tree``) does the rest. Run
it with scripted skills::

    .venv/bin/python examples/hand_me_what_i_point_at.py
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import py_trees

from pps_bt.behaviors import (
    ContextBehaviour,
    GiveSkills,
    HandoverConfig,
    RunResult,
    Runtime,
    Say,
    SkillSpec,
    give_tree,
    guarded_by_stop,
    set_task,
    wait_until,
)
from pps_bt.behaviors.conditions import partner
from pps_bt.behaviors.testing import Outcome, ScriptedBackend, ScriptedSkill
from pps_bt.knowledge import OPC, Agent, BodyPart, Object, Relation

Status = py_trees.common.Status


class ChoosePointed(ContextBehaviour):
    """Make the object nearest the partner's pointing ray the task's object.

    The ray runs from the right elbow through the right hand (root frame [m]); an object
    counts when it lies ahead of the hand within ``max_offset_m`` of the ray. FAILURE
    while the partner points at nothing.
    """

    def __init__(self, max_offset_m: float = 0.10, name: str = "Pointed object") -> None:
        super().__init__(name)
        self.max_offset_m = max_offset_m

    def update(self) -> Status:
        person = partner(self.context.opc, self.context.partner_name)
        if person is None or not {"right_elbow", "right_hand"} <= set(person.body_parts):
            self.feedback_message = "no pointing arm in view"
            return Status.FAILURE
        elbow = np.asarray(person.body_parts["right_elbow"].position)
        hand = np.asarray(person.body_parts["right_hand"].position)
        direction = (hand - elbow) / np.linalg.norm(hand - elbow)
        best: tuple[float, str] | None = None
        for obj in self.context.opc.objects():
            if not obj.present or obj.position is None:
                continue
            v = np.asarray(obj.position) - hand
            along = float(v @ direction)
            offset = float(np.linalg.norm(v - along * direction))
            if along > 0 and offset <= self.max_offset_m and (best is None or offset < best[0]):
                best = (offset, obj.name)
        if best is None:
            self.feedback_message = "pointing at nothing"
            return Status.FAILURE
        set_task(object=best[1])
        self.feedback_message = f"pointing at the {best[1]} ({best[0] * 100:.0f} cm off)"
        return Status.SUCCESS


def no_goal(inputs: Any) -> None:
    """The scripted skills take no goal."""
    return None


def hand_me_tree(skills: GiveSkills) -> py_trees.behaviour.Behaviour:
    """Wait for a pointing gesture, name the object, hand it over."""
    task = py_trees.composites.Sequence("Hand me that", memory=True, children=[
        wait_until(ChoosePointed(), timeout_s=20.0, name="Wait for pointing"),
        Say("You mean the {object}."),
        give_tree(skills, HandoverConfig(take_timeout_s=5.0), stoppable=False)])
    return guarded_by_stop(task)


def main() -> RunResult:
    """Run it in a scripted world: the partner points at the box after 1 s."""
    backend = ScriptedBackend()
    opc = OPC(clock=lambda: backend.time)
    opc.add(Agent(name="icub"))
    opc.add(Object(name="box", position=(-0.30, -0.30, 0.03), area="robot"))
    opc.add(Object(name="ball", position=(-0.30, 0.10, 0.03), area="robot"))
    arm_down = {"right_elbow": BodyPart((-0.70, 0.20, 0.00)),
                "right_hand": BodyPart((-0.70, 0.20, -0.25)), "head": BodyPart((-0.9, 0, 0.5))}
    opc.add(Agent(name="partner", body_parts=arm_down, properties={"valence": 0.0}))
    pointing = {**arm_down, "right_elbow": BodyPart((-0.75, 0.05, 0.15)),
                "right_hand": BodyPart((-0.55, -0.10, 0.10))}   # towards the box

    def holds(who: str) -> Callable[[Any], None]:
        def effect(goal: Any) -> None:
            for r in opc.relations(verb="holds"):
                opc.delete(r.name)
            opc.add(Relation(subject=who, verb="holds", object="box"))
        return effect

    def step_world(b: ScriptedBackend) -> None:
        if abs(b.time - 1.0) < 1e-9:
            opc.set("partner", body_parts=pointing)

    backend.before_step = step_world
    skills = GiveSkills(
        plan=lambda inputs: (lambda: ["top grasp"]),
        grasp=SkillSpec(lambda ctx: ScriptedSkill("grasp", [Outcome(10)]), no_goal),
        offer=SkillSpec(lambda ctx: ScriptedSkill("offer", [Outcome(20, effect=holds(
            "partner"))]), no_goal),
        release=SkillSpec(lambda ctx: ScriptedSkill("release"), no_goal),
        put_back=SkillSpec(lambda ctx: ScriptedSkill("put back"), no_goal))
    runtime = Runtime(backend, opc)
    result = runtime.run(hand_me_tree(skills), time_limit_s=60.0)
    runtime.close()
    print(f"{result.outcome} at t = {result.end_s:.1f} s")
    for time_s, _, text in result.transcript:
        print(f"  {time_s:4.1f} s  {text}")
    return result


if __name__ == "__main__":
    main()
