"""Recording as one layer: a robot backend that records what passes through it.

:class:`RecordingBackend` wraps another :class:`~pps_bt.robot.RobotBackend` (the sim's
``World``, a bag's :class:`~pps_bt.bags.playback.BagPlayback`, a real robot) and is itself
one: the code above it (the arms, the skills, the runtime, the trees' gaze) drives the
robot through it and never learns it is there. What crosses it goes to a
:class:`~pps_bt.bags.BagRecorder` once one is attached (:meth:`RecordingBackend.attach`):

* the commands, as they are given: hand closure (``/control/hand_closure``) and gaze
  (``/control/gaze``); joint references are passed on, and recorded per arm with the
  controller's velocity bounds by the arm's own record (``/control/command``), which
  knows why they were given;
* each control period, at :meth:`~RecordingBackend.step` (after every callback of the
  period, before the robot moves on): the observations of the period
  (:meth:`BagRecorder.on_period <pps_bt.bags.BagRecorder.on_period>`: joint states, skin,
  the links' TF, camera images and the watched OPC's scene, at the recorder's rates). The
  joint positions, velocities and skin pressures the period's code read through this
  layer are the ones recorded; a period nobody read them in reads them here.

Before :meth:`attach` (and after :meth:`detach`) it only passes things on, so a run can be
built on it and recorded or not. Recording never changes what the robot is told or what
the code above sees.

Frames and units: those of the wrapped backend (robot root frame [m], radians, the
backend's clock [s]).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.bags.recorder import BagRecorder
from pps_bt.robot.backend import CameraFrame

__all__ = ["RecordingBackend"]


@dataclass(frozen=True)
class _Period:
    """What :meth:`BagRecorder.on_period` reads of one period."""

    time: float
    q: Mapping[str, float]
    dq: Mapping[str, float] = field(default_factory=dict)
    skin: Mapping[str, float] = field(default_factory=dict)


class RecordingBackend:
    """A :class:`~pps_bt.robot.RobotBackend` that records what passes through it (see the
    module docstring).

    Args:
        backend: the backend driven (any :class:`~pps_bt.robot.RobotBackend`).
        recorder: start recording into it at once (else see :meth:`attach`).
    """

    def __init__(self, backend: Any, recorder: BagRecorder | None = None) -> None:
        self._inner = backend
        self._recorder: BagRecorder | None = None
        self._read_at = math.nan  # when the values below were read [s]
        self._q: dict[str, float] | None = None
        self._dq: dict[str, float] | None = None
        self._skin: dict[str, float] | None = None
        if recorder is not None:
            self.attach(recorder)

    # ------------------------------------------------------------------ the layer
    @property
    def inner(self) -> Any:
        """The backend this one drives."""
        return self._inner

    @property
    def recorder(self) -> BagRecorder | None:
        """The recorder written to (None: passing through only)."""
        return self._recorder

    def attach(self, recorder: BagRecorder) -> None:
        """Record into ``recorder`` from now on (it reads link poses and images of this
        layer's backend when it was built without one)."""
        if recorder.backend is None:
            recorder.backend = self._inner
        self._recorder = recorder

    def detach(self) -> None:
        """Stop recording (the recorder is left open: close it yourself)."""
        self._recorder = None

    # ------------------------------------------------------------------ observations
    @property
    def time(self) -> float:
        """The wrapped backend's clock [s]."""
        return float(self._inner.time)

    @property
    def control_dt(self) -> float:
        """The control period [s]."""
        return float(self._inner.control_dt)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints the wrapped backend drives."""
        return tuple(self._inner.joint_names)

    def _fresh(self) -> None:
        now = float(self._inner.time)
        if now != self._read_at:
            self._read_at, self._q, self._dq, self._skin = now, None, None, None

    def joint_positions(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Joint positions ``name -> rad`` (every joint, or ``names``)."""
        q: dict[str, float] = self._inner.joint_positions(names)
        if names is None and self._recorder is not None:
            self._fresh()
            self._q = q
        return q

    def joint_velocities(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Joint velocities ``name -> rad/s`` (every joint, or ``names``)."""
        dq: dict[str, float] = self._inner.joint_velocities(names)
        if names is None and self._recorder is not None:
            self._fresh()
            self._dq = dq
        return dq

    def link_poses(self) -> dict[str, np.ndarray]:
        """``link -> T_root_link`` (4, 4) [m]."""
        poses: dict[str, np.ndarray] = self._inner.link_poses()
        return poses

    def hand_pose(self, side: Any) -> np.ndarray:
        """``T_root_hand`` (4, 4) of the ``side`` hand frame [m]."""
        T: np.ndarray = self._inner.hand_pose(side)
        return T

    @property
    def camera_names(self) -> tuple[str, ...]:
        """The cameras of the wrapped backend."""
        return tuple(self._inner.camera_names)

    def camera(self, name: str, depth: bool = False) -> CameraFrame:
        """One image of camera ``name`` (with depth when asked)."""
        frame: CameraFrame = self._inner.camera(name, depth)
        return frame

    def skin_pressures(self) -> dict[str, float]:
        """``taxel -> pressure`` [0, 1]."""
        skin: dict[str, float] = self._inner.skin_pressures()
        if self._recorder is not None:
            self._fresh()
            self._skin = skin
        return skin

    # ------------------------------------------------------------------ commands
    def set_joint_references(self, refs: Mapping[str, float]) -> None:
        """Pass joint references [rad] on."""
        self._inner.set_joint_references(refs)

    def set_hand_closure(self, side: Any, closure: float) -> None:
        """Pass a hand closure (0 open .. 1 closed) on, and record it once it is taken."""
        self._inner.set_hand_closure(side, closure)
        if self._recorder is not None:
            self._recorder.record_hand(float(self._inner.time), str(side), float(closure))

    def set_gaze(self, p_root: Sequence[float] | np.ndarray | None) -> None:
        """Pass a gaze point [m] (None: released) on, and record it once it is taken."""
        self._inner.set_gaze(p_root)
        if self._recorder is not None:
            self._recorder.record_gaze(float(self._inner.time),
                                       (math.nan,) * 3 if p_root is None else p_root)

    def step(self) -> object:
        """Record the period (:meth:`BagRecorder.on_period`), then step the wrapped
        backend; returns what its ``step()`` returns."""
        recorder = self._recorder
        if recorder is not None:
            self._fresh()
            inner = self._inner
            q = self._q if self._q is not None else inner.joint_positions()
            dq = self._dq if self._dq is not None else inner.joint_velocities()
            skin = self._skin if self._skin is not None else inner.skin_pressures()
            recorder.on_period(_Period(self._read_at, q, dq, skin))
        return self._inner.step()
