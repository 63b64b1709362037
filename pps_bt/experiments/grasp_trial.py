"""One pick (and place) of a prop on Table 2 by the skills, judged against ground truth.

Shared by ``pps-bt grasp`` (one trial with pictures) and ``pps-bt bench grasp`` (many).
The skills see only what the robot would: a point cloud of the prop (``"true"``: sampled
from its primitives at its true pose; ``"perceived"``: what the object stage of
:mod:`pps_bt.perception` tracks from the left eye's rendered depth), the table height and
their own sensors. The simulator's ground truth then says whether the prop really rose
with the hand (held) and really ended on the spot (placed).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pps_bt.experiments.prop_cloud import prop_cloud
from pps_bt.robot import Side
from pps_bt.sim import World
from pps_bt.sim.arena import TABLE_TOP_Z
from pps_bt.sim.props import prop_spec
from pps_bt.skills import (
    ArmConfig,
    GraspGoal,
    GraspSkill,
    Observation,
    PlaceGoal,
    PlaceSkill,
    ReactiveArm,
)

__all__ = ["CLOUDS", "TARGETS", "basket_goal", "eye_locate", "perceived_cloud", "pick_trial",
           "true_cloud", "true_locate"]

CLOUDS = ("true", "perceived")
TARGETS = ("table", "basket")
_SPOT_Y = (-0.05, 0.24)  # the world's prop region on Table 2, across the robot
_NEAR_M = 0.12  # the eyes' points of a held object lie this close to the guess [m]
_CHROMA_TOL = 0.06  # chromaticity distance of an object's pixel to its catalogue colour
_MIN_SEEN = 30  # fewer points than this: not seen


def eye_locate(world: World, prop: str) -> Callable[[str, np.ndarray], np.ndarray | None]:
    """What the left eye sees of ``prop`` near a guess (:data:`pps_bt.skills.grasp.Locate`):
    the rendered depth's points within 12 cm of the guess whose colour is the prop's
    catalogue colour (chromaticity r, g, b over their sum within 0.06: shading changes
    brightness, not the chromaticity; the hand, the table and the basket differ), root
    frame [m]; None under 30 points."""
    from pps_bt.experiments import perception_objects_eval as ev

    rgb = np.asarray(prop_spec(prop).rgba[:3], dtype=float)
    chroma = rgb / rgb.sum()

    def locate(name: str, p_root_guess: np.ndarray) -> np.ndarray | None:
        depth, image = ev.oracle_depth(world)
        P = np.asarray(depth.points_root, dtype=float).reshape(-1, 3)
        ok = np.asarray(depth.valid).reshape(-1)
        img = np.asarray(image, dtype=float).reshape(-1, 3)
        near = ok & (np.linalg.norm(np.where(ok[:, None], P, 0.0) - p_root_guess, axis=1)
                     < _NEAR_M)
        c = img[near] / np.maximum(img[near].sum(axis=1, keepdims=True), 1.0)
        keep = np.linalg.norm(c - chroma, axis=1) < _CHROMA_TOL
        seen = P[near][keep]
        return seen if len(seen) >= _MIN_SEEN else None

    return locate


def true_locate(world: World, prop: str, rng: np.random.Generator
                ) -> Callable[[str, np.ndarray], np.ndarray | None]:
    """The true-geometry counterpart of :func:`eye_locate`: the prop's whole surface at
    its pose now (400 points), root frame [m]."""
    def locate(name: str, p_root_guess: np.ndarray) -> np.ndarray | None:
        return true_cloud(world, prop, rng)

    return locate


def basket_goal(prop: str) -> tuple[np.ndarray, float, float]:
    """Where a prop is put into the basket on Table 2: its centre's goal (3,) [m] (over
    the basket's centre, resting on its floor), the release height above that [m] (the
    prop's bottom 3 cm over the rim) and the tolerance of the seen centre (the basket's
    inner half size less a centimetre) [m]."""
    from pps_bt.sim.arena import BASKET

    (bx, by), (hx, _, hz) = BASKET["center"], BASKET["half"]
    h = prop_spec(prop).dimensions[2]
    p = np.array([bx, by, TABLE_TOP_Z + 0.006 + h / 2 + 0.004])
    return p, 2 * hz - 0.006 + 0.03, hx - 0.016


def true_cloud(world: World, prop: str, rng: np.random.Generator, n: int = 400) -> np.ndarray:
    """(n, 3) points of the prop's whole surface at its true pose, root frame [m]."""
    T = world.prop_pose(prop)
    P, _ = prop_cloud(prop, rng, n)
    return np.asarray(P @ T[:3, :3].T + T[:3, 3])


