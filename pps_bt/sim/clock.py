"""A multi-rate clock in simulated time.

Physics advances in fixed ticks; each stream (control, touch, vision, ...) fires on the
first tick at or after each multiple of its period, so a 1/30 s vision period on a 2 ms
physics tick fires at 34, 68, 100, ... ms, never drifting. Timestep relations are checked
here, in one place: every period must be at least one physics tick.
"""

from __future__ import annotations

from collections.abc import Mapping

from pps_bt.errors import ConfigurationError

__all__ = ["MultiRateClock"]


class MultiRateClock:
    """Counts physics ticks and says which streams are due.

    Args:
        physics_dt: the physics step [s].
        periods: stream name -> period [s] (each >= physics_dt).
    """

    def __init__(self, physics_dt: float, periods: Mapping[str, float]) -> None:
        if not physics_dt > 0:
            raise ConfigurationError(f"physics_dt must be > 0 s, got {physics_dt}")
        for name, period in periods.items():
            if not period >= physics_dt * (1 - 1e-9):
                raise ConfigurationError(
                    f"{name} period {period} s is shorter than the physics step {physics_dt} s"
                )
        self.physics_dt = physics_dt
        self.periods = dict(periods)
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 with every stream due at once."""
        self.tick = 0
        self._count = {name: 0 for name in self.periods}

    @property
    def time(self) -> float:
        """Current simulated time [s]."""
        return self.tick * self.physics_dt

    def advance(self) -> list[str]:
        """Advance one physics tick; return the streams that fire at the new time."""
        self.tick += 1
        return self.due()

    def due(self) -> list[str]:
        """Streams whose next sample time has been reached at the current tick (and mark them)."""
        fired = []
        t = self.time + 1e-9
        for name, period in self.periods.items():
            if t >= self._count[name] * period:
                self._count[name] = int(t // period) + 1
                fired.append(name)
        return fired
