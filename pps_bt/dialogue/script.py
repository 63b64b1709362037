"""Dialogue files: :class:`DialogueScript` and :func:`load_script`.

A dialogue file (YAML) scripts the partner's side of an interaction and what the robot
is expected to answer; ``docs/dialogue.md`` describes every key. The loader reads it with
ruamel.yaml (which keeps line numbers) and refuses any file it cannot run exactly as
written, with ``file:line: reason``: unknown keys, wrong types, missing lines, regular
expressions that do not compile, negative times, duplicate names, references to lines
that do not exist (or come later), unknown places.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.error import MarkedYAMLError, YAMLError

from pps_bt.dialogue.errors import DialogueFileError
from pps_bt.knowledge import AREAS, OPC, Agent, Object, Relation

__all__ = ["PLACES", "PartnerLine", "Expectation", "WorldObject", "DialogueScript",
           "load_script", "parse_script", "SCRIPTS_DIR", "shipped_scripts"]

SCRIPTS_DIR = Path(__file__).resolve().parent / "scripts"
"""The dialogue files shipped with the package (the two §4.3 dialogues and more)."""

PLACES: tuple[str, ...] = ("basket", "partner_hand", "robot_hand", "robot_table",
                           "human_table")
"""Where an expected outcome may put an object."""

_TOP = ("name", "description", "world", "lines", "expect", "never", "outcomes", "events")
_LINE = ("name", "say", "at", "after_robot", "after_event", "after_line", "delay")
_TRIGGERS = ("at", "after_robot", "after_event", "after_line")
_EXPECT = ("name", "robot", "after", "within")
_OBJECT = ("name", "label", "area", "holder", "in_basket")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class PartnerLine:
    """One line the scripted partner says.

    Lines are said in file order; a line falls due ``delay_s`` after its trigger, and
    never before the line above it was said.

    Attributes:
        name: unique within the file.
        text: what the partner says.
        at_s: trigger: this time [s] from the start.
        after_robot: trigger: a regular expression (case-insensitive search) on a robot
            line said after the line above.
        after_event: trigger: an event name (e.g. ``receive.success``) after the line above.
        after_line: trigger: the name of an earlier line (it was said).
        delay_s: wait after the trigger [s].
        line: 1-based line in the file.
    """

    name: str
    text: str
    at_s: float | None = None
    after_robot: str | None = None
    after_event: str | None = None
    after_line: str | None = None
    delay_s: float = 0.0
    line: int = 0


@dataclass(frozen=True)
class Expectation:
    """A robot line the script expects, checked in file order.

    Attributes:
        name: unique within the file.
        pattern: a regular expression the robot line must contain (case-insensitive).
        after: the partner line it answers (it must come after that line was said).
        within_s: at most this long after ``after`` (or the start) [s].
        line: 1-based line in the file.
    """

    name: str
    pattern: str
    after: str | None = None
    within_s: float | None = None
    line: int = 0


@dataclass(frozen=True)
class WorldObject:
    """An object of the scene the dialogue starts in (for rehearsal without a sim).

    Attributes:
        name: OPC name; label: its label (default: the name); area: human/robot/shared/
        unreachable; holder: ``partner`` or ``icub`` when held; in_basket: lies in it.
    """

    name: str
    label: str | None = None
    area: str | None = None
    holder: str | None = None
    in_basket: bool = False


@dataclass(frozen=True)
class DialogueScript:
    """A validated dialogue file.

    Attributes:
        name: the dialogue's name; description: free text.
        lines: the partner's lines in file order; expect: the robot's expected lines.
        never: patterns no robot line may contain.
        outcomes: object -> the place (:data:`PLACES`) it must end in.
        events: event names that must happen.
        world: the starting scene.
        path: where it was read from.
    """

    name: str
    lines: tuple[PartnerLine, ...]
    expect: tuple[Expectation, ...] = ()
    never: tuple[str, ...] = ()
    outcomes: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    events: tuple[str, ...] = ()
    world: tuple[WorldObject, ...] = ()
    description: str = ""
    path: str = "<string>"

    def build_opc(self, source: str = "dialogue.world") -> OPC:
        """A fresh in-memory OPC holding the starting scene: agents ``partner`` and
        ``icub``, each object with its area, holder (``holds`` relation) and basket."""
        opc = OPC()
        opc.add(Agent(name="partner"), source=source)
        opc.add(Agent(name="icub"), source=source)
        opc.add(Object(name="basket", label="basket", area="robot"), source=source)
        for obj in self.world:
            props = {"in_basket": True} if obj.in_basket else {}
            opc.add(Object(name=obj.name, label=obj.label or obj.name,
                           area=obj.area,  # type: ignore[arg-type]
                           properties=props), source=source)
            if obj.holder is not None:
                opc.add(Relation(subject=obj.holder, verb="holds", object=obj.name),
                        source=source)
            if obj.in_basket:
                opc.add(Relation(subject=obj.name, verb="in", object="basket"),
                        source=source)
        return opc


def load_script(path: str | Path) -> DialogueScript:
    """Read and validate a dialogue file.

    Raises:
        DialogueFileError: ``file:line: reason`` for the first problem found.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DialogueFileError(str(p), 0, f"cannot read the file ({exc})") from exc
    return parse_script(text, str(p))


