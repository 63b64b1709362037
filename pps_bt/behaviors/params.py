"""Task parameters on the py_trees blackboard (the only thing the blackboard holds).

A task's parameters (the object's name, the side, ...) live under the ``/task``
namespace. Behaviours take their names and texts as templates (``"{object}"``, ``"I have
the {OBJECT}"``) that are filled from these parameters when the behaviour starts; an
upper-case key gives the value upper-cased, as the thesis' dialogues write object names.
"""

from __future__ import annotations

import string
from collections.abc import Mapping
from typing import Any

import py_trees

from pps_bt.behaviors.errors import BehaviorConfigError

__all__ = ["TASK_NAMESPACE", "set_task", "task_params", "clear_task", "fill"]

TASK_NAMESPACE = "/task"
"""Blackboard namespace of the task parameters."""


def set_task(**params: Any) -> None:
    """Write task parameters (``set_task(object="duck", side="right")``)."""
    client = py_trees.blackboard.Client(name="task", namespace=TASK_NAMESPACE)
    for key, value in params.items():
        client.register_key(key=key, access=py_trees.common.Access.WRITE)
        client.set(key, value, overwrite=True)


def task_params() -> dict[str, Any]:
    """The task parameters now set, ``name -> value`` (without the namespace)."""
    prefix = TASK_NAMESPACE + "/"
    storage = py_trees.blackboard.Blackboard.storage
    return {k[len(prefix):]: v for k, v in storage.items() if k.startswith(prefix)}


def clear_task() -> None:
    """Remove every task parameter (between tasks, and between tests)."""
    prefix = TASK_NAMESPACE + "/"
    for key in [k for k in py_trees.blackboard.Blackboard.storage if k.startswith(prefix)]:
        py_trees.blackboard.Blackboard.unset(key)


def fill(template: str, params: Mapping[str, Any] | None = None) -> str:
    """``template`` with ``{name}`` fields filled from the task parameters.

    ``{NAME}`` (the key upper-cased) gives the value upper-cased. A plain name without
    braces comes back as it is.

    Raises:
        BehaviorConfigError: a field names a parameter that is not set.
    """
    values = dict(task_params() if params is None else params)
    values.update({k.upper(): str(v).upper() for k, v in list(values.items())})
    try:
        return string.Formatter().vformat(template, (), values)
    except (KeyError, IndexError) as error:
        raise BehaviorConfigError(
            f"text {template!r} names the task parameter {error.args[0]!r}, which is not "
            f"set; set it with set_task({error.args[0]}=...) (set: {sorted(task_params())})"
        ) from None
