"""The intent parser: the shipped test set, held-out phrasings, every kind, typos,
refusals, and that no string makes it raise or act on a guess."""

from __future__ import annotations

import random
import string

import pytest

from pps_bt.dialogue import (
    INTENT_KINDS,
    MIN_CONFIDENCE,
    IntentCase,
    IntentParser,
    Vocabulary,
    edit_distance,
    load_cases,
    score,
)
from pps_bt.dialogue.errors import DialogueError, DialogueFileError


@pytest.fixture(scope="module")
def parser() -> IntentParser:
    return IntentParser()


def test_the_shipped_test_set_is_read_right_every_time(parser: IntentParser) -> None:
    cases = load_cases()
    assert len(cases) >= 150
    result = score(parser, cases)
    assert result.failures == (), [(c.text, i.kind, i.object, i.refusal)
                                   for c, i in result.failures]
    assert result.accuracy_pct == 100.0
    kinds = {c.kind for c in cases}
    assert kinds == set(INTENT_KINDS)


# Written here, not in the test set, and not used to tune the parser: (text, kind, object).
HELD_OUT: list[tuple[str, str, str | None]] = [
    ("Hey iCub, would you pass me the octopus?", "give", "octopus"),
    ("could you bring me that bottle please", "give", "bottle"),
    ("icub give the box to me", "give", "box"),
    ("Can I please have the duck?", "give", "duck"),
    ("I'd really like the ladybug, please", "give", "ladybug"),
    ("would you fetch me the blue box", "give", "box"),
    ("please hand the octopus to me", "give", "octopus"),
    ("give me the botlte", "give", "bottle"),
    ("hand me teh octopus plz", "give", "octopus"),
    ("i need the ladybird please", "give", "ladybug"),
    ("May I get the duck?", "give", "duck"),
    ("please put the octopus in the basket", "put_in_basket", "octopus"),
    ("Hi iCub, can you drop the bottle into the basket?", "put_in_basket", "bottle"),
    ("put it into the bin please", "put_in_basket", None),
    ("help me put the ladybug inside the basket", "put_in_basket", "ladybug"),
    ("could you place the box in the basket", "put_in_basket", "box"),
    ("put the duck in the bsaket", "put_in_basket", "duck"),
    ("take the octopus from me", "take", "octopus"),
    ("here, this is for you", "take", None),
    ("please take the bottle", "take", "bottle"),
    ("I will give you the ladybug", "take", "ladybug"),
    ("grab it from my hand", "take", None),
    ("this is a sponge", "teach", "sponge"),
    ("this thing is called a whistle", "teach", "whistle"),
    ("iCub, this is an orange", "teach", "orange"),
    ("that one is a rubber duck", "teach", "duck"),
    ("Stop right now!", "stop", None),
    ("stop stop stop", "stop", None),
    ("halt!", "stop", None),
    ("please wait", "stop", None),
    ("hello there icub", "greet", None),
    ("good evening", "greet", None),
    ("give me the scissors", "unknown", None),
    ("can you hand me the remote", "unknown", None),
    ("put the pen in the basket", "unknown", None),
    ("give me the duck and the ladybug", "unknown", None),
    ("give me the octopus and put the duck in the basket", "unknown", None),
    ("don't hand me the bottle", "unknown", None),
    ("qwerty uiop", "unknown", None),
    ("...", "unknown", None),
    ("sing a song", "unknown", None),
    ("where is the basket?", "unknown", None),
    ("put the octopus in the box", "unknown", None),
    ("the bottle", "unknown", None),
]


def test_held_out_phrasings_are_read_right_95_pct(parser: IntentParser) -> None:
    assert len(HELD_OUT) >= 40
    cases = [IntentCase(t, k, o) for t, k, o in HELD_OUT]
    existing = {c.text.lower() for c in load_cases()}
    assert not existing & {c.text.lower() for c in cases}  # really held out
    result = score(parser, cases)
    assert result.accuracy_pct >= 95.0, [(c.text, i.kind, i.object, i.refusal)
                                         for c, i in result.failures]
    # and a refusal is never turned into an action
    assert not [c for c, i in result.failures if c.kind == "unknown"]