def shipped_scripts() -> list[Path]:
    """The dialogue files shipped in :data:`SCRIPTS_DIR`, by name."""
    return sorted(SCRIPTS_DIR.glob("*.yaml"))


class _Reader:
    """Validates one parsed YAML document, raising with the line of the bad value."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, line: int, reason: str) -> DialogueFileError:
        return DialogueFileError(self.path, line, reason)

    @staticmethod
    def key_line(node: CommentedMap, key: str) -> int:
        try:
            return int(node.lc.key(key)[0]) + 1
        except (KeyError, TypeError, AttributeError):
            return int(getattr(node.lc, "line", -1)) + 1

    @staticmethod
    def item_line(node: CommentedSeq, index: int) -> int:
        try:
            return int(node.lc.item(index)[0]) + 1
        except (KeyError, TypeError, AttributeError, IndexError):
            return int(getattr(node.lc, "line", -1)) + 1

    def mapping(self, node: Any, line: int, what: str, allowed: tuple[str, ...]) -> CommentedMap:
        if not isinstance(node, CommentedMap):
            raise self.fail(line, f"{what} must be a mapping (key: value), not "
                            f"{_type(node)}")
        for key in node:
            if key not in allowed:
                raise self.fail(self.key_line(node, key),
                                f"unknown key {key!r} in {what}; allowed: {', '.join(allowed)}")
        return node

    def text(self, node: CommentedMap, key: str, what: str, required: bool = False) -> str | None:
        if key not in node or node[key] is None:
            if required:
                raise self.fail(self.key_line(node, key) if key in node else
                                int(node.lc.line) + 1, f"{what} lacks {key!r}")
            return None
        value = node[key]
        if not isinstance(value, str) or not value.strip():
            raise self.fail(self.key_line(node, key),
                            f"{what}.{key} must be a non-empty string, not {_show(value)}")
        return str(value)

    def name(self, node: CommentedMap, what: str, seen: dict[str, int]) -> str:
        value = self.text(node, "name", what, required=True)
        assert value is not None
        line = self.key_line(node, "name")
        if not _NAME.match(value):
            raise self.fail(line, f"{what}.name = {value!r}: use letters, digits, _ . - "
                            "(starting with a letter)")
        if value in seen:
            raise self.fail(line, f"duplicate name {value!r} (first at line {seen[value]}); "
                            "give each line and expectation its own name")
        seen[value] = line
        return value

    def time(self, node: CommentedMap, key: str, what: str) -> float | None:
        if key not in node or node[key] is None:
            return None
        value = node[key]
        line = self.key_line(node, key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(line, f"{what}.{key} must be a number of seconds, not "
                            f"{_show(value)}")
        if not math.isfinite(float(value)) or float(value) < 0:
            raise self.fail(line, f"{what}.{key} = {value} must be a finite time >= 0 [s]")
        return float(value)

    def regex(self, node: CommentedMap, key: str, what: str,
              required: bool = False) -> str | None:
        value = self.text(node, key, what, required)
        if value is not None:
            try:
                re.compile(value)
            except re.error as exc:
                raise self.fail(self.key_line(node, key),
                                f"{what}.{key} = {value!r} is not a valid regular "
                                f"expression ({exc}); escape . ? ( ) with a backslash") from exc
        return value


def parse_script(text: str, path: str = "<string>") -> DialogueScript:
    """Validate the text of a dialogue file (``path`` names it in errors).

    Raises:
        DialogueFileError: ``file:line: reason`` for the first problem found.
    """
    rd = _Reader(path)
    try:
        doc = YAML(typ="rt").load(text)
    except MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 0
        raise rd.fail(line, f"not valid YAML: {exc.problem or exc}") from exc
    except YAMLError as exc:
        raise rd.fail(0, f"not valid YAML: {exc}") from exc
    if doc is None:
        raise rd.fail(1, "the file is empty; a dialogue needs at least 'name' and 'lines'")
    top = rd.mapping(doc, 1, "the dialogue", _TOP)
    seen: dict[str, int] = {}
    name = rd.name(top, "the dialogue", {})
    description = rd.text(top, "description", "the dialogue") or ""

    raw_lines = top.get("lines")
    if "lines" not in top or not isinstance(raw_lines, CommentedSeq) or not raw_lines:
        line = rd.key_line(top, "lines") if "lines" in top else 1
        raise rd.fail(line, "the dialogue needs 'lines': a non-empty list of the partner's "
                      "lines (each with name, say and one trigger: at, after_robot, "
                      "after_event or after_line)")
    lines: list[PartnerLine] = []
    for i, node in enumerate(raw_lines):
        where = rd.item_line(raw_lines, i)
        m = rd.mapping(node, where, f"lines[{i}]", _LINE)
        what = f"lines[{i}]"
        line_name = rd.name(m, what, seen)
        say = rd.text(m, "say", what, required=True)
        assert say is not None
        triggers = [k for k in _TRIGGERS if k in m and m[k] is not None]
        if len(triggers) != 1:
            raise rd.fail(where, f"{what} ({line_name!r}) needs exactly one trigger of "
                          f"{', '.join(_TRIGGERS)}; it has {triggers or 'none'}")
        after_line = rd.text(m, "after_line", what)
        if after_line is not None and after_line not in {p.name for p in lines}:
            raise rd.fail(rd.key_line(m, "after_line"),
                          f"{what}.after_line = {after_line!r} names no earlier line; "
                          f"earlier lines: {[p.name for p in lines]}")
        lines.append(PartnerLine(
            name=line_name, text=say, at_s=rd.time(m, "at", what),
            after_robot=rd.regex(m, "after_robot", what),
            after_event=rd.text(m, "after_event", what), after_line=after_line,
            delay_s=rd.time(m, "delay", what) or 0.0, line=where))

    expect: list[Expectation] = []
    raw_expect = top.get("expect")
    if raw_expect is not None:
        if not isinstance(raw_expect, CommentedSeq):
            raise rd.fail(rd.key_line(top, "expect"), "'expect' must be a list of "
                          f"{{name, robot, after, within}}, not {_type(raw_expect)}")
        names = {p.name for p in lines}
        for i, node in enumerate(raw_expect):
            where = rd.item_line(raw_expect, i)
            what = f"expect[{i}]"
            m = rd.mapping(node, where, what, _EXPECT)
            exp_name = rd.name(m, what, seen)
            pattern = rd.regex(m, "robot", what, required=True)
            assert pattern is not None
            after = rd.text(m, "after", what)
            if after is not None and after not in names:
                raise rd.fail(rd.key_line(m, "after"), f"{what}.after = {after!r} names no "
                              f"partner line; lines: {sorted(names)}")
            expect.append(Expectation(exp_name, pattern, after, rd.time(m, "within", what),
                                      where))

    never: list[str] = []
    raw_never = top.get("never")
    if raw_never is not None:
        if not isinstance(raw_never, CommentedSeq):
            raise rd.fail(rd.key_line(top, "never"), "'never' must be a list of regular "
                          f"expressions, not {_type(raw_never)}")
        for i, value in enumerate(raw_never):
            line = rd.item_line(raw_never, i)
            if not isinstance(value, str) or not value:
                raise rd.fail(line, f"never[{i}] must be a non-empty string, not "
                              f"{_show(value)}")
            try:
                re.compile(value)
            except re.error as exc:
                raise rd.fail(line, f"never[{i}] = {value!r} is not a valid regular "
                              f"expression ({exc})") from exc
            never.append(value)

    world: list[WorldObject] = []
    raw_world = top.get("world")
    if raw_world is not None:
        wm = rd.mapping(raw_world, rd.key_line(top, "world"), "world", ("objects",))
        objs = wm.get("objects")
        if not isinstance(objs, CommentedSeq):
            raise rd.fail(rd.key_line(wm, "objects") if "objects" in wm else
                          rd.key_line(top, "world"), "world.objects must be a list")
        taken: dict[str, int] = {}
        for i, node in enumerate(objs):
            where = rd.item_line(objs, i)
            what = f"world.objects[{i}]"
            m = rd.mapping(node, where, what, _OBJECT)
            obj_name = rd.name(m, what, taken)
            area = rd.text(m, "area", what)
            if area is not None and area not in AREAS:
                raise rd.fail(rd.key_line(m, "area"), f"{what}.area = {area!r}; use one "
                              f"of {', '.join(AREAS)}")
            holder = rd.text(m, "holder", what)
            if holder is not None and holder not in ("partner", "icub"):
                raise rd.fail(rd.key_line(m, "holder"), f"{what}.holder = {holder!r}; use "
                              "partner or icub")
            in_basket = m.get("in_basket", False)
            if not isinstance(in_basket, bool):
                raise rd.fail(rd.key_line(m, "in_basket"), f"{what}.in_basket must be true "
                              f"or false, not {_show(in_basket)}")
            world.append(WorldObject(obj_name, rd.text(m, "label", what), area, holder,
                                     in_basket))

    outcomes: dict[str, str] = {}
    raw_out = top.get("outcomes")
    if raw_out is not None:
        om = rd.mapping(raw_out, rd.key_line(top, "outcomes"), "outcomes",
                        tuple(str(k) for k in raw_out) if isinstance(raw_out, CommentedMap)
                        else ())
        for key in om:
            value = om[key]
            if not isinstance(value, str) or value not in PLACES:
                raise rd.fail(rd.key_line(om, key), f"outcomes.{key} = {_show(value)}; "
                              f"use one of {', '.join(PLACES)}")
            outcomes[str(key)] = value

    events: list[str] = []
    raw_events = top.get("events")
    if raw_events is not None:
        if not isinstance(raw_events, CommentedSeq):
            raise rd.fail(rd.key_line(top, "events"), "'events' must be a list of event "
                          f"names, not {_type(raw_events)}")
        for i, value in enumerate(raw_events):
            if not isinstance(value, str) or not value:
                raise rd.fail(rd.item_line(raw_events, i), f"events[{i}] must be a "
                              f"non-empty string, not {_show(value)}")
            events.append(value)

    return DialogueScript(name=name, lines=tuple(lines), expect=tuple(expect),
                          never=tuple(never), outcomes=MappingProxyType(outcomes),
                          events=tuple(events), world=tuple(world),
                          description=description, path=path)


def _type(value: object) -> str:
    if isinstance(value, CommentedMap):
        return "a mapping"
    if isinstance(value, CommentedSeq):
        return "a list"
    return "nothing" if value is None else f"{type(value).__name__} {value!r}"


def _show(value: object) -> str:
    return _type(value)
