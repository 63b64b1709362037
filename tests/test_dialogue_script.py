"""Dialogue files (loader errors with their line), the scripted partner, the verdict,
and the Conversation speech channel."""

from __future__ import annotations

import math

import pytest

from pps_bt.dialogue import (
    Conversation,
    ConversationError,
    DialogueFileError,
    DialoguePlayer,
    SpeechChannel,
    load_script,
    parse_script,
    rehearse,
    shipped_scripts,
)

GOOD = """\
name: demo
lines:
  - name: request
    at: 1.0
    say: "give me the octopus"
  - name: thanks
    after_robot: "here it is|give it to you"
    delay: 0.5
    say: "thank you"
  - name: bye
    after_event: give.success
    say: "bye"
expect:
  - name: answer
    robot: "I will give it to you"
    after: request
    within: 2.0
never:
  - "I don't know"
events: [give.success]
outcomes:
  octopus: partner_hand
"""


@pytest.mark.parametrize(("text", "line", "reason"), [
    (GOOD.replace("    delay: 0.5\n", "    delay: 0.5\n    colour: red\n"), 9,
     "unknown key 'colour'"),
    (GOOD.replace("at: 1.0", "at: soon"), 4, "must be a number of seconds"),
    (GOOD.replace("at: 1.0", "at: -2"), 4, "must be a finite time >= 0"),
    (GOOD.replace("delay: 0.5", "delay: -0.1"), 8, "finite time >= 0"),
    (GOOD.replace("within: 2.0", "within: .nan"), 17, "finite time"),
    (GOOD.replace('"here it is|give it to you"', '"here (it is"'), 7,
     "not a valid regular expression"),
    (GOOD.replace('robot: "I will give it to you"', 'robot: "give[it"'), 15,
     "not a valid regular expression"),
    (GOOD.replace("name: thanks", "name: request"), 6, "duplicate name 'request'"),
    (GOOD.replace("name: answer", "name: bye"), 14, "duplicate name 'bye'"),
    (GOOD.replace("    say: \"bye\"\n", "    say: \"bye\"\n    say: \"again\"\n"), 13,
     "not valid YAML"),
    ("name: demo\n", 1, "needs 'lines'"),
    ("name: demo\nlines: []\n", 2, "needs 'lines'"),
    (GOOD.replace("    at: 1.0\n", ""), 3, "exactly one trigger"),
    (GOOD.replace("    at: 1.0\n", "    at: 1.0\n    after_event: x\n"), 3,
     "exactly one trigger"),
    (GOOD.replace("    say: \"give me the octopus\"\n", ""), 3, "lacks 'say'"),
    (GOOD.replace('say: "thank you"', "say: 42"), 9, "non-empty string"),
    (GOOD.replace("after: request", "after: nobody"), 16, "names no partner line"),
    (GOOD.replace("after_event: give.success", "after_line: later"), 11,
     "names no earlier line"),
    (GOOD.replace("octopus: partner_hand", "octopus: the moon"), 22, "use one of basket"),
    (GOOD.replace("events: [give.success]", "events: give.success"), 20,
     "must be a list"),
    (GOOD + "speed: 2\n", 23, "unknown key 'speed'"),
    ("", 1, "the file is empty"),
    ("name: demo\nlines: [\n", 3, "not valid YAML"),
    ("- just\n- a list\n", 1, "must be a mapping"),
])
def test_bad_files_are_refused_with_file_line_and_reason(text: str, line: int,
                                                        reason: str) -> None:
    with pytest.raises(DialogueFileError) as info:
        parse_script(text, "bad.yaml")
    assert info.value.line == line, str(info.value)
    assert reason in info.value.reason, str(info.value)
    assert str(info.value).startswith(f"bad.yaml:{line}: ")


