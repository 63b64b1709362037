"""The recipe that rebuilds a dialogue run's trees over a replay.

:func:`handover_tree` (named ``pps_bt.experiments.replay_tree:handover_tree`` in the bag's
``/run/task``, see :data:`pps_bt.experiments.run_bag.RECIPE`) builds the run's give and
receive trees over :func:`pps_bt.bags.playback.replay` with the same skills, arms and goals
as :class:`~pps_bt.experiments.handover.HandoverRun`; :func:`object_stage` is the object
stage a sensor-level replay of such a run perceives the objects with.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import py_trees

if TYPE_CHECKING:
    from pps_bt.bags.playback import ReplaySetup

__all__ = ["handover_tree", "object_stage"]


def handover_tree(setup: ReplaySetup) -> py_trees.behaviour.Behaviour:
    """The run's give or receive tree (``setup.tree``) over a replay: the same arms
    (right with the torso, left without, bounded by the PPS of the replayed OPC), skills
    and goals as :class:`~pps_bt.experiments.handover.HandoverRun`; the planner gets the
    recorded point clouds. The arms are built once per replay and stepped every period."""
    from types import SimpleNamespace

    from pps_bt.behaviors import set_task
    from pps_bt.experiments.handover import HandoverRun, SkillFactory, _Task, arm_stimuli
    from pps_bt.skills import ArmConfig, ReactiveArm
    from pps_bt.skills.arm import shared_stimuli

    arms = setup.shared.get("arms")
    if arms is None:
        stimuli = shared_stimuli(arm_stimuli(setup.opc), setup.opc)
        arms = {"right": ReactiveArm(setup.backend, ArmConfig(side="right"), stimuli=stimuli),
                "left": ReactiveArm(setup.backend, ArmConfig(side="left", with_torso=False),
                                    stimuli=stimuli)}
        for side, arm in arms.items():
            setup.runtime.add_arm(arm, name=f"{side} arm")
        setup.shared["arms"] = arms
    setup.arms.update(arms)
    factory = SkillFactory(arms, setup.opc, setup.clouds, setup.viewpoint)
    set_task(object=setup.task.object)
    # HandoverRun._tree builds the trees with the run's settings; it only reads .factory
    root, _ = HandoverRun._tree(SimpleNamespace(factory=factory),  # type: ignore[arg-type]
                                _Task(setup.tree, setup.task.object, setup.task.line))
    return root


def object_stage() -> Any:
    """The object stage of a dialogue run's eyes (the sim scene's tables, catalogue, areas
    and fixtures: :func:`pps_bt.experiments.perception_objects_eval.object_stage`), which a
    sensor-level replay runs on the recorded stereo frames to perceive the objects again."""
    from pps_bt.experiments.perception_objects_eval import object_stage as stage

    return stage()
