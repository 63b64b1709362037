"""What a controller, a skill, perception or a behaviour tree needs from a robot.

:class:`RobotBackend` is the one boundary between the robot and everything above it
(DESIGN.md §5): observations (time, named joint positions and velocities, link poses, the
hand pose, eye images with their intrinsics and poses, skin pressures) and commands
(position-direct joint references, hand closure, gaze, one control period). The simulated
:class:`pps_bt.sim.World` implements it; bag playback and a real robot (YARP, ROS 2) would
too. Code written against the protocol never learns which one it drives.

Conventions, for every member:

* positions and poses are in the robot root frame (URDF ``root_link``: x backwards, y to
  the robot's right, z up) [m]; ``T_root_x`` is the (4, 4) homogeneous pose of frame x;
* joint values are in radians [rad] and radians per second [rad/s], named as in the URDF;
* times are in seconds [s] of the backend's clock (simulated time for the sim);
* names that a backend does not know raise :class:`~pps_bt.errors.ConfigurationError`
  (or a subclass) whose message lists the names it does know, and a command that raises
  applies nothing.

Ground truth (the partner's body parts, prop poses, contact forces) is not part of the
protocol: it is what perception has to find out, and only a simulator has it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from pps_bt.arrays import readonly
from pps_bt.errors import ConfigurationError
from pps_bt.robot.icub import Side

__all__ = ["CameraFrame", "RobotBackend"]


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One image of a robot camera, with what it takes to project points into it.

    The camera frame follows the OpenCV convention: origin at the optical centre, z along
    the optical axis (out of the camera, into the scene), x to the right of the image and
    y down it. A point ``p_root`` [m] lands at pixel ``(u, v)`` (u to the right from the
    left edge, v down from the top edge) by

    .. math::

        p_c = T_{camera,root} \\, p_{root}, \\qquad
        (u, v, 1)^T \\propto K \\, p_c \\quad (p_{c,z} > 0).

    Attributes:
        name: the camera (``"left_eye"``, ``"right_eye"``).
        image: (H, W, 3) uint8 RGB image, row 0 at the top; read-only.
        K: (3, 3) intrinsic matrix [px]: focal lengths on the diagonal, principal point in
            the last column; read-only.
        T_root_camera: (4, 4) pose of the camera frame (OpenCV convention above) in the
            robot root frame [m]; read-only.
        time: when the image was taken [s].
        depth: (H, W) float32 distance along the optical axis (the camera z) of each pixel
            [m], or None when not asked for; read-only.
    """

    name: str
    image: np.ndarray
    K: np.ndarray
    T_root_camera: np.ndarray
    time: float
    depth: np.ndarray | None = None

    def __post_init__(self) -> None:
        image = np.asarray(self.image)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ConfigurationError(
                f"camera {self.name!r}: image must be (H, W, 3) uint8, "
                f"got {image.shape} {image.dtype}"
            )
        K = np.asarray(self.K, dtype=float)
        T = np.asarray(self.T_root_camera, dtype=float)
        if K.shape != (3, 3) or not np.isfinite(K).all():
            raise ConfigurationError(f"camera {self.name!r}: K must be a finite (3, 3) matrix")
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ConfigurationError(
                f"camera {self.name!r}: T_root_camera must be a finite (4, 4) pose"
            )
        if not np.isfinite(self.time):
            raise ConfigurationError(f"camera {self.name!r}: time {self.time} is not finite")
        object.__setattr__(self, "image", readonly(image, np.uint8))
        object.__setattr__(self, "K", readonly(K))
        object.__setattr__(self, "T_root_camera", readonly(T))
        object.__setattr__(self, "time", float(self.time))
        if self.depth is not None:
            depth = np.asarray(self.depth)
            if depth.shape != image.shape[:2]:
                raise ConfigurationError(
                    f"camera {self.name!r}: depth must be {image.shape[:2]}, got {depth.shape}"
                )
            object.__setattr__(self, "depth", readonly(depth, np.float32))

    def project(self, p_root: npt.ArrayLike) -> np.ndarray:
        """Pixel ``(u, v)`` [px] of a point in the root frame [m] (NaN behind the camera).

        Args:
            p_root: (3,) point [m], or (N, 3) points.

        Returns:
            (2,) or (N, 2) pixel coordinates.
        """
        p = np.asarray(p_root, dtype=float)
        if p.shape[-1:] != (3,) or p.ndim > 2:
            raise ConfigurationError(f"project needs (3,) or (N, 3) points, got {p.shape}")
        R, t = self.T_root_camera[:3, :3], self.T_root_camera[:3, 3]
        p_c = (p - t) @ R  # R^T (p - t), row-wise
        uvw = p_c @ self.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = uvw[..., :2] / uvw[..., 2:3]
        return np.where(p_c[..., 2:3] > 0, uv, np.nan)