def perceived_cloud(world: World, prop: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The prop's cloud (N, 3) as the object stage tracks it from the left eye (renderer
    depth) after looking at Table 2, and the eye's position (3,) when it saw it (the
    cloud's viewpoint), root frame [m]; None when perception does not confirm a track."""
    from pps_bt.experiments import perception_objects_eval as ev

    world.set_gaze(ev.TABLE_GAZE)
    for _ in range(25):
        world.step()
    stage = ev.object_stage()
    exclude = [*ev.robot_volumes(world), *ev.partner_volumes(world)]
    eye = np.zeros(3)
    for _ in range(2):  # two frames confirm a track
        depth, image = ev.oracle_depth(world)
        eye = np.asarray(depth.T_root_camera, dtype=float)[:3, 3]
        stage.run(depth, image, hands=(), exclude=exclude)
        world.step()
    world.set_gaze(None)
    try:
        return np.asarray(stage.point_cloud(prop), dtype=float), eye
    except Exception:  # noqa: BLE001 - not tracked: the trial reports it
        return None


def _drive(world: World, arms: dict[str, ReactiveArm], skill: Any, max_s: float,
           each: Callable[[], None] | None) -> None:
    t_end = world.time + max_s
    while world.time < t_end:
        for arm in arms.values():
            arm.step()
        status = skill.step(Observation.from_backend(world))
        if each is not None:
            each()
        world.step()
        if status.done:
            return
    skill.cancel()


def pick_trial(world: World, prop: str, seed: int, cloud: str = "true", place: bool = True,
               each: Callable[[], None] | None = None, target: str = "table",
               place_attempts: int = 2) -> dict[str, Any]:
    """Reset ``world`` with ``seed`` (the prop's pose), pick ``prop`` and place it 8 cm
    across the table or into the basket; return what the skills said and what the ground
    truth says.

    The skills see the prop with the eyes (``"perceived"``: :func:`eye_locate`) or its
    true geometry (``"true"``: :func:`true_locate`) in the hand after the lift and over
    the place (where it sits in the hand), and at the place after the release (whether
    it stayed). A place the skill reports failed (the object seen off the spot, still in
    the hand, dropped) is tried again from a fresh pick of the object where it now is
    (``place_attempts`` in all), as a tree would; the ground truth judges the end.

    Args:
        world: a world with ``prop`` among its props (eyes needed for ``"perceived"``).
        prop: which prop.
        seed: the episode seed.
        cloud: ``"true"`` or ``"perceived"``.
        place: also place it.
        each: called once per control period (to record a video).
        target: ``"table"`` (8 cm across Table 2) or ``"basket"``.
        place_attempts: picks and places tried in all.
    """
    if target not in TARGETS:
        raise ValueError(f"unknown place target {target!r}: use one of {TARGETS}")
    world.reset(seed)
    rng = np.random.default_rng(seed)
    arms = {"right": ReactiveArm(world, ArmConfig(side="right")),
            "left": ReactiveArm(world, ArmConfig(side="left", with_torso=False))}
    locate = true_locate(world, prop, rng) if cloud == "true" else eye_locate(world, prop)
    P, eye = _cloud(world, prop, cloud, rng)
    T0 = world.prop_pose(prop)
    out: dict[str, Any] = {"prop": prop, "seed": seed, "cloud": cloud,
                           "prop_start_m": T0[:3, 3].round(4).tolist()}
    if P is None:
        out.update(perceived=False, grasp_status="no cloud", held_truth=False,
                   verdict_correct=False, placed_truth=False)
        return out
    out["points"] = len(P)
    wall0 = time.perf_counter()
    grasp = GraspSkill(arms, locate=locate)
    t0 = world.time
    grasp.start(GraspGoal(prop, P, table_z_m=TABLE_TOP_Z, viewpoint=eye))
    _drive(world, arms, grasp, 60.0, each)
    r = grasp.result
    assert r is not None
    v = r.value
    T1 = world.prop_pose(prop)
    side = v.side if v is not None and v.side is not None else "right"
    near = float(np.linalg.norm(T1[:3, 3] - world.hand_pose(side)[:3, 3]))
    # moved with the hand: rose most of the 10 cm lift and sits in the hand (its centre
    # within half its largest dimension plus 5 cm of the palm)
    in_hand_m = 0.05 + max(prop_spec(prop).dimensions) / 2
    held_truth = bool(T1[2, 3] - T0[2, 3] > 0.07 and near < in_hand_m)
    out.update(
        grasp_status=r.status.value, grasp_reason=r.reason.value if r.reason else None,
        grasp_message=r.message, verdict=v.verdict if v else "none",
        side=v.side if v else None, attempts=v.attempts if v else 0,
        grasp_s=round(world.time - t0, 3), reach_s=round(v.reach_s if v else 0.0, 3),
        held_truth=held_truth, verdict_correct=bool(r.ok == held_truth),
        prop_rise_m=round(float(T1[2, 3] - T0[2, 3]), 4), prop_to_hand_m=round(near, 4),
        grasp_wall_s=round(time.perf_counter() - wall0, 2),
        superquadric=v.superquadric if v else None, candidate=v.candidate if v else None,
        cloud_points=P, in_hand_source=v.in_hand_source if v else "fit",
        in_hand_shift_m=round(v.in_hand_shift_m, 4) if v else float("nan"),
        target=target)
    out["placed_truth"] = False
    if not (place and r.ok and v is not None and v.side is not None):
        return out
    y = float(T0[1, 3])
    if target == "table":
        spot = T0[:3, 3] + (0.0, 0.08 if y + 0.08 <= _SPOT_Y[1] else -0.08, 0.004)
        above, tol = None, None
    else:
        spot, above, tol = basket_goal(prop)
    t1 = world.time
    tries = 0
    hand: Side = v.side
    while True:
        tries += 1
        pl = PlaceSkill(arms, locate=locate)
        pl.start(PlaceGoal(hand, spot, v.T_hand_object, prop, closure=v.closure,
                           model=v.superquadric, release_above_m=above, tolerance_m=tol))
        _drive(world, arms, pl, 40.0, each)
        for _ in range(25):
            for arm in arms.values():
                arm.step()
            if each is not None:
                each()
            world.step()
        rp = pl.result
        assert rp is not None
        if rp.ok or tries >= place_attempts or target != "table":
            break
        v2 = _repick(world, arms, prop, cloud, rng, locate, each)
        if v2 is None:
            break
        v = v2
        hand = v2.side
    T2 = world.prop_pose(prop)
    off = float(np.linalg.norm(T2[:2, 3] - spot[:2]))
    away = float(np.linalg.norm(T2[:3, 3] - world.hand_pose(hand)[:3, 3]))
    upright = float(T2[:3, 2] @ T0[:3, 2])
    if target == "table":
        placed = bool(off < 0.04 and abs(T2[2, 3] - T0[2, 3]) < 0.015 and away > 0.08
                      and upright > 0.9)
    else:  # inside the basket's walls, below its rim, the hand away
        from pps_bt.sim.arena import BASKET

        (bx, by), (hx, hy, hz) = BASKET["center"], BASKET["half"]
        inside = abs(T2[0, 3] - bx) < hx and abs(T2[1, 3] - by) < hy
        placed = bool(inside and T2[2, 3] < TABLE_TOP_Z + 2 * hz + 0.02 and away > 0.08)
    out.update(place_status=rp.status.value, place_reason=rp.reason.value if rp.reason else None,
               place_message=rp.message, place_s=round(world.time - t1, 3),
               place_error_m=round(off, 4), placed_truth=placed, place_tries=tries,
               place_height_error_m=round(float(T2[2, 3] - T0[2, 3]), 4),
               place_upright=round(upright, 3), place_hand_away_m=round(away, 4),
               place_correction_m=round(rp.value.correction_m, 4) if rp.value else 0.0,
               place_verdict_correct=bool(rp.ok == placed), spot_m=spot.round(4).tolist())
    return out


