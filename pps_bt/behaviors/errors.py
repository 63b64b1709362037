"""Errors of the behaviours package (programming and configuration errors only).

Expected runtime conditions (nothing seen, the partner away, a skill that failed) are
never raised: the behaviour returns FAILURE with a ``feedback_message`` instead.
"""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = ["BehaviorError", "BehaviorConfigError", "GoalUnavailable", "JobError"]


class BehaviorError(PPSBTError):
    """Root of the errors :mod:`pps_bt.behaviors` raises."""


class BehaviorConfigError(BehaviorError, ConfigurationError):
    """A behaviour, tree or runtime was configured wrongly: a bad period, a missing
    ``setup(context=...)``, a text template naming a task parameter that is not set.
    The message names the value and the fix."""


class GoalUnavailable(BehaviorError):
    """Raised by a goal builder when the goal cannot be formed *now* (the object is not in
    the OPC, no grasp candidate left). :class:`~pps_bt.behaviors.SkillBehaviour` turns it
    into FAILURE with the message; it never escapes a tick."""


from pps_bt.skills.worker import JobError  # noqa: E402 - the worker's own error, re-exported
