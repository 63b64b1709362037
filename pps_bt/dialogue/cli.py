"""``pps-bt intent`` and ``pps-bt dialogue``: the parser and the dialogue files from the shell.

``pps-bt intent "Hi iCub, can you give me the OCTOPUS?"`` prints what the line was
understood as (kind, object, confidence, the words matched) and the robot's reply; the
reply is read from ``--opc FILE`` (an OPC database, opened read-only: a taught label is
answered but not written) or, without it, from the thesis scene (octopus, ladybug,
bottle and box on the robot's table, the duck in the partner's hand). ``--json`` prints
one JSON object instead.

``pps-bt dialogue check FILE.yaml...`` validates dialogue files (``file:line: reason`` on
error, exit status 1); ``--rehearse`` also plays each against the parser and the replies
on the file's starting scene and prints the verdict.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["register", "THESIS_SCENE"]

THESIS_SCENE: tuple[tuple[str, str, str | None], ...] = (
    ("octopus", "robot", None), ("ladybug", "robot", None), ("bottle", "robot", None),
    ("box", "robot", None), ("duck", "human", "partner"))
"""The scene ``pps-bt intent`` answers from without ``--opc``: (object, area, holder)."""


def _thesis_opc() -> Any:
    from pps_bt.dialogue.script import DialogueScript, PartnerLine, WorldObject

    script = DialogueScript("thesis_scene", (PartnerLine("none", "", at_s=0.0),),
                            world=tuple(WorldObject(n, area=a, holder=h)
                                        for n, a, h in THESIS_SCENE))
    return script.build_opc()


def _intent(args: argparse.Namespace) -> int:
    from pps_bt.dialogue.intent import IntentParser
    from pps_bt.dialogue.replies import reply
    from pps_bt.dialogue.vocabulary import Vocabulary

    if args.opc is not None:
        from pps_bt.knowledge import OPC

        opc = OPC(args.opc, read_only=True)
    else:
        opc = _thesis_opc()
    with opc:
        vocabulary = Vocabulary.from_opc(opc)
        intent = IntentParser(vocabulary).parse(args.text)
        answer = reply(opc, intent, vocabulary)
    if args.json:
        sys.stdout.write(json.dumps({"intent": intent.to_json(),
                                     "reply": answer.to_json()}) + "\n")
        return 0
    what = intent.kind + (f" {intent.object}" if intent.object else "")
    rows = [f"intent:     {what}", f"confidence: {intent.confidence:.2f}",
            f"matched:    {' '.join(intent.matched) or '-'}"]
    if intent.refusal:
        rows.append(f"refused:    {intent.refusal}"
                    + (f" (asked: {intent.asked})" if intent.asked else ""))
    if intent.corrections:
        rows.append("typos:      " + ", ".join(f"{a} -> {b}" for a, b in intent.corrections))
    rows.append(f"reply:      {answer.text}")
    rows.append(f"action:     {answer.action or '-'}"
                + (f" ({answer.object})" if answer.object else ""))
    sys.stdout.write("\n".join(rows) + "\n")
    return 0


def _check(args: argparse.Namespace) -> int:
    from pps_bt.dialogue.errors import DialogueFileError
    from pps_bt.dialogue.player import rehearse
    from pps_bt.dialogue.script import load_script

    status = 0
    for path in args.files:
        try:
            script = load_script(path)
        except DialogueFileError as exc:
            print(f"{exc}", file=sys.stderr)
            status = 1
            continue
        print(f"{path}: ok ({len(script.lines)} lines, {len(script.expect)} expected replies)")
        if args.rehearse:
            verdict = rehearse(script, events={e: 5.0 + i for i, e in
                                               enumerate(script.events)})
            print(verdict.summary())
            status = status or (0 if verdict.passed else 1)
    return status


def register(subparsers: Any) -> None:
    """Add the ``intent`` and ``dialogue`` subcommands to the ``pps-bt`` parser."""
    intent = subparsers.add_parser(
        "intent", help="what a line of text is understood as, and the robot's reply")
    intent.add_argument("text", help='e.g. "Hi iCub, can you give me the OCTOPUS?"')
    intent.add_argument("--json", action="store_true", help="print one JSON object")
    intent.add_argument("--opc", default=None, metavar="FILE",
                        help="OPC database to answer from (read-only); default: the "
                        "thesis scene")
    intent.set_defaults(func=_intent)
    dialogue = subparsers.add_parser("dialogue", help="dialogue files: validate, rehearse")
    actions = dialogue.add_subparsers(dest="dialogue_command", metavar="ACTION",
                                      required=True)
    check = actions.add_parser("check", help="validate dialogue files (file:line: reason)")
    check.add_argument("files", nargs="+", metavar="FILE.yaml")
    check.add_argument("--rehearse", action="store_true",
                       help="also play each against the parser and replies, no robot")
    check.set_defaults(func=_check)
