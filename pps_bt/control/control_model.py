"""The kinematic model the controller works on: the iCub MjModel with control-point sites.

The model is :func:`pps_bt.robot.robot_spec` without meshes (kinematics only; legs
frozen, 20 hinge joints: torso 3, neck 3, arms 7 + 7) plus one MuJoCo site per control
point and arm, named ``{r,l}_{point}`` with ``point`` in :data:`CONTROL_POINTS`:

* ``hand``: the origin and axes of the URDF frame ``{r,l}_hand_dh_frame`` (the iCub's DH
  end-effector, in the palm), on body ``{r,l}_hand``: site ``{r,l}_hand_dh``, the name
  the simulator gives the same frame (:func:`hand_site`).
* ``elbow``: the elbow centre, the point of the elbow flexion axis closest to the forearm
  (pronosupination) axis, on body ``{r,l}_elbow_1``.
* ``mp``: the forearm midpoint, halfway between the elbow centre and the wrist centre
  (origin of the wrist pitch joint; site ``{r,l}_wrist`` on body ``{r,l}_forearm``). The
  two axes are skew, so the midpoint is not fixed in any one body: its position and
  Jacobian are the means of those of the two sites.

These are the definitions of :mod:`pps_bt.planning.control_points` (the planner's EE, MP
and EB), so a planner path can be tracked point for point. Positions are in the robot
root frame (MuJoCo world frame of this model) [m].
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from pps_bt.control.errors import UnknownFrameError
from pps_bt.robot import Side, fixed_frame, robot_spec

__all__ = ["CONTROL_POINTS", "chain_dofs", "control_model", "hand_site", "point_jacobian",
           "point_position", "point_sites"]

CONTROL_POINTS: tuple[str, ...] = ("hand", "mp", "elbow")
"""Control points of one arm, with the planner's names: hand (EE), forearm midpoint, elbow."""


def hand_site(side: Side) -> str:
    """Name of the hand frame's site, ``{r,l}_hand_dh`` (the URDF's ``{r,l}_hand_dh_frame``)."""
    return f"{side[0]}_hand_dh"


def point_sites(model: mujoco.MjModel, side: Side, point: str) -> tuple[int, ...]:
    """Ids of the sites whose mean is the control point (one site, two for ``mp``)."""
    if point not in CONTROL_POINTS:
        raise UnknownFrameError(point, "control point", CONTROL_POINTS)
    names = ((f"{side[0]}_elbow", f"{side[0]}_wrist") if point == "mp"
             else (hand_site(side),) if point == "hand" else (f"{side[0]}_{point}",))
    return tuple(model.site(n).id for n in names)


def point_position(data: mujoco.MjData, sites: tuple[int, ...]) -> np.ndarray:
    """Position of a control point in the root frame [m], shape (3,), after kinematics."""
    if len(sites) == 1:
        return np.array(data.site_xpos[sites[0]])
    return np.asarray(data.site_xpos[list(sites)].mean(axis=0))


def point_jacobian(
    model: mujoco.MjModel, data: mujoco.MjData, sites: tuple[int, ...]
) -> np.ndarray:
    """Position Jacobian of a control point [m/rad], shape (3, nv), root-frame axes.

    Needs ``mj_kinematics`` and ``mj_comPos`` on ``data`` (``mink.Configuration.update``).
    """
    jac = np.zeros((3, model.nv))
    tmp = np.zeros((3, model.nv))
    for sid in sites:
        mujoco.mj_jacSite(model, data, tmp, None, sid)
        jac += tmp
    return jac / len(sites)


def _mat2quat(R: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=float).ravel())
    return quat


def _elbow_centre_and_wrist(model: mujoco.MjModel, data: mujoco.MjData, s: str) -> tuple[
        np.ndarray, np.ndarray]:
    """World positions of the elbow centre and the wrist centre at the model's qpos0 [m]."""
    el = model.joint(f"{s}_elbow").id
    ps = model.joint(f"{s}_wrist_prosup").id
    p1, a1 = data.xanchor[el].copy(), data.xaxis[el].copy()
    p2, a2 = data.xanchor[ps].copy(), data.xaxis[ps].copy()
    w = p1 - p2
    b = float(a1 @ a2)
    denom = 1.0 - b * b
    t = (b * float(a2 @ w) - float(a1 @ w)) / denom if denom > 1e-9 else 0.0
    elbow = p1 + t * a1
    wrist = data.xanchor[model.joint(f"{s}_wrist_pitch").id].copy()
    return elbow, wrist


@functools.cache
def control_model() -> mujoco.MjModel:
    """The iCub kinematic model with the control-point sites of both arms (built once).

    Returns:
        A compiled ``MjModel`` (nq = nv = 20). Treat it as read-only: it is shared.
    """
    bare = robot_spec(visual_meshes=False).compile()
    data = mujoco.MjData(bare)
    mujoco.mj_kinematics(bare, data)
    spec = robot_spec(visual_meshes=False)
    for s in ("r", "l"):
        link, T = fixed_frame(f"{s}_hand_dh_frame")
        hand = spec.body(link).add_site()
        hand.name = hand_site("right" if s == "r" else "left")
        hand.pos = T[:3, 3]
        hand.quat = _mat2quat(T[:3, :3])
        elbow_w, wrist_w = _elbow_centre_and_wrist(bare, data, s)
        for point, body, p_world in (("elbow", f"{s}_elbow_1", elbow_w),
                                     ("wrist", f"{s}_forearm", wrist_w)):
            bid = bare.body(body).id
            R = data.xmat[bid].reshape(3, 3)
            site = spec.body(body).add_site()
            site.name = f"{s}_{point}"
            site.pos = R.T @ (p_world - data.xpos[bid])
    return spec.compile()


def chain_dofs(model: mujoco.MjModel, body: str | int) -> frozenset[int]:
    """DoF indices of the joints between the root and ``body`` (its kinematic chain).

    These are the joints *proximal* to the body: the only ones whose motion moves it.

    Args:
        model: the MuJoCo model.
        body: body name or id.

    Returns:
        The set of DoF (``qvel``) indices of every hinge on the path root → body.
    """
    if isinstance(body, str):
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            names = [model.body(i).name for i in range(1, model.nbody)]
            raise UnknownFrameError(body, "link", names)
    else:
        bid = int(body)
    dofs: set[int] = set()
    while bid > 0:
        for j in range(model.body_jntadr[bid], model.body_jntadr[bid] + model.body_jntnum[bid]):
            dofs.add(int(model.jnt_dofadr[j]))
        bid = int(model.body_parentid[bid])
    return frozenset(dofs)
