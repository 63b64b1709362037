r"""Valence modulation of PPS activations (thesis Eq. 3.1 and Eq. 4.2).

Eq. 3.1 scales the activation a taxel gets from a stimulus of valence θ ∈ [-1, 1]:

.. math:: a_m = a \, (1 + \theta)

Eq. 4.2 makes it depend on whether the robot may touch the stimulus: a contactable one
(the hand that takes an object) can only lower the response, any other can only raise it:

.. math::
    a_m = \begin{cases} \min(a,\ a(1+\theta)) & \text{contactable} \\
                        \max(a,\ a(1+\theta)) & \text{otherwise} \end{cases}

Since activations are >= 0 both cases are a gain ``1 + min(θ, 0)`` or ``1 + max(θ, 0)``
that depends on the stimulus only, which is how the evaluator applies it (one multiply
per taxel-stimulus pair). A modulated activation is a probability again after clipping
to [0, 1].
"""

from __future__ import annotations

import numpy as np

from pps_bt.pps.errors import StimulusError

__all__ = ["modulate", "modulation_gain"]


def modulation_gain(valence: np.ndarray | float, contactable: np.ndarray | bool) -> np.ndarray:
    """Gain Eq. 4.2 applies to a raw activation, per stimulus.

    Args:
        valence: (...) θ in [-1, 1].
        contactable: (...) whether the robot may touch each stimulus.

    Returns:
        (...) gain in [0, 2]: ``1 + min(θ, 0)`` if contactable, else ``1 + max(θ, 0)``.
    """
    theta = np.asarray(valence, dtype=float)
    if np.isnan(theta).any() or (np.abs(theta) > 1.0).any():
        raise StimulusError(f"valence must lie in [-1, 1], got {theta.tolist()}")
    touch = np.asarray(contactable, dtype=bool)
    return np.asarray(np.where(touch, 1.0 + np.minimum(theta, 0.0), 1.0 + np.maximum(theta, 0.0)))


def modulate(activation: np.ndarray | float, valence: np.ndarray | float,
             contactable: np.ndarray | bool | None = None) -> np.ndarray:
    """Modulated activation, clipped to [0, 1].

    Args:
        activation: (...) raw activation(s) in [0, 1].
        valence: θ, broadcast against ``activation``.
        contactable: ``None`` applies plain Eq. 3.1 ``a (1 + θ)``; a flag (broadcast)
            applies Eq. 4.2.
    """
    a = np.asarray(activation, dtype=float)
    if contactable is None:
        theta = np.asarray(valence, dtype=float)
        if np.isnan(theta).any() or (np.abs(theta) > 1.0).any():
            raise StimulusError(f"valence must lie in [-1, 1], got {theta.tolist()}")
        gain = 1.0 + theta
    else:
        gain = modulation_gain(valence, contactable)
    return np.clip(a * gain, 0.0, 1.0)