@pytest.mark.parametrize(("text", "kind", "obj"), [
    ("give me the octopus", "give", "octopus"),
    ("put the duck in the basket", "put_in_basket", "duck"),
    ("take it from me", "take", None),
    ("this is a sponge", "teach", "sponge"),
    ("stop", "stop", None),
    ("hello", "greet", None),
    ("open the window", "unknown", None),
])
def test_every_kind(parser: IntentParser, text: str, kind: str, obj: str | None) -> None:
    intent = parser.parse(text)
    assert (intent.kind, intent.object) == (kind, obj)
    if kind == "unknown":
        assert intent.confidence < MIN_CONFIDENCE and intent.refusal is not None
    else:
        assert intent.confidence >= MIN_CONFIDENCE and intent.refusal is None
        assert intent.matched


def test_typos_are_corrected_and_cost_confidence(parser: IntentParser) -> None:
    clean = parser.parse("give me the octopus")
    typo = parser.parse("gvie me the octopuss")
    assert (typo.kind, typo.object) == ("give", "octopus")
    assert ("octopuss", "octopus") in typo.corrections
    assert typo.confidence < clean.confidence
    # too many typos: unsure, not a guess
    assert parser.parse("gvi mee teh octpsu plz nwo").kind == "unknown"
    # a short word is never stretched to an object: "fox" is not the box
    assert parser.parse("give me the fox").refusal == "unknown_object"
    assert parser.parse("give me the truck").word == "truck"


def test_refusals_name_their_reason(parser: IntentParser) -> None:
    assert parser.parse("").refusal == "empty"
    assert parser.parse("zzkq wxv").refusal == "garbage"
    assert parser.parse("give me " + "the " * 100 + "duck").refusal == "too_long"
    banana = parser.parse("Hi iCub, can you give me the banana?")
    assert (banana.kind, banana.refusal, banana.asked, banana.word) == (
        "unknown", "unknown_object", "give", "banana")
    assert parser.parse("give me the duck and the box").refusal == "two_requests"
    assert parser.parse("do not give me the duck").refusal == "negated"
    assert parser.parse("put the duck in the box").refusal == "not_a_container"


def test_stop_wins_over_any_other_request(parser: IntentParser) -> None:
    assert parser.parse("give me the duck, no, stop!").kind == "stop"
    assert parser.parse("don't stop").kind == "unknown"


def test_opc_labels_extend_the_vocabulary() -> None:
    parser = IntentParser(Vocabulary().with_names(["sponge", "obj_3"]))
    assert parser.parse("give me the sponge").object == "sponge"
    assert parser.parse("give me the spnge").object == "sponge"
    assert "obj 3" not in parser.vocabulary.objects  # ids are not names
    assert IntentParser().parse("give me the sponge").refusal == "unknown_object"
    with pytest.raises(DialogueError, match="words of letters"):
        Vocabulary({"duck": ("duck", "du(k")})


def test_no_string_makes_the_parser_raise_or_act_on_noise(parser: IntentParser) -> None:
    rng = random.Random(0)
    alphabet = string.printable + "äöüßéç漢字\u200b\x00"
    for _ in range(400):
        text = "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 60)))
        intent = parser.parse(text)
        assert intent.kind in INTENT_KINDS
        if intent.kind != "unknown":
            assert intent.confidence >= MIN_CONFIDENCE
    assert parser.parse(None).kind == "unknown"  # type: ignore[arg-type]


def test_edit_distance() -> None:
    assert edit_distance("duck", "duck") == 0
    assert edit_distance("hnad", "hand") == 1  # a transposition is one edit
    assert edit_distance("octopuss", "octopus") == 1
    assert edit_distance("truck", "duck") == 2
    assert edit_distance("abcdefgh", "z", bound=3) == 4


def test_a_malformed_test_set_is_refused_with_its_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "set.yaml"
    path.write_text("cases:\n- {text: give me the duck, kind: give, object: duck}\n"
                    "- {text: hello, kind: wave}\n")
    with pytest.raises(DialogueFileError, match=r"set\.yaml:3: .*kind") as info:
        load_cases(path)
    assert info.value.line == 3
