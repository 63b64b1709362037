"""Playing a dialogue file's partner and judging the robot: :class:`DialoguePlayer`.

The player has no simulator: it is told the time, what the robot said and which events
happened (:meth:`DialoguePlayer.robot_said`, :meth:`DialoguePlayer.event`), and
:meth:`DialoguePlayer.due` returns the partner lines that fall due. At the end,
:meth:`DialoguePlayer.verdict` checks the robot's lines against the file's ``expect`` and
``never`` entries, the expected events, and (when the caller reports where the objects
ended) the outcomes. :func:`rehearse` plays a file against the intent parser and the
reply generator on the file's starting scene, with no robot at all: the check that a
dialogue file's expectations match what the robot would say.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass

from pps_bt.dialogue.conversation import Conversation, Utterance
from pps_bt.dialogue.intent import IntentParser
from pps_bt.dialogue.replies import respond
from pps_bt.dialogue.script import DialogueScript
from pps_bt.dialogue.vocabulary import Vocabulary

__all__ = ["Check", "DialogueVerdict", "DialoguePlayer", "rehearse"]


@dataclass(frozen=True)
class Check:
    """One thing the verdict checked.

    Attributes:
        name: what was checked (an expectation's or line's name, ``never[0]``, an event,
            ``outcome.duck``); passed: whether it held; detail: why not, or what matched;
        line: its line in the dialogue file (0 when none).
    """

    name: str
    passed: bool
    detail: str
    line: int = 0


@dataclass(frozen=True)
class DialogueVerdict:
    """The judgement of one played dialogue.

    Attributes:
        passed: every check held.
        checks: each check, in file order.
        transcript: every line said, in time order.
        unchecked: outcomes the caller did not report (not judged).
    """

    passed: bool
    checks: tuple[Check, ...]
    transcript: tuple[Utterance, ...]
    unchecked: tuple[str, ...] = ()

    def failures(self) -> list[Check]:
        """The checks that did not hold."""
        return [c for c in self.checks if not c.passed]

    def summary(self) -> str:
        """A few lines for a person: PASS/FAIL and each failed check with its line."""
        head = f"{'PASS' if self.passed else 'FAIL'}: {len(self.checks)} checks, " \
               f"{len(self.failures())} failed"
        rows = [f"  line {c.line}: {c.name}: {c.detail}" for c in self.failures()]
        if self.unchecked:
            rows.append(f"  not checked (not reported): {', '.join(self.unchecked)}")
        return "\n".join([head, *rows])


class DialoguePlayer:
    """The scripted partner of one dialogue file.

    Lines are said in file order; a line falls due ``delay`` after its trigger (``at``: a
    time; ``after_robot``: a robot line matching the pattern; ``after_event``: the event;
    ``after_line``: that line said) and never before the line above it. A trigger only
    counts once the line above has been said ("the robot answered the request").

    Args:
        script: the validated dialogue file.
    """

    def __init__(self, script: DialogueScript) -> None:
        self.script = script
        self._robot: list[Utterance] = []
        self._events: list[tuple[str, float]] = []
        self._said: dict[str, float] = {}
        self._next = 0
        self._patterns = {p.name: re.compile(p.after_robot, re.IGNORECASE)
                          for p in script.lines if p.after_robot is not None}

    def robot_said(self, text: str, time_s: float) -> None:
        """Record a robot line (what ``after_robot`` triggers and the verdict see)."""
        self._robot.append(Utterance("robot", text, time_s))

    def event(self, name: str, time_s: float) -> None:
        """Record a named event (a sub-task outcome) at ``time_s`` [s]."""
        self._events.append((name, float(time_s)))

    def _trigger_time(self, index: int) -> float | None:
        line = self.script.lines[index]
        floor = self._said[self.script.lines[index - 1].name] if index else 0.0
        if line.at_s is not None:
            return max(line.at_s + line.delay_s, floor)
        if line.after_line is not None:
            return max(self._said[line.after_line] + line.delay_s, floor)
        if line.after_robot is not None:
            pattern = self._patterns[line.name]
            hits = [u.time_s for u in self._robot
                    if u.time_s >= floor and pattern.search(u.text)]
        else:
            hits = [t for n, t in self._events if n == line.after_event and t >= floor]
        return min(hits) + line.delay_s if hits else None

    def due(self, time_s: float) -> list[Utterance]:
        """The partner lines that fall due by ``time_s`` [s], each returned once, stamped
        with the time they fell due."""
        out: list[Utterance] = []
        while self._next < len(self.script.lines):
            when = self._trigger_time(self._next)
            if when is None or when > time_s:
                break
            line = self.script.lines[self._next]
            self._said[line.name] = when
            out.append(Utterance("partner", line.text, when, line.name))
            self._next += 1
        return out

    @property
    def finished(self) -> bool:
        """Every partner line has been said."""
        return self._next == len(self.script.lines)

    def next_due_s(self) -> float | None:
        """When the next line falls due if nothing else happens (``None``: it waits for
        the robot or an event, or every line was said)."""
        if self.finished:
            return None
        return self._trigger_time(self._next)

    def verdict(self, places: Mapping[str, str] | None = None) -> DialogueVerdict:
        """Judge the dialogue so far.

        Args:
            places: where each object ended (object -> one of
                :data:`~pps_bt.dialogue.script.PLACES`), from the sim or the OPC; the
                file's outcomes not in it are listed as unchecked.
        """
        s = self.script
        checks: list[Check] = []
        for line in s.lines:
            if line.name in self._said:
                checks.append(Check(line.name, True, f"said at {self._said[line.name]:.2f} s",
                                    line.line))
            else:
                checks.append(Check(line.name, False, "never said: its trigger did not "
                                    "happen", line.line))
        robot = sorted(self._robot, key=lambda u: u.time_s)
        cursor = 0
        for exp in s.expect:
            start = 0.0
            if exp.after is not None:
                if exp.after not in self._said:
                    checks.append(Check(exp.name, False, f"the line {exp.after!r} it "
                                        "answers was never said", exp.line))
                    continue
                start = self._said[exp.after]
            end = math.inf if exp.within_s is None else start + exp.within_s
            pattern = re.compile(exp.pattern, re.IGNORECASE)
            found = None
            for k in range(cursor, len(robot)):
                u = robot[k]
                if start <= u.time_s <= end and pattern.search(u.text):
                    found = k
                    break
            if found is None:
                said = [f"{u.time_s:.2f} s {u.text!r}" for u in robot[cursor:]
                        if u.time_s >= start] or ["nothing"]
                window = "" if exp.within_s is None else f" within {exp.within_s:g} s"
                checks.append(Check(exp.name, False, f"expected /{exp.pattern}/"
                                    f"{window} after {exp.after or 'the start'}; the robot "
                                    f"said {'; '.join(said)}", exp.line))
            else:
                cursor = found + 1
                checks.append(Check(exp.name, True, f"{robot[found].text!r} at "
                                    f"{robot[found].time_s:.2f} s", exp.line))
        for i, pat in enumerate(s.never):
            bad = [u for u in robot if re.search(pat, u.text, re.IGNORECASE)]
            checks.append(Check(f"never[{i}]", not bad, f"the robot said {bad[0].text!r}"
                                if bad else f"never said /{pat}/"))
        seen = {n for n, _ in self._events}
        for name in s.events:
            checks.append(Check(f"event.{name}", name in seen,
                                "happened" if name in seen else "did not happen"))
        unchecked: list[str] = []
        for obj, place in s.outcomes.items():
            if places is None or obj not in places:
                unchecked.append(obj)
                continue
            got = places[obj]
            checks.append(Check(f"outcome.{obj}", got == place,
                                f"{obj} ended in {got}, expected {place}"))
        transcript = sorted([*robot, *(Utterance("partner", ln.text, self._said[ln.name],
                                                 ln.name)
                                       for ln in s.lines if ln.name in self._said)],
                            key=lambda u: (u.time_s, u.speaker != "partner"))
        return DialogueVerdict(all(c.passed for c in checks), tuple(checks),
                               tuple(transcript), tuple(unchecked))


def rehearse(script: DialogueScript, events: Mapping[str, float] | None = None,
             reply_delay_s: float = 0.5, step_s: float = 0.1,
             end_s: float = 120.0) -> DialogueVerdict:
    """Play ``script`` against the parser and the reply generator on its starting scene
    (:meth:`DialogueScript.build_opc`): each partner line heard is answered
    ``reply_delay_s`` later, ``events`` (name -> time [s]) happen at their times.

    The robot acts on nothing here (no object moves), so outcomes stay unchecked; this
    checks that the file's expected lines are what the robot would say.
    """
    opc = script.build_opc()
    vocabulary = Vocabulary.from_opc(opc)
    parser = IntentParser(vocabulary)
    player = DialoguePlayer(script)
    talk = Conversation(player)
    pending = sorted((t, n) for n, t in (events or {}).items())
    answers: list[tuple[float, str]] = []
    steps = int(round(end_s / step_s))
    for k in range(steps + 1):
        now = k * step_s
        while pending and pending[0][0] <= now + 1e-9:
            t, n = pending.pop(0)
            talk.event(n, t)
        while answers and answers[0][0] <= now + 1e-9:
            t, text = answers.pop(0)
            talk.say(text, t)
        for line in talk.hear(now):
            intent = parser.parse(line.text)
            answer = respond(opc, intent, vocabulary)
            if answer.action == "label" and intent.object is not None:
                parser = parser.with_names([intent.object])  # the new name is known now
                vocabulary = parser.vocabulary
            answers.append((line.time_s + reply_delay_s, answer.text))
            answers.sort()
        if player.finished and not answers and not pending:
            break
    opc.close()
    return player.verdict()
