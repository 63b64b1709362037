"""A visual stimulus for the peripersonal space: a sphere with a valence.

Human body parts and objects enter PPS as spheres (thesis §3.2.2-3.2.3): a centre in the
robot root frame, a radius that the receptive fields subtract, and the valence θ that
modulates the activation it causes (Eq. 3.1), together with whether the robot may touch it
(Eq. 4.2). :mod:`pps_bt.pps.opc_stimuli` builds them from the OPC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.pps.errors import StimulusError

__all__ = ["Stimulus"]


def _vector3(name: str, label: str, value: Any) -> tuple[np.ndarray, list[float]]:
    """Validated read-only (3,) array and the same three numbers as Python floats."""
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StimulusError(f"stimulus {name!r}: {label} must be 3 numbers [m], got {value!r}"
                            ) from exc
    if v.shape != (3,):
        raise StimulusError(f"stimulus {name!r}: {label} must have shape (3,), got {v.shape}")
    xs = v.tolist()
    if not (math.isfinite(xs[0]) and math.isfinite(xs[1]) and math.isfinite(xs[2])):
        raise StimulusError(f"stimulus {name!r}: {label} must be finite, got {xs}")
    v.setflags(write=False)
    return v, xs


@dataclass(frozen=True, eq=False)
class Stimulus:
    """One sphere the robot sees, as the receptive fields read it.

    Every field but ``v_root`` is required: a stimulus whose valence or contactable flag is
    unknown is rejected rather than guessed harmless.

    Attributes:
        name: label for logs and plots, e.g. ``"partner/head"`` or ``"octopus"``.
        p_root: (3,) centre in the robot root frame [m].
        radius: sphere radius [m], >= 0 (0 for a point).
        valence: θ in [-1, 1]: negative lets the robot come closer (attenuates the
            activation), positive keeps it further away (amplifies it).
        contactable: whether the robot may touch it (a hand taking an object): then the
            valence can only attenuate (Eq. 4.2 ``min``), otherwise only amplify (``max``).
        v_root: (3,) velocity in the robot root frame [m/s] if known; enables the
            time-to-contact input of 2D receptive fields.
        gain: derived, the factor Eq. 4.2 applies to the raw activation this stimulus
            causes (:func:`pps_bt.pps.modulation.modulation_gain`).
        features: derived (20,) row the evaluator stacks: the coefficients, on the taxel
            features ``[p, n, |p|², n·p, 1]``, of the squared RF distance of this stimulus
            (9: ``[-2c, -2rc, 1, 2r, |c|² + r²]``) and of its height over the skin
            (9: ``[0, c, 0, -1, -r]``), then ``1`` and ``gain`` (c = ``p_root``,
            r = ``radius``). With them every taxel-stimulus distance is one matrix product.
    """

    name: str
    p_root: np.ndarray
    radius: float
    valence: float
    contactable: bool
    v_root: np.ndarray | None = None
    gain: float = field(init=False, repr=False, compare=False)
    features: np.ndarray = field(init=False, repr=False, compare=False)
    # ``features`` as raw float64 bytes: the evaluator joins these to stack many stimuli
    # in one step (np.array over a list of arrays costs ~0.3 µs per stimulus)
    _feature_bytes: bytes = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise StimulusError(f"stimulus name must be a non-empty string, got {self.name!r}")
        p_root, (x, y, z) = _vector3(self.name, "p_root", self.p_root)
        object.__setattr__(self, "p_root", p_root)
        for label in ("radius", "valence"):
            value = getattr(self, label)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise StimulusError(
                    f"stimulus {self.name!r}: {label} must be a number, got {value!r}"
                )
            if not math.isfinite(float(value)):
                raise StimulusError(f"stimulus {self.name!r}: {label} must be finite, got {value}")
            object.__setattr__(self, label, float(value))
        if self.radius < 0.0:
            raise StimulusError(
                f"stimulus {self.name!r}: radius {self.radius} m is negative; use 0 for a point"
            )
        if not -1.0 <= self.valence <= 1.0:
            raise StimulusError(
                f"stimulus {self.name!r}: valence {self.valence} is outside [-1, 1]; clip it or "
                "fix its source"
            )
        if not isinstance(self.contactable, bool | np.bool_):
            raise StimulusError(
                f"stimulus {self.name!r}: contactable must be True or False, got "
                f"{self.contactable!r}"
            )
        object.__setattr__(self, "contactable", bool(self.contactable))
        if self.v_root is not None:
            object.__setattr__(self, "v_root", _vector3(self.name, "v_root", self.v_root)[0])
        # Eq. 4.2 as a gain (pps_bt.pps.modulation.modulation_gain), in plain Python
        theta = self.valence
        gain = 1.0 + (min(theta, 0.0) if self.contactable else max(theta, 0.0))
        object.__setattr__(self, "gain", gain)
        r = self.radius
        row = np.array([-2.0 * x, -2.0 * y, -2.0 * z, -2.0 * r * x, -2.0 * r * y, -2.0 * r * z,
                        1.0, 2.0 * r, x * x + y * y + z * z + r * r,
                        0.0, 0.0, 0.0, x, y, z, 0.0, -1.0, -r,
                        1.0, gain])
        row.setflags(write=False)
        object.__setattr__(self, "features", row)
        object.__setattr__(self, "_feature_bytes", row.tobytes())

    def ahead(self, lead_s: float) -> Stimulus:
        """This stimulus where its velocity carries it in ``lead_s`` seconds.

        The evaluator keeps, per taxel, its most activating stimulus; given both this one
        and the one ahead, each taxel answers to the nearer of where the stimulus is and
        where it will be, so the arm starts giving way ``lead_s`` earlier to a stimulus
        closing in fast (by its closing speed times ``lead_s`` in distance) and no later to
        one that stands still or moves away.

        Args:
            lead_s: how far ahead [s], >= 0.

        Returns:
            A stimulus named ``"{name}@ahead"`` at ``p_root + v_root * lead_s`` [m], with
            the same radius, valence, contactable flag and velocity.

        Raises:
            StimulusError: ``v_root`` is unknown, or ``lead_s`` is negative or not finite.
        """
        if self.v_root is None:
            raise StimulusError(
                f"stimulus {self.name!r} has no velocity (v_root): give one (e.g. the "
                "difference of its last two positions over the period) to look ahead")
        if not (math.isfinite(lead_s) and lead_s >= 0.0):
            raise StimulusError(f"lead_s must be finite and >= 0 [s], got {lead_s}")
        return Stimulus(f"{self.name}@ahead", self.p_root + lead_s * self.v_root, self.radius,
                        self.valence, self.contactable, self.v_root)

    def _key(self) -> tuple[object, ...]:
        v = None if self.v_root is None else tuple(self.v_root.tolist())
        return (self.name, tuple(self.p_root.tolist()), self.radius, self.valence,
                self.contactable, v)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Stimulus):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())