def test_a_good_file_loads_with_its_lines(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "demo.yaml"
    path.write_text(GOOD)
    script = load_script(path)
    assert [ln.name for ln in script.lines] == ["request", "thanks", "bye"]
    assert [ln.line for ln in script.lines] == [3, 6, 10]
    assert script.lines[1].delay_s == 0.5 and script.expect[0].within_s == 2.0
    assert dict(script.outcomes) == {"octopus": "partner_hand"}
    with pytest.raises(DialogueFileError, match="cannot read"):
        load_script(tmp_path / "missing.yaml")


def test_the_player_yields_lines_at_their_times_and_triggers() -> None:
    player = DialoguePlayer(parse_script(GOOD))
    assert player.due(0.5) == []
    first = player.due(1.0)
    assert [(u.name, u.time_s) for u in first] == [("request", 1.0)]
    assert player.due(5.0) == []  # "thanks" waits for the robot
    player.robot_said("I don't know", 5.5)
    assert player.due(6.0) == []
    player.robot_said("I have the OCTOPUS on my table. I will give it to you.", 6.2)
    assert player.due(6.5) == []  # delay 0.5 s
    assert [(u.name, u.time_s) for u in player.due(6.7)] == [("thanks", 6.7)]
    player.event("give.success", 9.0)
    assert not player.finished
    assert [(u.name, u.time_s) for u in player.due(9.0)] == [("bye", 9.0)]
    assert player.finished and player.due(100.0) == []


def test_an_event_before_the_line_above_does_not_trigger() -> None:
    player = DialoguePlayer(parse_script(GOOD))
    player.event("give.success", 0.5)  # before the request was said: ignored
    player.due(1.0)
    player.robot_said("here it is", 2.0)
    player.due(3.0)
    assert player.next_due_s() is None  # waits for a new give.success


def test_the_verdict_passes_on_the_right_lines_and_fails_on_the_wrong_ones() -> None:
    def play(answer: str, at: float, event: bool = True) -> DialoguePlayer:
        player = DialoguePlayer(parse_script(GOOD))
        player.due(1.0)
        player.robot_said(answer, at)
        player.due(at + 1.0)
        if event:
            player.event("give.success", at + 2.0)
        player.due(at + 2.0)
        return player

    good = play("I have the OCTOPUS on my table. I will give it to you.", 1.5)
    verdict = good.verdict({"octopus": "partner_hand"})
    assert verdict.passed, verdict.summary()
    assert [u.speaker for u in verdict.transcript] == ["partner", "robot", "partner",
                                                      "partner"]
    assert good.verdict().unchecked == ("octopus",)
    wrong_place = good.verdict({"octopus": "basket"})
    assert not wrong_place.passed
    assert "octopus ended in basket" in wrong_place.summary()

    wrong = play("I don't know where the OCTOPUS is.", 1.5, event=False)
    v = wrong.verdict()
    assert not v.passed
    failed = {c.name: c for c in v.failures()}
    assert set(failed) == {"thanks", "bye", "answer", "never[0]", "event.give.success"}
    assert failed["answer"].line == 14
    assert "I don't know where the OCTOPUS is." in failed["answer"].detail

    late = play("I will give it to you", 3.5)  # 2.5 s after the request: past within
    assert [c.name for c in late.verdict().failures()] == ["answer"]


def test_conversation_is_a_speech_channel_fed_by_the_player() -> None:
    talk = Conversation(DialoguePlayer(parse_script(GOOD)))
    assert isinstance(talk, SpeechChannel)
    assert talk.hear(0.9) == []
    heard = talk.hear(1.2)
    assert [u.text for u in heard] == ["give me the octopus"]
    assert talk.hear(1.3) == []  # each line once
    talk.say("I will give it to you", 1.5)
    assert [u.text for u in talk.hear(2.0)] == ["thank you"]
    talk.tell("hello", 2.5)
    talk.event("give.success", 3.0)
    assert [u.text for u in talk.hear(3.0)] == ["hello", "bye"]
    assert [u.text for u in talk.heard(2.0)] == ["thank you", "hello", "bye"]
    assert [(u.speaker, u.time_s) for u in talk.transcript()] == [
        ("partner", 1.0), ("robot", 1.5), ("partner", 2.0), ("partner", 2.5),
        ("partner", 3.0)]
    assert talk.player is not None and talk.player.verdict().passed
    plain = Conversation()
    plain.tell("stop", 4.0)
    assert plain.hear(3.9) == [] and [u.text for u in plain.hear(4.0)] == ["stop"]
    with pytest.raises(ConversationError, match="time_s"):
        plain.say("hi", math.nan)
    with pytest.raises(ConversationError, match="not a string"):
        plain.say(None, 1.0)  # type: ignore[arg-type]


@pytest.mark.parametrize("path", shipped_scripts(), ids=lambda p: p.stem)
def test_the_shipped_dialogues_load_and_rehearse(path) -> None:  # type: ignore[no-untyped-def]
    script = load_script(path)
    verdict = rehearse(script, events={e: 5.0 + i for i, e in enumerate(script.events)})
    assert verdict.passed, verdict.summary()


def test_the_two_thesis_dialogues_are_shipped() -> None:
    names = {p.stem for p in shipped_scripts()}
    assert {"give_octopus", "put_duck_in_basket", "unknown_object", "stop_mid_task",
            "teach_label"} <= names
    duck = load_script(next(p for p in shipped_scripts() if p.stem == "put_duck_in_basket"))
    verdict = rehearse(duck)
    lines = [u.text for u in verdict.transcript]
    assert lines[:2] == ["Hi iCub, help me put the DUCK in the basket!",
                         "I don't have the DUCK. You have the DUCK. Please give it to me!"]
