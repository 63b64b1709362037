"""The dialogue test set and the parser's score on it: :func:`load_cases`, :func:`score`.

The test set (``data/intents.yaml``) holds labelled phrasings: requests of every kind
with politeness, word orders, synonyms and typos, and the lines the robot must refuse
(unknown objects, two requests, negations, garbage). A case passes when the parser gives
its kind and object (and, where the case names one, its refusal reason).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.error import YAMLError

from pps_bt.dialogue.errors import DialogueFileError
from pps_bt.dialogue.intent import INTENT_KINDS, REFUSALS, Intent, IntentParser

__all__ = ["TEST_SET", "IntentCase", "Score", "load_cases", "score"]

TEST_SET = Path(__file__).resolve().parent / "data" / "intents.yaml"
"""The shipped dialogue test set."""


@dataclass(frozen=True)
class IntentCase:
    """One labelled phrasing.

    Attributes:
        text: the line; kind: the expected intent kind; object: the expected object
        (``None``: none); refusal: the expected refusal reason (``None``: not checked);
        line: its line in the file.
    """

    text: str
    kind: str
    object: str | None = None
    refusal: str | None = None
    line: int = 0

    def accepts(self, intent: Intent) -> bool:
        """Whether ``intent`` is the right reading of this case."""
        return (intent.kind == self.kind and intent.object == self.object
                and (self.refusal is None or intent.refusal == self.refusal))


@dataclass(frozen=True)
class Score:
    """How a parser did on a set of cases.

    Attributes:
        total: cases; correct: cases read right; failures: (case, what was read) for the
        others.
    """

    total: int
    correct: int
    failures: tuple[tuple[IntentCase, Intent], ...]

    @property
    def accuracy_pct(self) -> float:
        """Correct cases in percent (100 for an empty set)."""
        return 100.0 * self.correct / self.total if self.total else 100.0


def load_cases(path: str | Path = TEST_SET) -> list[IntentCase]:
    """The cases of a test-set file (``cases:`` list of {text, kind, object, refusal}).

    Raises:
        DialogueFileError: ``file:line: reason`` for a malformed case.
    """
    p = Path(path)
    try:
        doc = YAML(typ="rt").load(p.read_text(encoding="utf-8"))
    except (OSError, YAMLError) as exc:
        raise DialogueFileError(str(p), 0, f"cannot read the test set ({exc})") from exc
    cases = doc.get("cases") if isinstance(doc, CommentedMap) else None
    if not isinstance(cases, CommentedSeq):
        raise DialogueFileError(str(p), 1, "a test set needs 'cases': a list of "
                                "{text, kind, object, refusal}")
    out: list[IntentCase] = []
    for i, case in enumerate(cases):
        line = int(cases.lc.item(i)[0]) + 1
        if not isinstance(case, CommentedMap) or set(case) - {"text", "kind", "object",
                                                             "refusal"}:
            raise DialogueFileError(str(p), line, f"case {i} must be a mapping of text, "
                                    "kind, object, refusal")
        text, kind = case.get("text"), case.get("kind")
        obj, refusal = case.get("object"), case.get("refusal")
        if not isinstance(text, str) or kind not in INTENT_KINDS:
            raise DialogueFileError(str(p), line, f"case {i}: text must be a string and "
                                    f"kind one of {INTENT_KINDS}, not {kind!r}")
        if obj is not None and not isinstance(obj, str):
            raise DialogueFileError(str(p), line, f"case {i}: object = {obj!r} must be a "
                                    "string or null")
        if refusal is not None and refusal not in REFUSALS:
            raise DialogueFileError(str(p), line, f"case {i}: refusal = {refusal!r}; use "
                                    f"one of {REFUSALS}")
        out.append(IntentCase(text, str(kind), obj, refusal, line))
    return out


def score(parse: IntentParser | Callable[[str], Intent],
          cases: Iterable[IntentCase] | None = None) -> Score:
    """Score a parser (or any ``text -> Intent`` function) on ``cases`` (default: the
    shipped test set)."""
    fn = parse.parse if isinstance(parse, IntentParser) else parse
    items = list(load_cases() if cases is None else cases)
    failures = []
    for case in items:
        got = fn(case.text)
        if not case.accepts(got):
            failures.append((case, got))
    return Score(len(items), len(items) - len(failures), tuple(failures))
