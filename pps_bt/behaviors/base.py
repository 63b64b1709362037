"""The base of the behaviours here: py_trees' lifecycle with a :class:`TaskContext`.

``__init__`` takes configuration only; ``setup(context=...)`` connects to the task
context; ``initialise()`` starts; ``update()`` never blocks; ``terminate()`` cancels.
"""

from __future__ import annotations

from typing import Any

import py_trees

from pps_bt.behaviors.context import TaskContext, context_of
from pps_bt.behaviors.errors import BehaviorConfigError

__all__ = ["ContextBehaviour", "ContextDecorator", "Status"]

Status = py_trees.common.Status


class _HasContext:
    _context: TaskContext | None = None
    name: str

    def _connect(self, kwargs: dict[str, Any]) -> None:
        self._context = context_of(kwargs, f"{type(self).__name__} {self.name!r}")

    @property
    def context(self) -> TaskContext:
        """The task context given to ``setup``.

        Raises:
            BehaviorConfigError: ``setup(context=...)`` was not called.
        """
        if self._context is None:
            raise BehaviorConfigError(
                f"{type(self).__name__} {self.name!r} was ticked before "
                f"setup(context=...); call tree.setup(context=...) first")
        return self._context


class ContextBehaviour(_HasContext, py_trees.behaviour.Behaviour):
    """A leaf behaviour that connects to the task context in ``setup``."""

    def setup(self, **kwargs: Any) -> None:
        """Connect to ``kwargs["context"]`` (a :class:`TaskContext`)."""
        self._connect(kwargs)


class ContextDecorator(_HasContext, py_trees.decorators.Decorator):
    """A decorator that connects to the task context in ``setup``."""

    def setup(self, **kwargs: Any) -> None:
        """Connect to ``kwargs["context"]`` (a :class:`TaskContext`)."""
        self._connect(kwargs)
