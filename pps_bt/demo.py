"""``pps-bt demo``: a short human-to-robot handover scene, headless, written to ``runs/``.

The partner walks to its chair by the tables, sits, and offers the duck held in its right
hand; the robot looks at it, reaches under the duck along a scripted minimum-jerk path in
joint space (the joint goal comes from mink inverse kinematics on the same iCub model),
closes its hand, the partner lets go, and the robot brings the duck back. The grasp is
physics: the duck ends in the robot's hand only if the fingers hold it. Until the
behaviour trees drive it, this is the scene ``make demo`` runs.

Writes into ``--out``: ``report.json`` and ``report.md`` (what happened, with numbers),
``timeline.png`` (distances and touch over time), ``demo.mp4`` (overview camera),
``frame_*.png`` (key moments) and ``eyes.png`` (what the robot saw when it reached).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["register", "run_demo", "reach_posture"]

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


def _min_jerk(a: dict[str, float], b: dict[str, float], s: float) -> dict[str, float]:
    t = min(max(s, 0.0), 1.0)
    w = t**3 * (10 - 15 * t + 6 * t * t)
    return {k: a[k] + w * (b[k] - a[k]) for k in a.keys() & b.keys()}


def run_demo(out: Path, seed: int = 0, fps: int = 15, video: bool = True) -> dict[str, Any]:
    """Run the scene and write its report, plots, pictures and video into ``out``."""
    import imageio.v2 as imageio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pps_bt.robot import fixed_frame
    from pps_bt.sim import PROPS, World, WorldConfig, motion

    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    world = World(
        WorldConfig(
            seed=seed, partner_holds="duck", partner_seated=False, partner_start=(-2.3, 0.6, 0.0)
        )
    )
    handover = np.array([-0.40, 0.12, 0.10])  # partner hand centre: close to the robot
    world.human.play(motion.walk_to_table(start=0.3, sit_at=3.4))
    world.human.play(motion.offer(handover, start=4.6, speed=0.45))
    t_reach, t_close, t_release, t_back, t_end = 7.0, 9.9, 10.8, 11.1, 14.5
    world.human.play(motion.release("duck", "right", time=t_release))
    world.human.play(motion.rest_hand("right", speed=0.4, start=t_release + 0.4))
    home = world.joint_references()
    duck_w = PROPS["duck"].dimensions[1]
    pre: dict[str, float] = {}
    goal: dict[str, float] = {}
    writer = imageio.get_writer(out / "demo.mp4", fps=fps, macro_block_size=1) if video else None
    log: dict[str, list[float]] = {
        k: []
        for k in (
            "t",
            "hand_to_duck_m",
            "hand_to_partner_hand_m",
            "hand_to_partner_head_m",
            "touch_max",
            "duck_z_m",
        )
    }
    frames: dict[str, np.ndarray] = {}
    frame_period = 1.0 / fps
    next_frame = 0.0
    steps = round(t_end / world.control_dt)
    closest_head = np.inf
    for _ in range(steps):
        t = world.time
        if not goal and t >= t_reach:
            # Grasp the duck from above where the partner holds it (ground truth here;
            # the trees will use perception).
            # A side grasp, palm facing the robot's left as at rest (the iCub's wrist cannot
            # turn the palm down this far forward): palm on the duck's right flank.
            duck_c = world.prop_pose("duck")[:3, 3]
            R = (world.link_pose("r_hand") @ fixed_frame("r_hand_dh_frame")[1])[:3, :3]
            side, fingers = -R[:, 2], R[:, 0]  # duck -> palm; finger direction
            # Back the palm off along the fingers so that they start at the duck's middle.
            grasp = duck_c + side * (duck_w / 2 + 0.004) - fingers * 0.03
            pre = reach_posture(home, grasp + side * 0.07, R)
            goal = reach_posture({**home, **pre}, grasp, R)
        if t < t_reach:
            q = home
        elif t < t_reach + 1.8:
            q = _min_jerk(home, pre, (t - t_reach) / 1.8)
        elif t < t_back:
            q = _min_jerk(pre, goal, (t - t_reach - 1.8) / 0.9)
        else:
            q = _min_jerk(goal, home, (t - t_back) / 2.5)
        neck = -0.1 if 3.0 < t < t_back + 1.0 else -0.35
        world.set_joint_references({**q, "neck_pitch": neck})
        if t >= t_close:
            world.set_hand_closure("right", min(1.0, (t - t_close) / 0.6))
        world.step()
        T_palm = world.link_pose("r_hand") @ fixed_frame("r_hand_dh_frame")[1]
        parts = world.human.parts()
        duck = world.prop_pose("duck")[:3, 3]
        log["t"].append(world.time)
        log["hand_to_duck_m"].append(float(np.linalg.norm(T_palm[:3, 3] - duck)))
        log["hand_to_partner_hand_m"].append(
            float(np.linalg.norm(T_palm[:3, 3] - parts["right_hand"][0]))
        )
        head_gap = float(np.linalg.norm(T_palm[:3, 3] - parts["head"][0]) - parts["head"][1])
        closest_head = min(closest_head, head_gap)
        log["hand_to_partner_head_m"].append(head_gap)
        log["touch_max"].append(float(max(world.skin_pressures().values())))
        log["duck_z_m"].append(float(duck[2]))
        if world.time + 1e-9 >= next_frame:
            img = world.render("overview", 640, 480)
            if writer is not None:
                writer.append_data(img)
            next_frame += frame_period if writer is not None else 0.5
            for name, when in (
                ("offer", 6.0),
                ("reach", t_close),
                ("handover", t_release + 0.6),
                ("end", t_end - 0.1),
            ):
                if name not in frames and world.time >= when:
                    frames[name] = img
                    if name in ("reach", "handover"):
                        closeup = world.render_free(
                            world.prop_pose("duck")[:3, 3], 0.45, 60.0, -20.0, 640, 480
                        )
                        imageio.imwrite(out / f"closeup_{name}.png", closeup)
                    if name == "reach":
                        eyes = np.concatenate(
                            [world.camera(name).image for name in world.camera_names], axis=1
                        )
                        imageio.imwrite(out / "eyes.png", eyes)
    if writer is not None:
        writer.close()
    for name, img in frames.items():
        imageio.imwrite(out / f"frame_{name}.png", img)
    T_palm = world.link_pose("r_hand") @ fixed_frame("r_hand_dh_frame")[1]
    duck = world.prop_pose("duck")[:3, 3]
    in_hand = bool(np.linalg.norm(duck - T_palm[:3, 3]) < 0.08 and duck[2] > -0.05)
    wall = time.perf_counter() - wall0

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t_arr = np.array(log["t"])
    axes[0].plot(t_arr, log["hand_to_duck_m"], label="robot palm - duck")
    axes[0].plot(t_arr, log["hand_to_partner_hand_m"], label="robot palm - partner right hand")
    axes[0].plot(t_arr, log["hand_to_partner_head_m"], label="robot palm - partner head surface")
    axes[0].set_ylabel("distance [m]")
    axes[0].legend(fontsize=8)
    axes[1].plot(t_arr, log["touch_max"], color="tab:green")
    axes[1].set_ylabel("max taxel pressure [0-1]")
    axes[2].plot(t_arr, log["duck_z_m"], color="goldenrod")
    axes[2].set_ylabel("duck height [m]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        for when in (t_reach, t_close, t_release):  # reach, close the hand, partner lets go
            ax.axvline(when, color="grey", lw=0.6, ls="--")
    axes[0].set_title("human-to-robot handover of the duck (pps-bt demo)")
    fig.tight_layout()
    fig.savefig(out / "timeline.png", dpi=110)
    plt.close(fig)

    report = {
        "scene": "partner walks in, sits, offers the duck; robot reaches, grasps, takes it back",
        "seed": seed,
        "sim_time_s": round(world.time, 3),
        "wall_time_s": round(wall, 2),
        "duck_in_robot_hand_at_end": in_hand,
        "duck_final_position_m": np.round(duck, 4).tolist(),
        "closest_palm_to_partner_head_surface_m": round(float(closest_head), 4),
        "max_taxel_pressure": round(float(max(log["touch_max"])), 3),
        "partner_height_m": round(world.human.height, 3),
        "files": sorted(p.name for p in out.iterdir()),
    }
    (out / "report.json").write_text(json.dumps(report, indent=1))
    verdict = "the duck is in the robot's hand" if in_hand else "the robot did NOT keep the duck"
    (out / "report.md").write_text(
        "# pps-bt demo: human-to-robot handover\n\n"
        f"Seed {seed}; {report['sim_time_s']} s simulated in {report['wall_time_s']} s.\n\n"
        f"Outcome: {verdict} (final duck position {report['duck_final_position_m']} m, "
        "root frame).\n\n"
        f"Closest approach of the robot's palm to the partner's head surface: "
        f"{report['closest_palm_to_partner_head_surface_m']} m. Highest taxel pressure: "
        f"{report['max_taxel_pressure']} (1 = 5 N).\n\n"
        "![timeline](timeline.png)\n\n![offer](frame_offer.png) ![handover](frame_handover.png)\n"
    )
    world.close()
    return report


def _run(args: argparse.Namespace) -> int:
    report = run_demo(Path(args.out), seed=args.seed, fps=args.fps, video=not args.no_video)
    print(json.dumps(report, indent=1))
    return 0


def register(sub: Any) -> None:
    """Add the ``demo`` subcommand."""
    p = sub.add_parser("demo", help="run the headless handover scene; writes report, plots, video")
    p.add_argument("--out", default="runs/demo", help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fps", type=int, default=15, help="video frame rate")
    p.add_argument("--no-video", action="store_true", help="skip rendering the video")
    p.set_defaults(func=_run)
