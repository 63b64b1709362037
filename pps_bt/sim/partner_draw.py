"""A partner drawn per run from a seed: body (height, proportions) and seat position.

The safety experiments meet a different person every run. :meth:`PartnerDraw.sample`
draws one deterministically from a seed; :meth:`PartnerDraw.world_config` builds the
:class:`~pps_bt.sim.world.WorldConfig` of a world with that person in it (the body is
part of the MuJoCo model, so a new partner is a new world).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pps_bt.sim.errors import MotionError
from pps_bt.sim.human import PROPORTION_RANGE, HumanBody

if TYPE_CHECKING:
    from pps_bt.sim.world import WorldConfig

__all__ = ["PartnerDraw", "HEIGHT_RANGE_M", "PROPORTION_SD", "SEAT_JITTER_M"]

HEIGHT_RANGE_M = (1.55, 1.95)
"""Drawn standing heights [m] (uniform): roughly the 2nd-98th percentile of adults."""
PROPORTION_SD = 0.04
"""Standard deviation of each body proportion around 1 (clipped to the allowed range)."""
SEAT_JITTER_M = 0.06
"""Half-range of the seat's offset in x and y from the nominal seat [m] (uniform)."""
SEAT_YAW_JITTER_RAD = 0.15
"""Half-range of the seat's yaw offset [rad] (uniform)."""


@dataclass(frozen=True)
class PartnerDraw:
    """One partner: body dimensions and where it sits.

    Attributes:
        body: height [m] and proportions.
        seat: offset (dx, dy, dyaw) of the partner's start pose from the nominal one
            [m, m, rad], robot root frame.
        seed: the seed it was drawn from (None: given by hand).
    """

    body: HumanBody = HumanBody()
    seat: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int | None = None

    def __post_init__(self) -> None:
        if len(self.seat) != 3 or not np.isfinite(self.seat).all():
            raise MotionError(f"seat offset {self.seat} must be 3 finite numbers [m, m, rad]")

    @classmethod
    def sample(cls, seed: int) -> PartnerDraw:
        """The partner of run ``seed`` (the same seed always gives the same person)."""
        rng = np.random.default_rng([seed, 0x9A27])
        lo, hi = PROPORTION_RANGE
        trunk, arms, shoulders = np.clip(1.0 + rng.normal(0.0, PROPORTION_SD, 3), lo, hi)
        body = HumanBody(
            height=float(rng.uniform(*HEIGHT_RANGE_M)),
            trunk=float(trunk),
            arms=float(arms),
            shoulders=float(shoulders),
        )
        dx, dy = rng.uniform(-SEAT_JITTER_M, SEAT_JITTER_M, 2)
        dyaw = rng.uniform(-SEAT_YAW_JITTER_RAD, SEAT_YAW_JITTER_RAD)
        return cls(body, (float(dx), float(dy), float(dyaw)), seed)

    def start(self, nominal: tuple[float, float, float]) -> tuple[float, float, float]:
        """The partner's start pose (x, y, yaw): ``nominal`` plus the drawn seat offset."""
        return (nominal[0] + self.seat[0], nominal[1] + self.seat[1], nominal[2] + self.seat[2])

    def world_config(
        self, nominal: tuple[float, float, float] = (-0.95, 0.0, 0.0), **fields: Any
    ) -> WorldConfig:
        """A world config with this partner seated at ``nominal`` + its seat offset.

        Args:
            nominal: the seat before the drawn offset (x, y, yaw) [m, m, rad].
            fields: other :class:`~pps_bt.sim.world.WorldConfig` fields (seed, props, ...).
        """
        from pps_bt.sim.world import WorldConfig

        return WorldConfig(human_body=self.body, partner_start=self.start(nominal), **fields)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields (height and proportions, seat offset, seed)."""
        return {**dataclasses.asdict(self.body), "seat": list(self.seat), "seed": self.seed}
