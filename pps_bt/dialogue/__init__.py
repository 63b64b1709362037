"""Dialogue: what the partner says, what the robot answers (thesis §4.3.1, §4.3.2).

* :class:`IntentParser` reads a line into an :class:`Intent` (give, put in the basket,
  take, teach, stop, greet, or a refusal with its reason);
* :func:`reply` / :func:`respond` answer it from the OPC ("I don't have the DUCK. You
  have the DUCK. Please give it to me!"); :func:`teach` labels the object in the
  partner's hand;
* :func:`load_script` reads a dialogue file (YAML) into a :class:`DialogueScript`;
  :class:`DialoguePlayer` plays its partner and returns a :class:`DialogueVerdict`;
* :class:`Conversation` is the speech channel Say/Listen behaviours use
  (:class:`SpeechChannel`: ``say``, ``hear``, ``transcript``).

See ``docs/dialogue.md``.
"""

from pps_bt.dialogue.conversation import (
    Conversation,
    ConversationError,
    SpeechChannel,
    Utterance,
)
from pps_bt.dialogue.errors import DialogueError, DialogueFileError, TeachError
from pps_bt.dialogue.intent import (
    INTENT_KINDS,
    MIN_CONFIDENCE,
    REFUSALS,
    Intent,
    IntentKind,
    IntentParser,
    Refusal,
)
from pps_bt.dialogue.player import Check, DialoguePlayer, DialogueVerdict, rehearse
from pps_bt.dialogue.replies import (
    PARTNER_AGENT,
    ROBOT_AGENT,
    Reply,
    WorldView,
    reply,
    respond,
    teach,
)
from pps_bt.dialogue.script import (
    PLACES,
    DialogueScript,
    Expectation,
    PartnerLine,
    WorldObject,
    load_script,
    parse_script,
    shipped_scripts,
)
from pps_bt.dialogue.testset import IntentCase, Score, load_cases, score
from pps_bt.dialogue.vocabulary import DEFAULT_OBJECTS, Vocabulary, edit_distance

__all__ = [
    "Check", "Conversation", "ConversationError", "DEFAULT_OBJECTS", "DialogueError",
    "DialogueFileError", "DialoguePlayer", "DialogueScript", "DialogueVerdict",
    "Expectation", "INTENT_KINDS", "Intent", "IntentCase", "IntentKind", "IntentParser",
    "MIN_CONFIDENCE", "PARTNER_AGENT", "PLACES", "PartnerLine", "REFUSALS", "ROBOT_AGENT",
    "Refusal", "Reply", "Score", "SpeechChannel", "TeachError", "Utterance", "Vocabulary",
    "WorldObject", "WorldView", "edit_distance", "load_cases", "load_script",
    "parse_script", "rehearse", "reply", "respond", "score", "shipped_scripts", "teach",
]
