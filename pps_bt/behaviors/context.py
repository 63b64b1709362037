"""What behaviours are connected to in ``setup(context=...)``: the task context.

A :class:`TaskContext` bundles the OPC (the world as the robot believes it), the
simulated clock, the :class:`SkillSet` the runtime steps every control period, the
:class:`~pps_bt.skills.worker.Worker` for long jobs, the robot's gaze and the speech
channel. :class:`~pps_bt.behaviors.runtime.Runtime` builds one; a test builds its own
around scripted parts. Behaviours reach it in ``setup(**kwargs)``::

    tree.setup(context=context)     # py_trees hands the kwargs to every behaviour
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.knowledge import OPC
from pps_bt.skills.skill import Observation, Skill, SkillStatus
from pps_bt.skills.worker import Worker

__all__ = [
    "Candidates",
    "GazeCommand",
    "GoalInputs",
    "Heard",
    "SkillSet",
    "SpeechChannel",
    "TaskContext",
    "Utterance",
    "context_of",
]


@runtime_checkable
class Utterance(Protocol):
    """One line heard: its text and when it was said [s, simulated clock]."""

    @property
    def text(self) -> str: ...

    @property
    def time_s(self) -> float: ...


@runtime_checkable
class SpeechChannel(Protocol):
    """The robot's mouth and ears (the dialogue package's ``Conversation`` fits).

    ``say(text, time_s)`` speaks a line at simulated time ``time_s`` [s];
    ``hear(time_s)`` returns the partner's lines said up to ``time_s`` that it has not
    returned before (each line once), oldest first.
    """

    def say(self, text: str, time_s: float) -> None: ...

    def hear(self, time_s: float) -> Sequence[Utterance]: ...


class GazeCommand(Protocol):
    """The part of :class:`~pps_bt.robot.RobotBackend` that LookAt needs."""

    def set_gaze(self, p_root: Sequence[float] | None) -> None: ...


@dataclass(frozen=True)
class Heard:
    """A line the runtime heard (a copy of the channel's utterance)."""

    text: str
    time_s: float


class SkillSet:
    """The skills the runtime steps every control period.

    A :class:`~pps_bt.behaviors.SkillBehaviour` activates its skill when it starts it and
    deactivates it when it ends; the runtime calls :meth:`step` once per control period
    (after the reactive callbacks, before ``backend.step()``). A skill that finishes is
    dropped from the active set by that step.
    """

    def __init__(self) -> None:
        self._active: list[Skill[Any]] = []
        self.steps = 0

    @property
    def active(self) -> tuple[Skill[Any], ...]:
        """The skills now stepped, in activation order."""
        return tuple(self._active)

    def activate(self, skill: Skill[Any]) -> None:
        """Step ``skill`` from the next control period on (once, however often called)."""
        if all(s is not skill for s in self._active):
            self._active.append(skill)

    def deactivate(self, skill: Skill[Any]) -> None:
        """Stop stepping ``skill`` (it is not cancelled)."""
        self._active = [s for s in self._active if s is not skill]

    def step(self, obs: Observation) -> None:
        """One control period of every active skill."""
        self.steps += 1
        for skill in list(self._active):
            if skill.status is SkillStatus.RUNNING:
                skill.step(obs)
            if skill.status.done:
                self.deactivate(skill)

    def cancel_all(self) -> list[str]:
        """Cancel every active skill (they hold the arm); returns their names."""
        names = []
        for skill in self._active:
            skill.cancel()
            names.append(skill.name)
        self._active = []
        return names


class Candidates:
    """Ordered alternatives a planning job produced (grasp poses), with a cursor.

    Shared by the behaviours of one tree: the Plan job fills it, the Grasp goal reads
    :attr:`current`, a retry :meth:`advance`s it. Neither a task parameter (blackboard)
    nor world state (OPC): it is the tree's own working data.
    """

    def __init__(self) -> None:
        self._items: tuple[Any, ...] = ()
        self._index = 0

    def set(self, items: Sequence[Any]) -> None:
        """Replace the alternatives; the cursor goes back to the first."""
        self._items = tuple(items)
        self._index = 0

    def __len__(self) -> int:
        return len(self._items)

    @property
    def index(self) -> int:
        """The cursor (0: the first alternative)."""
        return self._index

    @property
    def current(self) -> Any | None:
        """The alternative at the cursor, None when none is left."""
        return self._items[self._index] if self._index < len(self._items) else None

    def advance(self) -> bool:
        """Move to the next alternative; False when there is none."""
        self._index += 1
        return self._index < len(self._items)


@dataclass
class TaskContext:
    """Everything behaviours connect to (see the module docstring).

    Attributes:
        opc: the robot's working memory (positions in the robot root frame [m]).
        clock: the simulated clock [s].
        skills: the skills stepped every control period.
        worker: runs long jobs, publishing them at a declared sim time.
        gaze: where LookAt sends fixation points (the backend), or None.
        speech: the speech channel, or None (lines are then only kept in
            :attr:`transcript`).
        robot_name: the robot's agent name in OPC relations (``icub holds duck``).
        partner_name: the partner's agent name (``"partner"``, as perception writes it).
        request_stop: called by a behaviour that routes a "stop" (the runtime halts the
            arm and ends the run); None: nothing but :attr:`stop_requested`.
        transcript: ``(time_s, "robot"|"partner", text)`` of every line said and heard.
        heard: the partner's lines heard so far (filled by :meth:`listen`).
        stop_requested: the reason of a stop, once requested.
    """

    opc: OPC
    clock: Callable[[], float]
    skills: SkillSet = field(default_factory=SkillSet)
    worker: Worker | None = None
    gaze: GazeCommand | None = None
    speech: SpeechChannel | None = None
    robot_name: str = "icub"
    partner_name: str = "partner"
    request_stop: Callable[[str], None] | None = None
    transcript: list[tuple[float, str, str]] = field(default_factory=list)
    heard: list[Heard] = field(default_factory=list)
    stop_requested: str | None = None

    def __post_init__(self) -> None:
        if self.worker is None:
            self.worker = Worker(self.clock, threads=0)

    @property
    def now(self) -> float:
        """The simulated time [s]."""
        return float(self.clock())

    def say(self, text: str) -> None:
        """Speak a line now (and keep it in the transcript)."""
        now = self.now
        self.transcript.append((now, "robot", text))
        if self.speech is not None:
            self.speech.say(text, now)

    def listen(self) -> list[Heard]:
        """Poll the speech channel once (the runtime does, before every tick); returns
        the new lines."""
        if self.speech is None:
            return []
        new = [Heard(str(u.text), float(u.time_s)) for u in self.speech.hear(self.now)]
        self.heard.extend(new)
        self.transcript.extend((h.time_s, "partner", h.text) for h in new)
        return new

    def heard_since(self, time_s: float) -> list[Heard]:
        """The lines heard at or after ``time_s`` [s]."""
        return [h for h in self.heard if h.time_s >= time_s - 1e-9]

    def stop(self, reason: str) -> None:
        """Ask for the task to stop (skills cancelled, arm held: the runtime's work)."""
        if self.stop_requested is None:
            self.stop_requested = reason
        if self.request_stop is not None:
            self.request_stop(reason)


@dataclass(frozen=True)
class GoalInputs:
    """What a goal builder reads when a skill behaviour starts.

    Attributes:
        context: the task context (``context.opc`` holds the world).
        params: the task parameters (blackboard ``/task``).
        time_s: now [s].
        candidate: the current alternative of the behaviour's :class:`Candidates`, or
            None when it has none.
    """

    context: TaskContext
    params: Mapping[str, Any]
    time_s: float
    candidate: Any | None = None

    @property
    def opc(self) -> OPC:
        """The context's OPC."""
        return self.context.opc


def context_of(kwargs: Mapping[str, Any], who: str) -> TaskContext:
    """The ``context`` of a ``setup(**kwargs)`` call.

    Raises:
        BehaviorConfigError: no TaskContext was given.
    """
    context = kwargs.get("context")
    if not isinstance(context, TaskContext):
        raise BehaviorConfigError(
            f"{who}: setup needs context=TaskContext(...) (tree.setup(context=...) or "
            f"Runtime.run); got {type(context).__name__}")
    return context
