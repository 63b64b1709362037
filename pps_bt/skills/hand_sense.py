"""What a hand feels: finger curl from the finger link poses, palm and finger skin pressure.

The robot knows it holds something from its own sensors only:

* **finger curl**: how far the fingers have flexed, from the poses of the distal phalanges
  in the hand frame (:meth:`RobotBackend.link_poses`; a real iCub reads its finger
  encoders). Closed on nothing the fingers curl fully; closed on an object they stop short;
* **pressure** on the palm taxels (and on the fingertips where the skin has them).

Curl is 0 open and 1 fully closed: :math:`c = 1 - x / x_{open}`, with :math:`x` the mean
position along the fingers (hand x axis) of the bases of the distal phalanges of index,
middle, ring and little finger and :math:`x_{open}` that of the open hand.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pps_bt.robot import Side

__all__ = ["HandSense", "HandFeel"]

_FINGERS = ("index", "middle", "ring", "little")


@dataclass(frozen=True)
class HandFeel:
    """One reading of a hand.

    Attributes:
        curl: mean finger flexion in [0, 1] (0 open, 1 closed on nothing).
        palm_pressure: highest palm (and fingertip) taxel pressure [0, 1].
    """

    curl: float
    palm_pressure: float


@dataclass(frozen=True)
class HandSense:
    """Reads :class:`HandFeel` from a backend's link poses and skin.

    Attributes:
        side: the hand.
        open_x_m: the distal phalanges' base along the fingers, hand open [m] (the iCub
            hand of :mod:`pps_bt.sim.hand`: 0.069 m; measured with the hand open).
        empty_curl: curl above which a closed hand holds nothing (closed on nothing it
            reaches 1.0; on a 3 cm object about 0.6).
    """

    side: Side = "right"
    open_x_m: float = 0.069
    empty_curl: float = 0.93

    def feel(self, T_root_hand: np.ndarray, link_poses: Mapping[str, np.ndarray],
             pressures: Mapping[str, float]) -> HandFeel:
        """The hand now, from its pose (4, 4) [m], the link poses and the skin pressures."""
        p = "r_" if self.side == "right" else "l_"
        T_hand_root = np.linalg.inv(np.asarray(T_root_hand, dtype=float))
        xs = []
        for f in _FINGERS:
            T = link_poses.get(f"{p}{f}_2")
            if T is not None:
                xs.append(float((T_hand_root @ np.asarray(T)[:, 3])[0]))
        curl = 1.0 - float(np.mean(xs)) / self.open_x_m if xs else float("nan")
        palm = max((v for k, v in pressures.items()
                    if k.startswith(f"{p}palm") or k.startswith(f"{p}fingertip")), default=0.0)
        return HandFeel(float(np.clip(curl, 0.0, 1.2)), float(palm))