@runtime_checkable
class RobotBackend(Protocol):
    """The observations and commands of a robot (see the module docstring for units).

    One period of a control loop against any backend::

        q = robot.joint_positions()                   # name -> rad, every joint
        T_root_hand = robot.hand_pose("right")        # (4, 4)
        left = robot.camera("left_eye")               # CameraFrame: image, K, T_root_camera
        robot.set_joint_references({"r_elbow": q["r_elbow"] + 0.01})
        robot.step()                                  # one control period later
    """

    # ------------------------------------------------------------------ observations
    @property
    def time(self) -> float:
        """The backend's clock [s] (simulated time for the sim)."""
        ...

    @property
    def control_dt(self) -> float:
        """The control period [s]: how far :meth:`step` advances :attr:`time`."""
        ...

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints that :meth:`set_joint_references` drives (URDF names), in a fixed
        order: torso, neck, right arm, left arm for the iCub."""
        ...

    def joint_positions(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Measured joint positions ``name -> [rad]``.

        Args:
            names: the joints to read (from :attr:`joint_names`); None: all of them.

        Raises:
            ConfigurationError: a name that is not a joint (the message lists them).
        """
        ...

    def joint_velocities(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Measured joint velocities ``name -> [rad/s]`` (names as :meth:`joint_positions`)."""
        ...

    def link_poses(self) -> dict[str, np.ndarray]:
        """``link -> T_root_link`` (4, 4) of every moving link (URDF link names) [m]."""
        ...

    def hand_pose(self, side: Side) -> np.ndarray:
        """``T_root_hand`` (4, 4) of the URDF frame ``{r,l}_hand_dh_frame`` [m].

        The iCub's DH end effector: origin on the palm, x along the fingers, z out of the
        palm for the right hand (into it for the left, which mirrors the right).
        """
        ...

    @property
    def camera_names(self) -> tuple[str, ...]:
        """The cameras :meth:`camera` serves (``("left_eye", "right_eye")`` for the iCub)."""
        ...

    def camera(self, name: str, depth: bool = False) -> CameraFrame:
        """The latest image of a camera with its intrinsics and pose.

        Args:
            name: one of :attr:`camera_names`.
            depth: also return the depth image [m] (backends without depth raise).
        """
        ...

    def skin_pressures(self) -> dict[str, float]:
        """``taxel -> pressure`` in [0, 1] (1: the skin saturates) of every skin taxel
        (names as :func:`pps_bt.robot.all_taxels`)."""
        ...

    # ------------------------------------------------------------------ commands
    def set_joint_references(self, refs: Mapping[str, float]) -> None:
        """Position-direct references ``name -> [rad]``; joints not named keep theirs.

        References beyond a joint's limits are clipped to them.

        Raises:
            ConfigurationError: an unknown name or a non-finite value; nothing is applied.
        """
        ...

    def set_hand_closure(self, side: Side, closure: float) -> None:
        """Close a whole hand: 0 open, 1 fully closed (fingers and thumb).

        Raises:
            ConfigurationError: a side other than ``"right"``/``"left"`` or a closure
                outside [0, 1]; nothing is applied.
        """
        ...

    def set_gaze(self, p_root: Sequence[float] | np.ndarray | None) -> None:
        """Look at a point: from now on the neck (and eyes, where they move) keep the
        eyes' optical axes pointed at ``p_root`` [m], within the joint limits.

        The fixation point follows the robot's own motion (the torso moving the head) at
        every period. While it is set the gaze owns the neck: references for the neck
        joints are refused. None releases the neck, which holds its last reference.
        """
        ...

    def step(self) -> object:
        """Advance one control period (:attr:`control_dt`) and apply the commands.

        The sim integrates its physics; a real robot would wait for the next period.
        Whatever it returns is the backend's own record of the period; code written
        against the protocol reads the observations above instead.
        """
        ...
