"""A task a user wrote: put every red object on the robot's table in the basket.

The tree is a page of Python over the behaviours of :mod:`pps_bt.behaviors`: pick the
next red object from the OPC (a behaviour of our own), grasp it, drop it in the basket,
and again until no red object is left. Run it with scripted skills::

    .venv/bin/python examples/put_red_in_basket.py

With the real robot, pass the reach/grasp and place skills of :mod:`pps_bt.skills` as
``SkillSpec``\\ s and a ``pps_bt.sim.World`` as the backend instead.
"""

from __future__ import annotations

from typing import Any

import py_trees

from pps_bt.behaviors import (
    ContextBehaviour,
    NoteHolding,
    RunResult,
    Runtime,
    Say,
    SkillBehaviour,
    SkillSpec,
    find_object,
    guarded_by_stop,
    set_task,
)
from pps_bt.behaviors.testing import Outcome, ScriptedBackend, ScriptedSkill
from pps_bt.knowledge import OPC, Agent, Object

Status = py_trees.common.Status


def red_on_my_table(opc: OPC) -> list[str]:
    """Names of the red objects the robot can reach, nearest first."""
    reds = [o for o in opc.objects()
            if o.colour == "red" and o.area == "robot" and o.present and o.position]
    return [o.name for o in sorted(reds, key=lambda o: sum(x * x for x in o.position or ()))]


class ChooseNextRed(ContextBehaviour):
    """Make the nearest red object the task's object; FAILURE when none is left."""

    def update(self) -> Status:
        reds = red_on_my_table(self.context.opc)
        if not reds:
            self.feedback_message = "no red object left"
            return Status.FAILURE
        set_task(object=reds[0])
        self.feedback_message = f"next: {reds[0]}"
        return Status.SUCCESS


class NoRedLeft(ContextBehaviour):
    """SUCCESS once no red object is left on the robot's table."""

    def update(self) -> Status:
        left = red_on_my_table(self.context.opc)
        self.feedback_message = f"{len(left)} red object(s) left"
        return Status.FAILURE if left else Status.SUCCESS


def red_to_basket_tree(grasp: SkillSpec, drop: SkillSpec) -> py_trees.behaviour.Behaviour:
    """Grasp and drop red objects until none is left, then say so."""
    one = py_trees.composites.Sequence("One red object", memory=True, children=[
        ChooseNextRed("Next red"),
        Say("I put the {object} in the basket."),
        SkillBehaviour("Grasp", grasp),
        NoteHolding(),
        SkillBehaviour("Drop", drop),
        NoteHolding(holding=False)])
    loop = py_trees.composites.Selector("Until none is left", memory=False, children=[
        NoRedLeft("No red left?"),
        py_trees.decorators.Repeat("Again", one, num_success=-1)])
    task = py_trees.composites.Sequence("Red in the basket", memory=True, children=[
        loop, Say("Every red object is in the basket.")])
    return guarded_by_stop(task)


def main() -> RunResult:
    """Run the task on a scripted table: two red objects and a green one."""
    backend = ScriptedBackend()
    opc = OPC(clock=lambda: backend.time)
    opc.add(Agent(name="icub"))
    for name, colour, p in (("apple", "red", (-0.30, -0.10, 0.03)),
                            ("lime", "green", (-0.25, -0.15, 0.03)),
                            ("cup", "red", (-0.35, -0.25, 0.05))):
        opc.add(Object(name=name, colour=colour, position=p, area="robot"))

    def in_basket(goal: Any) -> None:
        opc.set(goal, position=(-0.20, 0.30, 0.10), area="shared", table="basket")

    def object_name(inputs: Any) -> str:
        found = find_object(inputs.opc, inputs.params["object"])
        assert found is not None
        return found.name

    grasp = SkillSpec(lambda ctx: ScriptedSkill("grasp", [Outcome(10)]), object_name)
    drop = SkillSpec(lambda ctx: ScriptedSkill("drop", [Outcome(10, effect=in_basket)]),
                     object_name)
    runtime = Runtime(backend, opc)
    result = runtime.run(red_to_basket_tree(grasp, drop), time_limit_s=60.0)
    runtime.close()
    print(f"{result.outcome} at t = {result.end_s:.1f} s")
    for time_s, _, text in result.transcript:
        print(f"  {time_s:4.1f} s  {text}")
    return result


if __name__ == "__main__":
    main()
