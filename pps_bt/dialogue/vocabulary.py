"""What the robot can name: object names with their synonyms, and the typo matcher.

The parser only ever acts on an object it can name, so the vocabulary is the list of
what it may act on: the props of the thesis (§4.3.3: octopus, duck, bottle, ladybug,
box) with the words people use for them, plus whatever labels the OPC holds (objects
perception recognised or a partner taught). Typos are matched by the optimal string
alignment distance (Levenshtein plus adjacent transpositions) with a bound that grows
with the word's length, so "octopuss" is the octopus but "truck" is not the duck.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

from pps_bt.dialogue.errors import DialogueError

if TYPE_CHECKING:
    from pps_bt.knowledge import OPC

__all__ = ["DEFAULT_OBJECTS", "Vocabulary", "edit_distance", "max_typo_distance"]

DEFAULT_OBJECTS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "octopus": ("octopus", "octopuses", "octopi", "squid"),
    "duck": ("duck", "ducky", "duckie", "rubber duck", "duckling"),
    "bottle": ("bottle", "water bottle", "flask"),
    "ladybug": ("ladybug", "ladybird", "lady bug", "lady bird", "beetle"),
    "box": ("box", "carton", "package", "cube"),
})
"""The props of the thesis experiments: canonical name -> the phrases that name it."""


def edit_distance(a: str, b: str, bound: int = 3) -> int:
    """Optimal string alignment distance between ``a`` and ``b`` (insertions, deletions,
    substitutions and adjacent transpositions each cost 1); any value above ``bound`` is
    returned as ``bound + 1`` (so the caller can stop early on long words)."""
    if abs(len(a) - len(b)) > bound:
        return bound + 1
    previous2: list[int] = []
    previous = list(range(len(b) + 1))
    for i in range(1, len(a) + 1):
        current = [i] + [0] * len(b)
        for j in range(1, len(b) + 1):
            cost = 0 if a[i - 1] == b[j - 1] else 1
            value = min(previous[j] + 1, current[j - 1] + 1, previous[j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                value = min(value, previous2[j - 2] + 1)
            current[j] = value
        if min(current) > bound:
            return bound + 1
        previous2, previous = previous, current
    return min(previous[-1], bound + 1)


def max_typo_distance(word: str) -> int:
    """How many edits a typed word of this length may carry and still be matched: none
    up to 3 letters (``box`` vs ``fox``), 1 up to 6, 2 beyond."""
    if len(word) <= 3:
        return 0
    return 1 if len(word) <= 6 else 2


@dataclass(frozen=True)
class Vocabulary:
    """Object names the robot knows, each with the phrases that name it.

    Attributes:
        objects: canonical name -> phrases (one or more words, lower case) naming it.
    """

    objects: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: DEFAULT_OBJECTS)

    def __post_init__(self) -> None:
        clean: dict[str, tuple[str, ...]] = {}
        for name, phrases in self.objects.items():
            key = _phrase(name, "object name")
            words = {key, *(_phrase(p, f"synonym of {name!r}") for p in phrases)}
            clean[key] = tuple(sorted(words, key=lambda p: (-len(p.split()), p)))
        object.__setattr__(self, "objects", MappingProxyType(clean))

    def with_names(self, names: Iterable[str]) -> Vocabulary:
        """This vocabulary plus the given names (each its own synonym); names already known
        keep their synonyms. Names that are not words (ids such as ``obj_3``) are skipped."""
        merged = dict(self.objects)
        for raw in names:
            name = " ".join(raw.lower().replace("_", " ").split())
            if name and all(w.isalpha() for w in name.split()) and name not in merged:
                if not any(name in phrases for phrases in merged.values()):
                    merged[name] = (name,)
        return Vocabulary(merged)

    @classmethod
    def from_opc(cls, opc: OPC, base: Vocabulary | None = None) -> Vocabulary:
        """The default vocabulary (or ``base``) plus the labels and names of the OPC's
        objects."""
        names: list[str] = []
        for obj in opc.objects():
            names.extend(n for n in (obj.label, obj.name) if n)
        return (base or cls()).with_names(names)

    def phrases(self) -> dict[tuple[str, ...], str]:
        """Every naming phrase as a word tuple -> its canonical name."""
        return {tuple(p.split()): name for name, ps in self.objects.items() for p in ps}

    def display(self, name: str) -> str:
        """How replies write an object name (upper case, as in the thesis dialogues)."""
        return name.upper()


def _phrase(value: object, what: str) -> str:
    if not isinstance(value, str):
        raise DialogueError(f"{what} = {value!r} is not a string; give a word such as 'duck'")
    text = " ".join(value.lower().split())
    if not text or not all(w.isalpha() for w in text.split()):
        raise DialogueError(
            f"{what} = {value!r} must be one or more words of letters, e.g. 'rubber duck'")
    return text
