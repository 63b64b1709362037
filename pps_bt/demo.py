"""``pps-bt demo``: the two handover dialogues of thesis §4.3, headless, into ``runs/``.

``make demo`` runs ``pps-bt demo --out runs``: ``give_octopus`` (§4.3.2: the partner asks
for the octopus on Table 2; the robot detects it, plans, grasps and gives it) and
``put_duck_in_basket`` (§4.3.1: the partner holds the duck; the robot asks for it, takes
it from the partner's hand and drops it in the basket), each a
:class:`~pps_bt.experiments.handover.HandoverRun` (sim, reactive partner, perception
feeding the OPC, reactive arms, skills, behaviour trees, dialogue) written to
``runs/<dialogue>/`` by :func:`~pps_bt.experiments.run_cli.run_dialogue`: report.json,
report.md, timeline.png (Figs. 4.4-4.6), the trees as SVG and overview.mp4. The summaries
are printed at the end.

:func:`reach_posture` (mink IK to a palm position) stays for the tests that stage the
demo's old scripted side grasp.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["DEMO_DIALOGUES", "register", "run_demo", "reach_posture"]

DEMO_DIALOGUES: tuple[str, ...] = ("give_octopus", "put_duck_in_basket")
"""The two dialogues of thesis §4.3 that ``make demo`` runs."""

_ARM = (
    "torso_pitch",
    "torso_yaw",
    "r_shoulder_pitch",
    "r_shoulder_roll",
    "r_shoulder_yaw",
    "r_elbow",
    "r_wrist_prosup",
    "r_wrist_pitch",
    "r_wrist_yaw",
)


PALM_DOWN_FINGERS_LEFT = np.column_stack([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Hand DH frame axes in the root frame for a grasp from above: fingers to the robot's left."""


def reach_posture(
    q_start: dict[str, float],
    target_p_root: np.ndarray,
    R_root_dh: np.ndarray = PALM_DOWN_FINGERS_LEFT,
    iterations: int = 300,
) -> dict[str, float]:
    """Joint positions [rad] that put the right palm centre at ``target_p_root`` [m].

    Solved with mink on the iCub model from :mod:`pps_bt.robot` (position task on the palm
    centre, a softer orientation task towards ``R_root_dh``, posture task, joint limits),
    starting from ``q_start`` (joints it lacks start inside their range).
    """
    import mink
    import mujoco

    from pps_bt.robot import fixed_frame, robot_spec

    spec = robot_spec(visual_meshes=False)
    _, T_hand_dh = fixed_frame("r_hand_dh_frame")
    hand = spec.body("r_hand")
    palm = T_hand_dh[:3, :3] @ np.array([-0.015, 0.0, 0.0]) + T_hand_dh[:3, 3]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, T_hand_dh[:3, :3].ravel())
    hand.add_site(name="palm", pos=palm, quat=quat)
    model = spec.compile()
    config = mink.Configuration(model)
    q = config.q.copy()
    for j in range(model.njnt):
        name = model.joint(j).name
        if name in q_start:
            q[model.jnt_qposadr[j]] = q_start[name]
        if model.jnt_limited[j]:  # joints not given start inside their range
            lo, hi = model.jnt_range[j]
            q[model.jnt_qposadr[j]] = np.clip(q[model.jnt_qposadr[j]], lo, hi)
    config.update(q)
    task = mink.FrameTask("palm", "site", position_cost=1.0, orientation_cost=0.3, lm_damping=1e-3)
    target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R_root_dh), target_p_root)
    task.set_target(target)
    posture = mink.PostureTask(model, cost=1e-2)
    posture.set_target_from_configuration(config)
    free = {model.joint(j).name for j in range(model.njnt)} - set(_ARM)
    frozen = [
        mink.DofFreezingTask(
            model, dof_indices=[int(model.jnt_dofadr[model.joint(n).id]) for n in sorted(free)]
        )
    ]
    limits = [mink.ConfigurationLimit(model)]
    for _ in range(iterations):
        v = mink.solve_ik(
            config, [task, posture], 0.02, "daqp", damping=1e-3, limits=limits, constraints=frozen
        )
        config.integrate_inplace(v, 0.02)
    return {
        model.joint(j).name: float(config.q[model.jnt_qposadr[j]])
        for j in range(model.njnt)
        if model.joint(j).name in _ARM
    }


def run_demo(out: Path, seed: int = 0, video: bool = True, perception: str = "rgbd",
             dialogues: tuple[str, ...] = DEMO_DIALOGUES,
             time_limit_s: float = 60.0) -> list[Any]:
    """Run the dialogues into ``out / <dialogue>`` and return their reports
    (:class:`~pps_bt.experiments.handover.HandoverReport`); each dialogue gets
    ``time_limit_s`` of simulated time [s] (both end in about 25 s when they succeed)."""
    from pps_bt.experiments.run_cli import run_dialogue

    return [run_dialogue(name, out, seed=seed, video=video, perception=perception,
                         time_limit_s=time_limit_s) for name in dialogues]


def _run(args: argparse.Namespace) -> int:
    from pps_bt.experiments.handover_outputs import summary

    reports = run_demo(Path(args.out), seed=args.seed, video=args.video,
                       perception="oracle" if args.oracle else "rgbd")
    for report in reports:
        print(f"\n{Path(args.out) / report.dialogue}: {', '.join(report.files)}")
        print(summary(report))
    passed = sum(bool(r.verdict_passed) for r in reports)
    print(f"\n{passed} of {len(reports)} dialogues passed their checks")
    # The demo ran and wrote every output: a failed check is a result it reports, not a
    # failure of the command (--strict makes it one, for scripts that gate on it).
    return 1 if args.strict and passed < len(reports) else 0


def register(sub: Any) -> None:
    """Add the ``demo`` subcommand."""
    p = sub.add_parser("demo", help="run both handover dialogues of §4.3 headless; writes "
                       "reports, plots, trees, videos")
    p.add_argument("--out", default="runs", help="output directory (a folder per dialogue)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--video", action=argparse.BooleanOptionalAction, default=True,
                   help="record the overview camera")
    p.add_argument("--oracle", action="store_true",
                   help="ground truth into the OPC instead of perception")
    p.add_argument("--strict", action="store_true",
                   help="exit 1 when a dialogue fails its checks (default: 0 once every "
                        "dialogue ran and wrote its outputs)")
    p.set_defaults(func=_run)