def _cloud(world: World, prop: str, cloud: str, rng: np.random.Generator
           ) -> tuple[np.ndarray | None, tuple[float, float, float] | None]:
    """The prop's cloud for the grasp (``cloud``: ``"true"`` or ``"perceived"``; None when
    not seen) and the eye's position it was seen from (None for the true cloud)."""
    seen = None if cloud == "true" else perceived_cloud(world, prop)
    P = true_cloud(world, prop, rng) if cloud == "true" else None if seen is None else seen[0]
    eye = None if seen is None else (float(seen[1][0]), float(seen[1][1]), float(seen[1][2]))
    return P, eye


def _repick(world: World, arms: dict[str, ReactiveArm], prop: str, cloud: str,
            rng: np.random.Generator, locate: Callable[[str, np.ndarray], np.ndarray | None],
            each: Callable[[], None] | None) -> Any:
    """Pick the prop again where it lies now (after a failed place); its outcome, or None
    when it is not seen or not held."""
    for arm in arms.values():  # the hands open first
        world.set_hand_closure(arm.side, 0.0)
        arm.hold()
    P, eye = _cloud(world, prop, cloud, rng)
    if P is None:
        return None
    grasp = GraspSkill(arms, locate=locate)
    grasp.start(GraspGoal(prop, P, table_z_m=TABLE_TOP_Z, viewpoint=eye))
    _drive(world, arms, grasp, 60.0, each)
    r = grasp.result
    if r is None or not r.ok or r.value is None or r.value.side is None:
        return None
    return r.value
