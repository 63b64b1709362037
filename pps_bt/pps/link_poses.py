"""Poses of the skin-carrying links from joint positions (pinocchio forward kinematics).

The evaluator takes link poses, not joint positions, so any source can feed it; this is
the source for code that only has joints (the controller, the planner, tests). It uses
:func:`pps_bt.robot.pinocchio_model`, whose frames carry the URDF link names.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from pps_bt.pps.errors import LinkPoseError
from pps_bt.pps.skin_layout import SkinLayout
from pps_bt.robot import pinocchio_model

__all__ = ["LinkKinematics", "link_poses"]


class LinkKinematics:
    """Forward kinematics of a set of links of the iCub, in the robot root frame.

    Holds a pinocchio ``Data`` scratch buffer, so an instance is not thread-safe; make one
    per thread.

    Args:
        links: URDF link names to pose; the skin links of :meth:`SkinLayout.default` if
            ``None``.
    """

    def __init__(self, links: tuple[str, ...] | None = None) -> None:
        import pinocchio as pin

        self._pin = pin
        self._model = pinocchio_model()
        self._data = self._model.createData()
        self.links: tuple[str, ...] = (tuple(links) if links is not None
                                       else SkinLayout.default().links)
        known = {f.name for f in self._model.frames}
        missing = [name for name in self.links if name not in known]
        if missing:
            raise LinkPoseError(f"links {missing} are not frames of the iCub model; e.g. "
                                f"'r_hand', 'r_forearm', 'l_upper_arm'")
        self._frame_ids = [self._model.getFrameId(name) for name in self.links]
        self.joint_names: tuple[str, ...] = tuple(self._model.names[1:])
        self._q_index = {name: self._model.joints[self._model.getJointId(name)].idx_q
                         for name in self.joint_names}

    @property
    def nq(self) -> int:
        """Size of the configuration vector (32 revolute joints)."""
        return int(self._model.nq)

    def configuration(self, joints: Mapping[str, float]) -> np.ndarray:
        """(nq,) configuration [rad] with the named joints set and every other at 0."""
        q = np.zeros(self.nq)
        for name, value in joints.items():
            if name not in self._q_index:
                raise LinkPoseError(f"unknown joint {name!r}; joints are {list(self.joint_names)}")
            q[self._q_index[name]] = float(value)
        if not np.isfinite(q).all():
            raise LinkPoseError(f"joint positions must be finite, got {dict(joints)}")
        return q

    def poses(self, q: np.ndarray | Mapping[str, float]) -> dict[str, np.ndarray]:
        """Link name -> (4, 4) pose in the robot root frame [m].

        Args:
            q: (nq,) configuration in pinocchio order [rad], or joint name -> position
                [rad] (missing joints at 0).
        """
        qv = self.configuration(q) if isinstance(q, Mapping) else np.asarray(q, dtype=float)
        if qv.shape != (self.nq,) or not np.isfinite(qv).all():
            raise LinkPoseError(f"q must be a finite ({self.nq},) vector, got shape {qv.shape}")
        pin = self._pin
        pin.forwardKinematics(self._model, self._data, qv)
        out = {}
        for name, fid in zip(self.links, self._frame_ids, strict=True):
            out[name] = np.array(pin.updateFramePlacement(self._model, self._data, fid).homogeneous)
        return out


_DEFAULT: LinkKinematics | None = None


def link_poses(q: np.ndarray | Mapping[str, float]) -> dict[str, np.ndarray]:
    """Poses of the skin links for configuration ``q`` (a shared :class:`LinkKinematics`)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = LinkKinematics()
    return _DEFAULT.poses(q)
