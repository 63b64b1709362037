"""From a line of text to what the partner asked for: :class:`Intent` and :class:`IntentParser`.

The parser is a small rule-based reader, not a statistical model, because the robot must
never act on a guess: every rule that leads to an action names its cue words ("give me",
"take it from me", "in the basket", "this is a"), and a line that fits no rule, fits two,
names an object the robot does not know or negates its request is refused with the reason
(``Intent.refusal``) the reply generator turns into a polite answer.

The steps, in order:

1. normalise: lower case, curly quotes, contractions ("don't" -> "do not"), "i-cub";
2. correct typos word by word against the known words (:mod:`.vocabulary` distances);
3. find the object phrases ("rubber duck" -> duck) and replace each by a placeholder;
4. strip greetings, politeness frames ("could you please", "help me"), articles and
   colours;
5. match the cue families (stop, teach, put in the basket, take, give, greet) and resolve
   the few legitimate combinations ("take the duck and put it in the basket" is one
   request); anything else with two families or two objects is two requests.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

from pps_bt.dialogue.vocabulary import Vocabulary, edit_distance, max_typo_distance

__all__ = ["INTENT_KINDS", "REFUSALS", "Intent", "IntentKind", "IntentParser", "Refusal",
           "MAX_LINE_LENGTH", "MIN_CONFIDENCE"]

IntentKind = Literal["give", "put_in_basket", "take", "teach", "stop", "greet", "unknown"]
INTENT_KINDS: tuple[IntentKind, ...] = (
    "give", "put_in_basket", "take", "teach", "stop", "greet", "unknown")

Refusal = Literal["empty", "garbage", "too_long", "unknown_request", "unknown_object",
                  "no_object", "two_requests", "negated", "question", "not_a_container",
                  "unsure", "bad_label"]
REFUSALS: tuple[Refusal, ...] = (
    "empty", "garbage", "too_long", "unknown_request", "unknown_object", "no_object",
    "two_requests", "negated", "question", "not_a_container", "unsure", "bad_label")

MAX_LINE_LENGTH = 300
"""Longer lines are refused (``too_long``): nobody asks a robot for one thing in more."""

MIN_CONFIDENCE = 0.55
"""Below this (typos, stray words) the parser refuses (``unsure``) instead of acting."""


@dataclass(frozen=True)
class Intent:
    """What one line was understood as.

    Attributes:
        kind: the request; ``unknown`` for anything the robot will not act on.
        object: the canonical object name (``give``/``put_in_basket``/``take``; ``None``
            for "it"/"this": the object in the partner's hand), or the label taught
            (``teach``); ``None`` otherwise.
        confidence: in [0, 1]; below :data:`MIN_CONFIDENCE` for every ``unknown``.
        matched: the (corrected) words the decision rests on, in line order.
        text: the line as given.
        refusal: why an ``unknown`` was refused (one of :data:`REFUSALS`), else ``None``.
        asked: for a refusal, the request the line seemed to make (``give`` for "give me
            the banana"), else ``None``.
        word: the unrecognised object word of an ``unknown_object`` refusal.
        corrections: (typed, read as) for each corrected typo.
    """

    kind: IntentKind
    object: str | None = None
    confidence: float = 0.0
    matched: tuple[str, ...] = ()
    text: str = ""
    refusal: Refusal | None = None
    asked: IntentKind | None = None
    word: str | None = None
    corrections: tuple[tuple[str, str], ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The intent as plain JSON values."""
        return {"kind": self.kind, "object": self.object,
                "confidence": round(self.confidence, 3), "matched": list(self.matched),
                "refusal": self.refusal, "asked": self.asked, "word": self.word,
                "corrections": [list(c) for c in self.corrections], "text": self.text}


# -- word lists ---------------------------------------------------------------------------

_CONTRACTIONS = (
    (r"\bcan'?t\b", "can not"), (r"\bwon'?t\b", "will not"), (r"\bdon'?t\b", "do not"),
    (r"\bdoesn'?t\b", "does not"), (r"\bdidn'?t\b", "did not"), (r"\bisn'?t\b", "is not"),
    (r"\baren'?t\b", "are not"), (r"\bshouldn'?t\b", "should not"),
    (r"\bcouldn'?t\b", "could not"), (r"\bwouldn'?t\b", "would not"), (r"n't\b", " not"),
    (r"\bgimme\b", "give me"), (r"\bwanna\b", "want to"), (r"\bgonna\b", "going to"),
    (r"\bi'?m\b", "i am"), (r"\bi'?ll\b", "i will"), (r"\bi'?d\b", "i would"),
    (r"\byou'?ll\b", "you will"), (r"\bwe'?ll\b", "we will"), (r"\blet'?s\b", "let us"),
    (r"\bit's\b", "it is"),
    (r"\b(this|that|what|here|there|who|where)'?s\b", r"\1 is"), (r"'re\b", " are"),
    (r"'ve\b", " have"), (r"'ll\b", " will"), (r"'d\b", " would"), (r"'s\b", ""),
    (r"\bi[ -]cub\b", "icub"), (r"\bplz\b|\bpls\b", "please"), (r"\bu\b", "you"),
    (r"\bthx\b", "thanks"), (r"\bteh\b", "the"), (r"\byuo\b", "you"), (r"\bnad\b|\badn\b", "and"),
    (r"\bmee\b", "me"), (r"\bthe the\b", "the"),
)
_CONTRACTION_RES = tuple((re.compile(p), r) for p, r in _CONTRACTIONS)

GREETINGS = frozenset(
    "hi hello hey hallo hiya howdy greetings icub robot buddy friend dear morning afternoon "
    "evening good there yo".split())
_GREETING_ONLY = frozenset(
    "hi hello hey hallo hiya howdy greetings icub robot buddy friend dear good morning "
    "afternoon evening there yo how are you doing nice to meet is it going what up".split())
CONTAINERS = frozenset({"basket", "bin", "bucket", "container", "crate"})
COLOURS = frozenset(
    "yellow red green blue orange white black pink purple brown grey gray violet "
    "colourful colorful".split())
ARTICLES = frozenset({"a", "an", "the", "my", "your", "our", "some"})
SIZES = frozenset("small little big large tiny cute plastic toy".split())
FILLERS = frozenset(
    "please kindly just now quickly again also ok okay so um uh erm hmm well maybe actually "
    "really oh ah right sir quick fast soon then thanks thank".split())
PRONOUNS = frozenset({"it", "this", "that", "them", "these", "those", "one", "thing"})
_STOP_WORDS = frozenset({"stop", "halt", "freeze", "abort", "cancel", "enough", "wait"})

_CUE_WORDS = frozenset(
    "give hand pass bring fetch get take grab put drop place throw toss send receive "
    "collect catch called named call name basket bin bucket container stop halt freeze "
    "abort cancel enough wait please could would have want need like icub hello teach "
    "this that here".split()) | CONTAINERS
_COMMON = frozenset(
    """a an the my your our some it its this that these those them one thing things i me you
    we us he she they him her his hers mine yours is are am be was were been being do does
    did not no never yes can could would will shall should may might must have has had
    want need like love wish to from of in into inside on onto off out over under at by with
    for and or but then so if what where who which how why when there here up down now
    please thanks thank good great nice fine ok okay hi hello hey help let go going come
    see look show tell say said know think mean make made hold keep leave move moving
    stay still back away around table side top front left right hand hands arm finger
    called named name call meet is time again just only also very too much many more
    all any every each other another new old big small same different first last
    something anything nothing everything someone anyone person partner robot icub
    am doing done well sure really maybe actually bit lot kind mind sorry excuse
    giving taking putting dropping holding bringing handing passing give take put drop
    pass hand bring fetch get got grab place throw toss send receive collect catch
    stop halt freeze abort cancel enough wait careful slowly fast quick quickly
    basket bin bucket box container crate teach learn remember called object toy
    red green blue yellow orange white black pink purple brown grey gray little tiny
    large cute plastic rubber water lady bird bug""".split())


@dataclass(frozen=True)
class _Reading:
    """The normalised line: tokens after typo correction, with the object slots."""

    tokens: tuple[str, ...]
    objects: tuple[str, ...]
    corrections: tuple[tuple[str, str], ...]
    penalty: float
    question: bool
    known_share: float
    ambiguous: frozenset[str]


@dataclass
class IntentParser:
    """Reads a line of text into an :class:`Intent`.

    Args:
        vocabulary: the objects the robot can name (``Vocabulary.from_opc(opc)`` adds the
            OPC's labels to the thesis props).
    """

    vocabulary: Vocabulary = field(default_factory=Vocabulary)

    def __post_init__(self) -> None:
        # a container is where objects go, never an object to hand over
        self._phrases = {p: name for p, name in self.vocabulary.phrases().items()
                         if not CONTAINERS & set(p) and name not in CONTAINERS}
        self._max_phrase = max((len(p) for p in self._phrases), default=1)
        object_words = {w for p in self._phrases for w in p}
        self._known = _COMMON | _CUE_WORDS | object_words | GREETINGS
        self._targets = tuple(sorted(_CUE_WORDS | object_words | {"icub"}))
        self._object_words = frozenset(object_words)
        self._four_letter = tuple(w for w in self._targets if len(w) == 4)
        self._group = {w: name for p, name in self._phrases.items() for w in p}
        self._cache: dict[str, str | None] = {}
        self._ambiguous: set[str] = set()

    def clear_cache(self) -> None:
        """Forget the typo corrections looked up so far (they are cached per word)."""
        self._cache.clear()
        self._ambiguous.clear()

    def with_names(self, names: Iterable[str]) -> IntentParser:
        """A parser whose vocabulary also holds ``names`` (e.g. labels just taught)."""
        return IntentParser(self.vocabulary.with_names(names))

    # -- reading --------------------------------------------------------------------------

    def _correct(self, token: str) -> tuple[str, int]:
        """The known word ``token`` stands for and the edits it took (0: already known)."""
        if token in self._known or not token.isalpha():
            return token, 0
        if token in self._cache:
            hit = self._cache[token]
            return (token, -1 if token in self._ambiguous else 0) if hit is None else (
                hit, edit_distance(token, hit))
        bound = max_typo_distance(token)
        candidates = self._targets
        if bound == 0 and len(token) == 3:  # "duk", "giv": one letter short of a 4-letter word
            bound, candidates = 1, self._four_letter
        best: list[tuple[int, str]] = []
        for word in candidates:
            if bound and abs(len(word) - len(token)) <= bound:
                d = edit_distance(token, word, bound)
                if d <= bound:
                    best.append((d, word))
        best.sort()
        hit = None
        if best:
            closest = [w for d, w in best if d == best[0][0]]
            if len({self._group.get(w, w) for w in closest}) == 1:  # "octopuss": one object
                hit = closest[0]
            else:
                self._ambiguous.add(token)  # "plase": please or place? neither
        self._cache[token] = hit
        if hit is None:
            return token, -1 if token in self._ambiguous else 0
        return hit, best[0][0]

    def _read(self, text: str) -> _Reading:
        line = text.lower().replace("\u2019", "'").replace("\u2018", "'")
        for pattern, repl in _CONTRACTION_RES:
            line = pattern.sub(repl, line)
        question = "?" in line
        raw = re.findall(r"[a-z]+|[0-9]+|[,.;!?]", line)
        tokens: list[str] = []
        corrections: list[tuple[str, str]] = []
        ambiguous: list[str] = []
        penalty = 1.0
        known = 0
        words = 0
        for tok in raw:
            if not tok[0].isalpha():
                tokens.append(tok if tok[0].isdigit() else ",")
                continue
            words += 1
            fixed, d = self._correct(tok)
            if d < 0:
                ambiguous.append(tok)
                penalty *= 0.9
            elif d:
                corrections.append((tok, fixed))
                penalty *= 1.0 - 0.1 * d
            if fixed in self._known:
                known += 1
            tokens.append(fixed)
        # object phrases, longest first: "rubber duck" before "duck"
        out: list[str] = []
        objects: list[str] = []
        i = 0
        while i < len(tokens):
            for n in range(min(self._max_phrase, len(tokens) - i), 0, -1):
                name = self._phrases.get(tuple(tokens[i:i + n]))
                if name is not None:
                    out.append("OBJ")
                    objects.append(name)
                    i += n
                    break
            else:
                out.append(tokens[i])
                i += 1
        return _Reading(tuple(out), tuple(objects), tuple(corrections), penalty, question,
                        known / words if words else 0.0, frozenset(ambiguous))

    # -- parsing --------------------------------------------------------------------------

    def parse(self, text: str) -> Intent:
        """The intent of one line (never raises on any string)."""
        if not isinstance(text, str):
            return Intent("unknown", text=repr(text), refusal="garbage")
        if not text.strip():
            return Intent("unknown", text=text, refusal="empty")
        if len(text) > MAX_LINE_LENGTH:
            return Intent("unknown", text=text, refusal="too_long")
        r = self._read(text)
        words = [t for t in r.tokens if t not in {","}]
        if not [t for t in words if not t.isdigit()] or r.known_share < 0.3:
            return Intent("unknown", text=text, refusal="garbage",
                          corrections=r.corrections)
        intent = self._decide(r, text)
        if intent.kind != "unknown" and intent.confidence < MIN_CONFIDENCE:
            return Intent("unknown", text=text, confidence=intent.confidence,
                          matched=intent.matched, refusal="unsure", asked=intent.kind,
                          corrections=r.corrections)
        return intent

    def _decide(self, r: _Reading, text: str) -> Intent:
        tokens = list(r.tokens)
        s = " ".join(tokens)
        s = re.sub(r"\s*,\s*", " , ", s)
        core = _strip_frames(s)
        bare = " ".join(t for t in core.split()
                        if t not in ARTICLES | COLOURS | SIZES | FILLERS and t != ",")
        negated = bool(re.search(r"\b(not|never)\b|\bno\b(?! one)", bare))

        def done(kind: IntentKind, obj: str | None, base: float, cue: Iterable[str],
                 refusal: Refusal | None = None, asked: IntentKind | None = None,
                 word: str | None = None) -> Intent:
            matched = tuple(dict.fromkeys([*cue, *r.objects]))
            conf = base * r.penalty
            if kind == "unknown":
                conf = min(conf, 0.3) if refusal not in {"empty", "garbage"} else 0.0
            return Intent(kind, obj, round(conf, 3), matched, text, refusal, asked, word,
                          r.corrections)

        # stop wins over everything: stopping is never the wrong action
        stops = [t for t in bare.split() if t in _STOP_WORDS]
        if re.search(r"\b(do not|never) (stop|halt|freeze|wait|cancel|abort)\b", bare):
            return done("unknown", None, 0.2, ["not", "stop"], "negated", "stop")
        if stops or re.search(r"\b(do not move|hold on|hold it|stay still|no more)\b", bare):
            return done("stop", None, 0.98, stops or ["stop"])

        objects = list(dict.fromkeys(r.objects))
        if not bare.strip() or all(t in _GREETING_ONLY for t in bare.split()):
            if all(t in _GREETING_ONLY for t in s.replace(",", " ").split()):
                return done("greet", None, 0.95, [t for t in s.split() if t in GREETINGS])
        if re.fullmatch(r"(thank you|thanks)( very much| a lot| so much)?( icub| robot)?",
                        s.replace(" , ", " ").replace(" ,", "").strip(" ,")):
            return done("greet", None, 0.95, ["thanks"])
        if re.match(r"^((where|what|who|which|how|why|when) (is|are|was|do|does|did|can|about)|"
                    r"(is|are|was|do|does|did)(?! not)|where)\b", bare):
            return done("unknown", None, 0.2, [], "question",
                        word=None if objects else None)

        families: dict[str, tuple[float, list[str]]] = {}
        teach = _teach_label(core, bare)
        if teach is not None:
            families["teach"] = (0.95, ["this", "is"])
        put = re.search(r"\b(in|into|inside|to) (basket|bin|bucket|container|crate)\b", bare)
        put_verb = re.search(r"\b(put|drop|place|throw|toss|move|get|bring|dump|leave|"
                             r"store|stick|pop|take|carry)\b", bare)
        if put:
            families["put_in_basket"] = (0.95 if put_verb else 0.8, [put.group(2)])
        box_dest = re.search(r"\b(put|drop|place|throw|toss|dump|store|stick) (OBJ|it|this|"
                             r"that) (in|into|inside) OBJ\b", bare)
        take = _match_take(bare)
        if take is not None:
            families["take"] = take
        give = _match_give(bare)
        if give is not None:
            families["give"] = give
        if "teach" in families and "take" in families and families["take"][0] >= 0.9:
            families.pop("teach")  # "this is for you"
        if "put_in_basket" in families:
            families.pop("take", None)  # "take the duck and put it in the basket"
            if families.get("give", (0.0, []))[0] < 0.9:
                families.pop("give", None)  # "bring the duck to the basket"
        if "give" in families and "take" in families:
            if families["take"][0] < 0.9:
                families.pop("take")  # "take the octopus and give it to me"
            elif families["give"][0] < 0.9:
                families.pop("give")  # "grab the ladybug from my hand"
        if not families:
            if negated:
                return done("unknown", None, 0.2, ["not"], "negated")
            if box_dest is not None:
                return done("unknown", None, 0.2, ["in"], "not_a_container", "put_in_basket")
            if re.search(r"\b(put|drop|place|throw|toss|dump)\b", bare):
                return done("unknown", None, 0.2, [], "unknown_request", "put_in_basket")
            return done("unknown", None, 0.2, [], "unknown_request")
        if len(families) > 1 or ("put_in_basket" not in families and re.search(
                r"\b(put|drop|place|dump)\b", bare)):
            return done("unknown", None, 0.2, [], "two_requests")
        kind, (base, cue) = next(iter(families.items()))
        if negated:
            return done("unknown", None, 0.2, ["not", *cue], "negated", _kind(kind))
        if kind == "teach":
            assert teach is not None
            label, known = teach
            if known and not label and len(objects) == 1:
                label = objects[0]
            if not label:
                return done("unknown", None, 0.2, cue, "bad_label", "teach")
            return done("teach", label, base if known else base * 0.95, cue)
        if len(objects) > 1:
            return done("unknown", None, 0.2, cue, "two_requests", _kind(kind))
        if r.question and kind in {"take"} and base < 0.9:
            base *= 0.9
        stray = [w for w in _stray_words(bare) if w not in r.ambiguous]
        if objects:
            return done(_kind(kind), objects[0], base * 0.93 ** len(stray), cue)
        if stray:
            return done("unknown", None, 0.2, cue, "unknown_object", _kind(kind),
                        word=stray[-1])
        pronoun = any(t in PRONOUNS for t in bare.split())
        if kind == "take" and CONTAINERS & set(bare.split()):
            return done("unknown", None, 0.2, cue, "unknown_request", "take")  # the basket
        if kind == "give" or (kind == "put_in_basket" and not pronoun):
            return done("unknown", None, 0.2, cue, "no_object", _kind(kind))
        return done(_kind(kind), None, base, cue)


def _kind(name: str) -> IntentKind:
    for kind in INTENT_KINDS:
        if kind == name:
            return kind
    return "unknown"


_FRAMES = re.compile(
    r"\b(would you mind|do you mind|would you be so kind (as to|and)|be so kind (as to|and)|"
    r"i would like you to|i want you to|i need you to|i would love you to|i wish you would|"
    r"i would like to ask you to|can i ask you to|could i ask you to|"
    r"(can|could|would|will) you( please| kindly)?( help me)?( to)?|"
    r"are you able to|help me( to)?|you should|you must|go ahead and|try to|"
    r"if you (can|could|do not mind)|if possible|when you (can|are ready)|for me please|"
    r"thank you|thanks|let us)\b")
_GREETING_PREFIX = re.compile(
    r"^((hi|hello|hey|hallo|hiya|howdy|greetings|yo|good (morning|afternoon|evening)|"
    r"dear|ok|okay|so|well|um|uh)\b( there)?( icub| robot| buddy| friend)?\s*,?\s*|"
    r"(icub|robot)\s*,?\s*)+")


def _strip_frames(s: str) -> str:
    s = _GREETING_PREFIX.sub("", s.strip())
    s = re.sub(r"\s*,?\s*\b(icub|robot|buddy|friend)\s*$", "", s)
    s = _FRAMES.sub(" ", s)
    s = re.sub(r"\b(from|off|on) (your |my |the )?(table|shelf|desk)( one| two| [0-9]+)?\b",
               " ", s)
    return " ".join(s.split())


_X = r"(OBJ|it|this|that|them|one|[a-z]+(?: [a-z]+)?)"
_GIVE_PATTERNS: tuple[tuple[re.Pattern[str], float], ...] = tuple(
    (re.compile(p), w) for p, w in (
        (r"\b(give|hand|pass|bring|fetch|get|send|toss|throw|grab|find) me\b", 0.95),
        (rf"\b(give|hand|pass|bring|fetch|get|send|toss|throw) {_X} (over )?(to|for) me\b",
         0.95),
        (rf"\b(bring|fetch|get|pass) {_X} (over )?(here|over)\b", 0.9),
        (rf"\bhand (over {_X}|{_X} over)\b", 0.9),
        (r"\b(can|could|may|might) i (have|get|take|borrow|hold|grab)\b", 0.95),
        (r"\blet me (have|take|hold|borrow)\b", 0.9),
        (r"\bi (would|will|can) take\b", 0.85),
        (r"\bi (want|need|would like|would love|wish for|would prefer)\b", 0.9),
        (r"\b(is there|i am looking for|i am waiting for)\b", 0.0),
        (r"^(give|hand|pass|bring|fetch|get|grab)\b", 0.85),
        (r"\b(giving|handing|passing|bringing) me\b", 0.85),
    ))
_TAKE_PATTERNS: tuple[tuple[re.Pattern[str], float], ...] = tuple(
    (re.compile(p), w) for p, w in (
        (rf"\b(take|grab|get|receive|collect|accept) {_X} (from|off|out of) (me|my hand|"
         r"hand|my hands|hands)\b", 0.95),
        (r"\b(take|grab|receive|collect|accept) (it|this|that|one)\b", 0.9),
        (r"\b(i|let me|i will|i would like to|i want to|i can|i am going to|i am) "
         r"(give|giving|hand|handing|pass|passing) (you|it to you|OBJ to you|this to you)\b",
         0.95),
        (r"\b(give|hand|pass) (it|this|OBJ) to you\b", 0.9),
        (r"\bhere (is|are|you go|you are|it is|take)\b", 0.95),
        (r"\b(this|OBJ|it) is for you\b|\bi have (OBJ|something|this|it) for you\b", 0.95),
        (r"\bcatch\b", 0.85),
        (r"(?<!i )(?<!will )(?<!would )(?<!can )(?<!me )\b(take|receive|accept|collect) "
         r"(OBJ|[a-z]+)\b", 0.85),
    ))


def _match_give(bare: str) -> tuple[float, list[str]] | None:
    for pattern, weight in _GIVE_PATTERNS:
        m = pattern.search(bare)
        if m is not None:
            if weight == 0.0:
                return None
            if re.search(r"\b(to|for) (?!me\b|OBJ\b)[a-z]+", bare[m.end():]) and not re.search(
                    r"\b(to|for) me\b", bare):
                return None  # "give the duck to Bob": not to the partner who asks
            if re.search(r"\b(give|hand|pass) (you|it to you|OBJ to you|this to you)\b",
                         bare) and "me" not in bare.split():
                return None
            return weight, [w for w in m.group(0).split() if w not in {"OBJ"}][:3]
    return None


def _match_take(bare: str) -> tuple[float, list[str]] | None:
    for pattern, weight in _TAKE_PATTERNS:
        m = pattern.search(bare)
        if m is not None:
            words = m.group(0).split()
            if weight < 0.9 and re.search(r"\b(me|i)\b", bare) and not re.search(
                    r"\bfrom me\b", bare):
                if re.search(r"\b(take|receive|accept|collect) (OBJ|[a-z]+) to me\b", bare):
                    return None
            return weight, [w for w in words if w != "OBJ"][:3]
    return None


_NOT_LABELS = frozenset(
    """great good nice cool awesome fun funny mine yours his hers ours theirs it wrong
    right correct heavy light fine ok okay done enough interesting beautiful ugly bad
    hard easy broken new old weird strange amazing boring true false wonderful perfect
    here there now what who where me you him her them us something nothing everything
    anything for to give take put stop please""".split())


def _teach_label(core: str, bare: str) -> tuple[str, bool] | None:
    """The label of a "this is a X" line and whether it names a known object (``None``
    when the line does not teach; ``("", False)`` when it teaches something unusable)."""
    m = re.match(
        r"^(?:look ,? )?(?:this|that|it|this one|that one|this thing|this object) "
        r"(?:is what (?:we|i|you) call|is called|is named|is) (?P<rest>.+)$", core)
    if m is None:
        m = re.match(r"^(?:(?:i|we) )?(?:call|name) (?:this|it|that|this one) (?P<rest>.+)$",
                     core)
    if m is None:
        m = re.match(r"^(?:its|this|the|this object) name is (?P<rest>.+)$", core)
    if m is None:
        m = re.match(r"^(?:meet|say hello to) (?P<rest>.+)$", core)
        if m is None or "OBJ" not in core:
            return None
    rest = m.group("rest").replace(",", " ").split()
    called = bool(re.search(r"\b(called|named|call|name|meet)\b", core))
    has_article = bool(rest) and rest[0] in ARTICLES
    words = [w for w in rest if w not in ARTICLES | COLOURS | SIZES | FILLERS]
    if not words and rest and rest[-1] in COLOURS:
        words = [rest[-1]]  # "an orange": the colour is the noun
    if words and words[0] in {"for"}:
        return None
    if words == ["OBJ"]:
        return "", True  # resolved by the caller through the object slot
    if not (called or has_article):
        return None
    if not words or len(words) > 3 or any(
            (not w.isalpha()) or w in _NOT_LABELS or w == "not" for w in words):
        return ("", False) if words and "not" not in words else None
    return " ".join(words), False


def _stray_words(bare: str) -> list[str]:
    """Content words of a request that are neither cue, pronoun nor function word: the
    name of an object the robot does not know."""
    return [t for t in bare.split()
            if t.isalpha() and t not in _COMMON and t not in _CUE_WORDS
            and t not in PRONOUNS and t not in GREETINGS and t != "OBJ"
            and t not in COLOURS and t not in SIZES]
