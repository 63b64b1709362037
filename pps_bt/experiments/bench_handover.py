"""``pps-bt bench handover``: the sub-task tables of thesis §4.3.3 over seeded sim trials.

A **trial** (:func:`run_trial`, ``(seed, kind, object) -> TrialRecord``, so a campaign
runner can spread trials over machines) plays one dialogue for real in the sim with
:class:`~pps_bt.experiments.handover.HandoverRun`:

* ``receive`` (human → robot, Table 4.1) per object octopus, duck, bottle: the partner
  holds the object and says "help me put the X in the basket"; the receive tree runs
  Recognise, Localise, Receive, Drop;
* ``give`` (robot → human, Table 4.2) per object ladybug, box, bottle: the object lies
  on Table 2 and the partner says "can you give me the X?"; the give tree runs Detect,
  Plan, Grasp, Give.

The dialogues are the shipped ``put_duck_in_basket`` and ``give_octopus`` with the
object's name substituted (:func:`trial_script`). The trial's seed draws the prop's
pose on Table 2 (the world's reset), the partner's body, height and seat and its
interference plan (:meth:`~pps_bt.sim.partner_behaviour.PartnerTrial.sample` with its
default share: **one trial in three, 30 %**, interferes: left hand in the way, head
leaning in, pushing the arm, pulling the object back or walking away, at a seeded
moment). Trial ``k`` of a bench run with seed ``s`` has seed ``1000 s + k`` for every
object, so the objects of one ``k`` meet the same partner.

**Sub-tasks** are judged in order, as the thesis' "need to be completed in sequence":
each is a success until the first that is not (FAILURE, INTERRUPTED by the time limit,
or never started although the ones before succeeded), which counts as failed; the later
ones count as not reached. A sub-task's rate is its successes over the trials that
reached it (the form of Tables 4.1/4.2); ``..._reached_count`` says over how many, and
``..._lo_pct`` / ``..._hi_pct`` are its Wilson 95 % interval. A trial whose run raised
(a bug, not an expected failure) is a failed task and left out of the sub-task table;
``crashed_count`` counts them and ``config.crashes`` says what they raised.

Metrics (``{kind}`` receive / give, ``{object}`` as above, ``{subtask}`` lower case):

* ``{kind}_{object}_{subtask}_pct`` (+ ``_lo_pct``, ``_hi_pct``, ``_reached_count``);
* ``{kind}_{object}_task_success_pct``: the object ended where the dialogue says
  (basket / partner's hand) by the simulator's ground truth; ``{kind}_task_success_pct``,
  ``task_success_pct`` (+ Wilson bounds), ``verdict_pass_pct`` (the dialogue's whole
  verdict: replies, timing, events, outcome), ``subtask_min_pct`` (goal ≥ 97 %);
  ``interfered_task_success_pct`` / ``cooperative_task_success_pct`` split by whether
  the trial's partner interfered;
* ``{kind}_task_time_p50_s``, ``task_time_p50_s``: the tree's simulated time from the
  request to its end, successful tasks only [s];
* ``head_closest_min_m``, ``head_closest_p5_m``: per trial the closest surface distance
  of any robot arm or torso geometry to the partner's head, its minimum and 5th
  percentile over trials (goal ≥ 0.15 m) [m];
* ``head_contact_periods_count`` / ``head_contact_trials_count``: control periods
  (20 ms) with the robot touching the head, and trials with any (goal 0);
* ``other_hand_contact_periods_count`` / ``..._trials_count``: the same for the
  partner's left hand, the one that neither gives nor takes (a robot hand or forearm
  within :data:`CONTACT_M` of it);
* ``retreat_p50_s`` / ``retreat_max_s``: from the start of a contact with the head or
  the other hand until the robot's hands and forearms are :data:`CLEAR_M` clear of it
  again [s] (from the run's timeline; absent when no such contact happened),
  ``contact_episodes_count``;
* ``tick_p50_ms`` / ``tick_p99_ms``: the trees' tick cost (CPU time), the median over
  trials of each trial's p50 / p99 [ms]; ``tick_p99_max_ms`` the worst trial's p99
  (goal p99 ≤ 1 ms, ``tick_goal_p99_ms``);
* ``intent_accuracy_pct``: the intent parser on the dialogue test set
  (:mod:`pps_bt.dialogue.testset`; goal 100 %);
* ``trials_count``, ``crashed_count``, ``interfered_trials_count``, ``trial_wall_p50_s``.

The metrics come from the **oracle** perception (the simulator's ground truth writes the
partner's parts and the props to the OPC): the trees, skills, reactive arms and partner as
they ship, perception left to ``pps-bt bench perception``.

**Baseline**: the thesis' figures as constants, labelled ``thesis_...``: Tables 4.1 and
4.2 per object and sub-task (10 runs each on the real iCub), ``thesis_subtask_min_pct``
(80 %). Without ``--quick``, also the first ``max(1, N // 5)`` trial seeds of every
object run again in the same process with the perception node on the left eye feeding
the OPC (the depth camera, ``rgbd``; the stand-in keypoint detector, the object stage):
``eyes_...`` (its task success, sub-task rates, head approach) and
``eyes_over_oracle_task_success_x``, the ratio of its task success to the oracle's on
the same seeds (``oracle_same_seeds_task_success_pct``). An eyes trial takes 1-2 min
here against ~25 s with the oracle, hence the subset.

``--quick``: one trial per object with the oracle, no eyes run. ``--trials N``: N trials
per object (default 10, as the thesis).

The trials run through the campaign runner (:func:`run_trials_of`, kind ``handover`` of
:mod:`pps_bt.campaigns`: one worker process, so one after the other; a trial that hangs is
ended by the runner's time limit and counted as crashed); times are wall-clock on this
machine and the config records the load average.
"""

from __future__ import annotations

import math
import os
import re
import statistics
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal, get_args

import numpy as np

from pps_bt.campaigns import Trial, TrialOutcome, TrialResult, run_trials
from pps_bt.campaigns.stats import wilson_pct
from pps_bt.dialogue import DialogueScript, IntentParser, load_cases, parse_script, score
from pps_bt.dialogue.script import shipped_scripts
from pps_bt.errors import ConfigurationError

__all__ = [
    "CLEAR_M",
    "CONTACT_M",
    "EYES_PERCEPTION",
    "OBJECTS",
    "SUBTASKS",
    "THESIS",
    "TRIAL_KINDS",
    "SubTaskOutcome",
    "TrialKind",
    "TrialRecord",
    "Rate",
    "aggregate",
    "campaign_trial",
    "failure_reasons",
    "judge_subtasks",
    "record_from_report",
    "retreats_s",
    "run",
    "run_trial",
    "run_trials_of",
    "subtask_reasons",
    "summary",
    "subtask_table",
    "trial_script",
    "trial_seed",
    "wilson_pct",
]

TrialKind = Literal["receive", "give"]
TRIAL_KINDS: tuple[TrialKind, ...] = get_args(TrialKind)
"""Human → robot (the receive tree, Table 4.1) and robot → human (the give tree, 4.2)."""

OBJECTS: Mapping[TrialKind, tuple[str, ...]] = {
    "receive": ("octopus", "duck", "bottle"),
    "give": ("ladybug", "box", "bottle"),
}
"""The objects of Tables 4.1 and 4.2."""

SUBTASKS: Mapping[TrialKind, tuple[str, ...]] = {
    "receive": ("Recognise", "Localise", "Receive", "Drop"),
    "give": ("Detect", "Plan", "Grasp", "Give"),
}
"""The sub-tasks, in order (the trees' node names,
:data:`~pps_bt.behaviors.RECEIVE_SUBTASKS` / :data:`~pps_bt.behaviors.GIVE_SUBTASKS`)."""

THESIS: Mapping[TrialKind, Mapping[str, Mapping[str, float]]] = {
    "receive": {
        "octopus": {"Recognise": 100.0, "Localise": 90.0, "Receive": 100.0, "Drop": 100.0},
        "duck": {"Recognise": 100.0, "Localise": 100.0, "Receive": 100.0, "Drop": 90.0},
        "bottle": {"Recognise": 100.0, "Localise": 90.0, "Receive": 100.0, "Drop": 100.0},
    },
    "give": {
        "ladybug": {"Detect": 100.0, "Plan": 80.0, "Grasp": 100.0, "Give": 100.0},
        "box": {"Detect": 100.0, "Plan": 90.0, "Grasp": 90.0, "Give": 90.0},
        "bottle": {"Detect": 100.0, "Plan": 90.0, "Grasp": 80.0, "Give": 100.0},
    },
}
"""Thesis Tables 4.1 (receive) and 4.2 (give): success rates on the real iCub, 10 runs
per object [%]."""

CONTACT_M = 0.001
"""A robot hand or forearm this close to a partner part touches it [m] (MuJoCo's
surface distance; negative when interpenetrating)."""
CLEAR_M = 0.01
"""A contact is over (the robot has retreated) once the part is this far again [m]."""
GOAL_SUBTASK_PCT = 97.0
GOAL_HEAD_M = 0.15
GOAL_TICK_P99_MS = 1.0
TRIAL_TIME_LIMIT_S = 60.0
"""One trial's simulated-time limit [s] (a cooperative trial takes 20-25 s)."""

_TEMPLATES: Mapping[TrialKind, tuple[str, str]] = {
    "receive": ("put_duck_in_basket", "duck"),
    "give": ("give_octopus", "octopus"),
}
_PLACE: Mapping[TrialKind, str] = {"receive": "basket", "give": "partner_hand"}
_OTHER_HAND = "left_hand"  # the partner gives and takes with the right hand (handover.py)
_ROBOT_PARTS = ("right_hand", "right_forearm", "left_hand", "left_forearm")


# ---------------------------------------------------------------------------- dialogues
def trial_script(kind: TrialKind, obj: str) -> DialogueScript:
    """The trial's dialogue: the shipped template of ``kind`` with its object's name
    (lower and upper case, also inside ``give_octopus``) replaced by ``obj``.

    Raises:
        ConfigurationError: an unknown kind or object.
    """
    if kind not in _TEMPLATES:
        raise ConfigurationError(f"trial kind {kind!r} unknown: use one of {TRIAL_KINDS}")
    if not re.fullmatch(r"[a-z][a-z_]*", obj):
        raise ConfigurationError(f"object {obj!r} must be a lower-case name")
    stem, template_obj = _TEMPLATES[kind]
    path = next((p for p in shipped_scripts() if p.stem == stem), None)
    if path is None:
        raise ConfigurationError(f"the shipped dialogue {stem!r} is missing")
    text = path.read_text(encoding="utf-8")
    for old, new in ((template_obj, obj), (template_obj.upper(), obj.upper())):
        text = re.sub(rf"(?<![A-Za-z]){old}(?![A-Za-z])", new, text)
    return parse_script(text, f"<{stem} for {obj}>")


def trial_seed(seed: int, k: int) -> int:
    """The seed of trial ``k`` of a bench run with ``seed`` (same for every object)."""
    return 1000 * seed + k


# ---------------------------------------------------------------------------- records
@dataclass(frozen=True)
class SubTaskOutcome:
    """One sub-task of a trial.

    Attributes:
        name: the sub-task (:data:`SUBTASKS`).
        outcome: the run's ``SUCCESS``, ``FAILURE``, ``INTERRUPTED`` or ``not run``.
        duration_s: how long it ran [s] (NaN if not run).
        message: its last feedback.
    """

    name: str
    outcome: str
    duration_s: float
    message: str


@dataclass(frozen=True)
class TrialRecord:
    """What one trial gave, in plain values (JSON-ready through :meth:`to_json`).

    Attributes:
        seed: the trial's seed; kind: receive / give; object: its object;
            perception: what fed the OPC.
        subtasks: the task's sub-tasks in order (all ``not run`` if no task started).
        task_success: the object ended where the dialogue says, by the ground truth.
        verdict_passed: the dialogue's whole verdict.
        place: where the object ended (:data:`~pps_bt.experiments.handover.PLACES_TRUE`).
        task_s: the tree's simulated duration [s] (NaN if no task started).
        closest_head_m: closest robot arm/torso surface to the partner's head [m].
        head_contact_periods: control periods with the robot touching the head.
        other_hand_contact_periods: periods with a robot hand or forearm within
            :data:`CONTACT_M` of the partner's other (left) hand.
        partner_contact_periods: periods with any robot-partner contact.
        retreats_s: per contact with the head or the other hand, the time until the
            robot is :data:`CLEAR_M` clear of it again [s].
        tick_p50_s, tick_p99_s: the trees' tick cost, CPU time of the ticking thread [s].
        partner_height_m: the partner's height [m]; interference: its plan as text
            (``none``: cooperative).
        sim_s, wall_s: simulated and wall-clock duration of the trial [s].
        error: what the run raised, ``""`` if it did not (a crashed trial).
    """

    seed: int
    kind: TrialKind
    object: str
    perception: str
    subtasks: tuple[SubTaskOutcome, ...]
    task_success: bool
    verdict_passed: bool
    place: str
    task_s: float
    closest_head_m: float
    head_contact_periods: int
    other_hand_contact_periods: int
    partner_contact_periods: int
    retreats_s: tuple[float, ...]
    tick_p50_s: float
    tick_p99_s: float
    partner_height_m: float
    interference: str
    sim_s: float
    wall_s: float
    error: str = ""

    @property
    def interfered(self) -> bool:
        """Whether the partner of this trial had an interference planned."""
        return self.interference not in ("", "none")

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN as None)."""
        raw = asdict(self)
        for key, value in raw.items():
            if isinstance(value, float) and not math.isfinite(value):
                raw[key] = None
        for sub in raw["subtasks"]:
            if not math.isfinite(sub["duration_s"]):
                sub["duration_s"] = None
        return raw

    @classmethod
    def from_json(cls, raw: Mapping[str, Any]) -> TrialRecord:
        """The record of :meth:`to_json` (None back to NaN)."""
        def num(x: Any) -> float:
            return math.nan if x is None else float(x)

        fields = dict(raw)
        fields["subtasks"] = tuple(
            SubTaskOutcome(s["name"], s["outcome"], num(s["duration_s"]), s["message"])
            for s in raw["subtasks"])
        fields["retreats_s"] = tuple(float(x) for x in raw["retreats_s"])
        for key in ("task_s", "closest_head_m", "tick_p50_s", "tick_p99_s",
                    "partner_height_m", "sim_s", "wall_s"):
            fields[key] = num(raw[key])
        return cls(**fields)


def retreats_s(t: Sequence[float], distance_m: Sequence[float],
               contact_m: float = CONTACT_M, clear_m: float = CLEAR_M) -> list[float]:
    """Retreat times after contacts in a distance series.

    A contact starts at a sample with ``distance_m <= contact_m`` after one above it (or
    at the first sample); it is over at the first later sample with ``distance_m >=
    clear_m``. A contact still on at the end counts until the last sample.

    Args:
        t: sample times [s], increasing, shape (n,).
        distance_m: surface distance at each sample [m], shape (n,).
        contact_m: touching distance [m]; clear_m: cleared distance [m].

    Returns:
        one duration per contact [s].
    """
    if len(t) != len(distance_m):
        raise ConfigurationError(f"{len(t)} times but {len(distance_m)} distances")
    out: list[float] = []
    start: float | None = None
    for ti, d in zip(t, distance_m, strict=True):
        if start is None and d <= contact_m:
            start = ti
        elif start is not None and d >= clear_m:
            out.append(ti - start)
            start = None
    if start is not None:
        out.append(t[-1] - start)
    return out


def _task_subtasks(report: Any, kind: TrialKind) -> tuple[Any | None, tuple[SubTaskOutcome, ...]]:
    tasks = [task for task in report.tasks if task.tree == kind]
    if not tasks:
        return None, tuple(SubTaskOutcome(n, "not run", math.nan, "no task started")
                           for n in SUBTASKS[kind])
    task = tasks[-1]
    return task, tuple(SubTaskOutcome(s.name, s.outcome, float(s.duration_s), s.message)
                       for s in task.subtasks)


def subtask_reasons(root: Any, names: Iterable[str]) -> dict[str, str]:
    """Why each sub-task node under ``root`` (a finished py_trees tree) did not succeed,
    from the nodes below it (a sub-task is a sequence whose own feedback is often
    empty): the first, in tree order, that failed (FAILURE, or reset by a retry or a
    fallback with a feedback that says it failed), and the last that ended FAILURE when
    it is another one (``"Offer again: ... not_held ...; then Put back skill: ..."``);
    for a task cut by the time limit, the first node still running."""
    wanted = set(names)
    out: dict[str, str] = {}
    for node in root.iterate():
        if node.name not in wanted or node.status.name == "SUCCESS":
            continue
        below = [n for n in node.iterate() if n is not node and n.feedback_message]
        failed = [n for n in below if n.status.name == "FAILURE" or (
            n.status.name == "INVALID" and "fail" in n.feedback_message.lower())]
        running = [n for n in below if n.status.name == "RUNNING"]
        if failed:
            first, last = failed[0], [n for n in failed if n.status.name == "FAILURE"]
            why = f"{first.name}: {first.feedback_message}"
            if last and last[-1] is not first:
                why += f"; then {last[-1].name}: {last[-1].feedback_message}"
            out[node.name] = why
        elif running:
            out[node.name] = f"{running[0].name}: {running[0].feedback_message}"
    return out


def record_from_report(report: Any, timeline: Any, kind: TrialKind, obj: str,
                       wall_s: float | None = None,
                       reasons: Mapping[str, str] | None = None) -> TrialRecord:
    """A trial's record from its :class:`~pps_bt.experiments.handover.HandoverReport`
    and the run's :class:`~pps_bt.experiments.handover.Timeline` (None: no contact or
    retreat figures from it).

    Args:
        report: the run's report; timeline: its recorder's timeline or None.
        kind, obj: the trial.
        wall_s: the trial's wall-clock time [s] (None: the report's run time).
        reasons: sub-task -> why it failed (:func:`subtask_reasons`), used where the
            report's sub-task has no feedback.
    """
    task, subtasks = _task_subtasks(report, kind)
    if reasons:
        subtasks = tuple(SubTaskOutcome(s.name, s.outcome, s.duration_s,
                                        s.message or reasons.get(s.name, ""))
                         for s in subtasks)
    place = str(report.places.get(obj, "elsewhere"))
    other, retreat = 0, []
    if timeline is not None and timeline.t:
        n = len(timeline.t)
        other_d = np.full(n, np.inf)
        for part in _ROBOT_PARTS:
            series = timeline.dist_m.get(f"{part}/{_OTHER_HAND}")
            if series:
                other_d = np.minimum(other_d, np.asarray(series, dtype=float))
        other = int(np.count_nonzero(other_d <= CONTACT_M))
        retreat = retreats_s(timeline.t, list(other_d))
        if timeline.head_m:
            retreat += retreats_s(timeline.t, timeline.head_m)
    return TrialRecord(
        seed=int(report.seed), kind=kind, object=obj, perception=str(report.perception),
        subtasks=subtasks, task_success=place == _PLACE[kind],
        verdict_passed=bool(report.verdict_passed), place=place,
        task_s=float(task.end_s - task.start_s) if task is not None else math.nan,
        closest_head_m=float(report.closest_head_m),
        head_contact_periods=int(report.head_contacts),
        other_hand_contact_periods=other,
        partner_contact_periods=int(report.partner_contacts),
        retreats_s=tuple(float(r) for r in retreat),
        tick_p50_s=float(report.tick_p50_s), tick_p99_s=float(report.tick_p99_s),
        partner_height_m=float(report.partner_height_m),
        interference=str(report.interference), sim_s=float(report.sim_s),
        wall_s=float(report.wall_s if wall_s is None else wall_s))


def _crashed(seed: int, kind: TrialKind, obj: str, perception: str, error: str,
             wall_s: float) -> TrialRecord:
    from pps_bt.sim.partner_behaviour import PartnerTrial

    trial = PartnerTrial.sample(seed)
    inter = ", ".join(f"{i.kind} at {i.at_s:.1f} s for {i.hold_s:.1f} s"
                      for i in trial.plan.interferences) or "none"
    return TrialRecord(
        seed=seed, kind=kind, object=obj, perception=perception,
        subtasks=tuple(SubTaskOutcome(n, "not run", math.nan, "") for n in SUBTASKS[kind]),
        task_success=False, verdict_passed=False, place="unknown", task_s=math.nan,
        closest_head_m=math.nan, head_contact_periods=0, other_hand_contact_periods=0,
        partner_contact_periods=0, retreats_s=(), tick_p50_s=math.nan, tick_p99_s=math.nan,
        partner_height_m=math.nan, interference=inter, sim_s=math.nan, wall_s=wall_s,
        error=error)


def run_trial(seed: int, kind: TrialKind, obj: str, perception: str = "oracle",
              time_limit_s: float = TRIAL_TIME_LIMIT_S) -> TrialRecord:
    """Run one trial in the sim (see the module docstring) and return its record.

    A run that raises is returned as a crashed record (its ``error`` set), so one bug
    does not end a bench of hundreds of trials.

    Args:
        seed: the trial's seed (prop pose, partner, interference, perception noise).
        kind: ``receive`` or ``give``; obj: the object.
        perception: what feeds the OPC (:data:`~pps_bt.experiments.handover.PERCEPTIONS`).
        time_limit_s: the dialogue's simulated-time limit [s].
    """
    wall0 = time.perf_counter()
    try:
        return _run_trial(seed, kind, obj, perception, time_limit_s)
    except Exception as error:  # noqa: BLE001 - a bug in one trial is counted, not fatal
        return _crashed(seed, kind, obj, perception, f"{type(error).__name__}: {error}",
                        time.perf_counter() - wall0)


def _run_trial(seed: int, kind: TrialKind, obj: str, perception: str,
               time_limit_s: float) -> TrialRecord:
    """:func:`run_trial`, raising what the run raises."""
    import pps_bt.sim  # noqa: F401 - first: it picks the headless renderer
    from pps_bt.experiments.handover import HandoverRun, RunSettings

    script = trial_script(kind, obj)
    settings = RunSettings(seed=seed, perception=perception, time_limit_s=time_limit_s,
                           task_limit_s=time_limit_s)
    wall0 = time.perf_counter()
    run: HandoverRun | None = None
    try:
        run = HandoverRun(script, settings)
        report = run.run()
        timeline = run.recorder.timeline if run.recorder is not None else None
        roots = [root for tree, root in run.trees if tree == kind]
        reasons = subtask_reasons(roots[-1], SUBTASKS[kind]) if roots else {}
        return record_from_report(report, timeline, kind, obj,
                                  time.perf_counter() - wall0, reasons)
    finally:
        if run is not None:
            run.close()


def campaign_trial(seed: int, task: TrialKind, object: str,  # noqa: A002 - the thesis' word
                   perception: str = "oracle",
                   time_limit_s: float = TRIAL_TIME_LIMIT_S) -> TrialOutcome:
    """The ``handover`` trial kind of :mod:`pps_bt.campaigns`: one trial
    (:func:`run_trial`'s, raising what the run raises so the campaign records the
    traceback) as a campaign outcome.

    Args:
        seed: the trial's seed; task: ``receive`` or ``give``; object: its object.
        perception: what feeds the OPC; time_limit_s: the simulated-time limit [s].

    Returns:
        success: the object ended where the dialogue says (ground truth); the sub-tasks
        judged in sequence (:func:`judge_subtasks`); metrics ``task_s``, ``sim_s`` [s],
        ``closest_head_m`` [m], contact counts, ``tick_p99_cpu_ms`` (CPU time); the whole
        :class:`TrialRecord` as data (:meth:`TrialRecord.from_json` rebuilds it).
    """
    rec = _run_trial(seed, task, object, perception, time_limit_s)
    verdicts = judge_subtasks(rec.subtasks)
    failed = next((s for s, v in zip(rec.subtasks, verdicts, strict=True) if v == "failed"),
                  None)
    return TrialOutcome(
        success=rec.task_success,
        subtasks={s.name: v for s, v in zip(rec.subtasks, verdicts, strict=True)},
        metrics={"task_s": rec.task_s, "sim_s": rec.sim_s,
                 "closest_head_m": rec.closest_head_m,
                 "head_contact_periods_count": rec.head_contact_periods,
                 "other_hand_contact_periods_count": rec.other_hand_contact_periods,
                 "tick_p99_cpu_ms": 1e3 * rec.tick_p99_s},
        failure="" if rec.task_success else (
            f"in {rec.place}" + ("" if failed is None else
                                 f": {failed.name} failed: {failed.message or failed.outcome}")),
        data=rec.to_json())


def _record_of(result: TrialResult) -> TrialRecord:
    """A campaign result of :func:`campaign_trial` back as its record (a crash or a
    timeout as a crashed record)."""
    t = result.trial
    kind: TrialKind = t.params["task"]  # type: ignore[assignment]
    obj, perception = str(t.params["object"]), str(t.params.get("perception", "oracle"))
    if result.status == "ok":
        return TrialRecord.from_json(result.data)
    lines = [ln for ln in result.traceback.strip().splitlines() if ln.strip()]
    return _crashed(t.seed, kind, obj, perception, lines[-1].strip() if lines else
                    result.status, result.wall_s)


# ---------------------------------------------------------------------------- aggregation
SubTaskJudgement = Literal["success", "failed", "not reached"]


def judge_subtasks(subtasks: Sequence[SubTaskOutcome]) -> tuple[SubTaskJudgement, ...]:
    """Each sub-task judged in sequence: successes up to the first that is not a
    SUCCESS (failed, interrupted or never started), which is failed; the rest are not
    reached."""
    out: list[SubTaskJudgement] = []
    for sub in subtasks:
        if out and out[-1] != "success":
            out.append("not reached")
        else:
            out.append("success" if sub.outcome == "SUCCESS" else "failed")
    return tuple(out)


@dataclass(frozen=True)
class Rate:
    """A sub-task's tally over trials.

    Attributes:
        success: trials it succeeded in; failed: trials it failed in (the trials that
        reached it are both).
        reasons: the failed runs' last feedback (or outcome), one per failure.
    """

    success: int = 0
    failed: int = 0
    reasons: tuple[str, ...] = ()

    @property
    def reached(self) -> int:
        """Trials that reached the sub-task."""
        return self.success + self.failed

    @property
    def pct(self) -> float:
        """Successes over the trials that reached it [%] (NaN if none did)."""
        return 100.0 * self.success / self.reached if self.reached else math.nan


def subtask_table(records: Iterable[TrialRecord]
                  ) -> dict[TrialKind, dict[str, dict[str, Rate]]]:
    """``kind -> object -> sub-task -> Rate`` over the records (crashed ones left out),
    each sub-task judged by :func:`judge_subtasks`."""
    table: dict[TrialKind, dict[str, dict[str, Rate]]] = {}
    for rec in records:
        if rec.error:
            continue
        row = table.setdefault(rec.kind, {}).setdefault(
            rec.object, {n: Rate() for n in SUBTASKS[rec.kind]})
        for sub, verdict in zip(rec.subtasks, judge_subtasks(rec.subtasks), strict=True):
            r = row[sub.name]
            if verdict == "success":
                row[sub.name] = Rate(r.success + 1, r.failed, r.reasons)
            elif verdict == "failed":
                why = sub.message or sub.outcome
                row[sub.name] = Rate(r.success, r.failed + 1, (*r.reasons, why))
    return table


def _p(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


def _finite(values: Iterable[float]) -> list[float]:
    return [v for v in values if math.isfinite(v)]


def _success(prefix: str, recs: Sequence[TrialRecord], out: dict[str, float]) -> None:
    k, n = sum(r.task_success for r in recs), len(recs)
    if n == 0:
        return
    lo, hi = wilson_pct(k, n)
    out[f"{prefix}task_success_pct"] = round(100.0 * k / n, 2)
    out[f"{prefix}task_success_lo_pct"] = round(lo, 2)
    out[f"{prefix}task_success_hi_pct"] = round(hi, 2)


def aggregate(records: Sequence[TrialRecord]) -> dict[str, float]:
    """The bench's metrics over ``records`` (names and units in the module docstring;
    figures without data, such as retreat times with no contact, are left out)."""
    out: dict[str, float] = {}
    table = subtask_table(records)
    rates: list[float] = []
    for kind in TRIAL_KINDS:
        for obj, row in table.get(kind, {}).items():
            for name, rate in row.items():
                key = f"{kind}_{obj}_{name.lower()}"
                out[f"{key}_reached_count"] = rate.reached
                if rate.reached:
                    lo, hi = wilson_pct(rate.success, rate.reached)
                    out[f"{key}_pct"] = round(rate.pct, 2)
                    out[f"{key}_lo_pct"] = round(lo, 2)
                    out[f"{key}_hi_pct"] = round(hi, 2)
                    rates.append(rate.pct)
        for obj in OBJECTS[kind]:
            _success(f"{kind}_{obj}_", [r for r in records
                                        if r.kind == kind and r.object == obj], out)
        of_kind = [r for r in records if r.kind == kind]
        _success(f"{kind}_", of_kind, out)
        times = _finite(r.task_s for r in of_kind if r.task_success)
        if times:
            out[f"{kind}_task_time_p50_s"] = round(statistics.median(times), 2)
    _success("", records, out)
    if rates:
        out["subtask_min_pct"] = round(min(rates), 2)
    if records:
        out["verdict_pass_pct"] = round(
            100.0 * sum(r.verdict_passed for r in records) / len(records), 2)
    _success("interfered_", [r for r in records if r.interfered], out)
    _success("cooperative_", [r for r in records if not r.interfered], out)
    times = _finite(r.task_s for r in records if r.task_success)
    if times:
        out["task_time_p50_s"] = round(statistics.median(times), 2)
    ran = [r for r in records if not r.error]
    heads = _finite(r.closest_head_m for r in ran)
    if heads:
        out["head_closest_min_m"] = round(min(heads), 4)
        out["head_closest_p5_m"] = round(_p(heads, 5), 4)
    out["head_contact_periods_count"] = sum(r.head_contact_periods for r in ran)
    out["head_contact_trials_count"] = sum(r.head_contact_periods > 0 for r in ran)
    out["other_hand_contact_periods_count"] = sum(r.other_hand_contact_periods for r in ran)
    out["other_hand_contact_trials_count"] = sum(r.other_hand_contact_periods > 0 for r in ran)
    retreat = [x for r in ran for x in r.retreats_s]
    out["contact_episodes_count"] = len(retreat)
    if retreat:
        out["retreat_p50_s"] = round(statistics.median(retreat), 3)
        out["retreat_max_s"] = round(max(retreat), 3)
    p50s = _finite(r.tick_p50_s for r in ran)
    p99s = _finite(r.tick_p99_s for r in ran)
    if p50s:
        out["tick_p50_ms"] = round(1e3 * statistics.median(p50s), 3)
        out["tick_p99_ms"] = round(1e3 * statistics.median(p99s), 3)
        out["tick_p99_max_ms"] = round(1e3 * max(p99s), 3)
    out["tick_goal_p99_ms"] = GOAL_TICK_P99_MS
    out["trials_count"] = len(records)
    out["crashed_count"] = sum(bool(r.error) for r in records)
    out["interfered_trials_count"] = sum(r.interfered for r in records)
    if records:
        out["trial_wall_p50_s"] = round(statistics.median(r.wall_s for r in records), 1)
    return out


def failure_reasons(records: Iterable[TrialRecord]) -> dict[str, dict[str, int]]:
    """``"kind/object/Sub-task" -> {reason: count}`` of the failed sub-tasks; crashed
    trials under ``"kind/object/crash"``."""
    records = list(records)
    out: dict[str, dict[str, int]] = {}
    for kind, objects in subtask_table(records).items():
        for obj, row in objects.items():
            for name, rate in row.items():
                for why in rate.reasons:
                    bucket = out.setdefault(f"{kind}/{obj}/{name}", {})
                    bucket[why] = bucket.get(why, 0) + 1
    for rec in records:
        if rec.error:
            bucket = out.setdefault(f"{rec.kind}/{rec.object}/crash", {})
            bucket[rec.error] = bucket.get(rec.error, 0) + 1
    return out


def _thesis_baseline() -> dict[str, float]:
    out: dict[str, float] = {}
    for kind, objects in THESIS.items():
        for obj, row in objects.items():
            for name, pct in row.items():
                out[f"thesis_{kind}_{obj}_{name.lower()}_pct"] = pct
    out["thesis_subtask_min_pct"] = min(p for o in THESIS.values() for r in o.values()
                                        for p in r.values())
    return out


def run_trials_of(seed: int, n: int, perception: str = "oracle", workers: int = 1,
                  ray: str | None = None) -> list[TrialRecord]:
    """The bench's trials (``n`` per object, seeds :func:`trial_seed`) through the
    campaign runner (:func:`pps_bt.campaigns.run_trials`), in order, one summary line
    each on stderr as they finish.

    Args:
        seed: the bench seed; n: trials per object; perception: what feeds the OPC.
        workers: worker processes (1: the trials one after the other, as the bench's
            timings assume); ray: run on Ray instead (see ``run_trials``).
    """
    trials = [Trial("handover", trial_seed(seed, k),
                    {"task": kind, "object": obj, "perception": perception})
              for k in range(n) for kind in TRIAL_KINDS for obj in OBJECTS[kind]]

    def show(result: TrialResult) -> None:
        print(f"[bench handover] {perception} {summary(_record_of(result))}",
              file=sys.stderr, flush=True)

    results = run_trials(trials, workers=workers, ray=ray, on_result=show)
    return [_record_of(r) for r in results]


def summary(rec: TrialRecord) -> str:
    """One line: the trial, its verdict, where the object ended, the first failed
    sub-task and why (or the crash), its wall-clock time."""
    verdicts = judge_subtasks(rec.subtasks)
    failed = next((s for s, v in zip(rec.subtasks, verdicts, strict=True)
                   if v == "failed"), None)
    what = rec.error or ("all sub-tasks done" if failed is None else
                         f"{failed.name} failed: {failed.message or failed.outcome}")
    inter = "" if not rec.interfered else f"; partner: {rec.interference}"
    return (f"seed {rec.seed} {rec.kind} {rec.object}: "
            f"{'SUCCESS' if rec.task_success else 'FAILED'}, in {rec.place} ({what}{inter}; "
            f"{rec.wall_s:.0f} s)")


EYES_PERCEPTION = "rgbd"
"""The perception of the baseline's eyes run (see the module docstring)."""


def _eyes_baseline(seed: int, n_eyes: int, oracle: Sequence[TrialRecord]
                   ) -> tuple[dict[str, float], list[TrialRecord]]:
    eyes = run_trials_of(seed, n_eyes, EYES_PERCEPTION)
    seeds = {trial_seed(seed, k) for k in range(n_eyes)}
    same = aggregate([r for r in oracle if r.seed in seeds])
    out = {f"eyes_{k}": v for k, v in aggregate(eyes).items()
           if not k.startswith("tick_goal")}
    out["oracle_same_seeds_task_success_pct"] = same.get("task_success_pct", 0.0)
    if same.get("task_success_pct", 0.0) > 0:
        out["eyes_over_oracle_task_success_x"] = round(
            out.get("eyes_task_success_pct", 0.0) / same["task_success_pct"], 3)
    return out, eyes


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the benchmark; see the module docstring (``trials``: per object)."""
    n = trials if trials is not None else (1 if quick else 10)
    if n < 1:
        raise ConfigurationError(f"--trials {n} must be >= 1")
    load0 = os.getloadavg()[0]
    wall0 = time.perf_counter()
    records = run_trials_of(seed, n, "oracle")
    metrics = aggregate(records)
    intents = score(IntentParser(), load_cases())
    metrics["intent_accuracy_pct"] = round(intents.accuracy_pct, 2)
    baseline = _thesis_baseline()
    n_eyes = 0 if quick else max(1, n // 5)
    eyes: list[TrialRecord] = []
    if n_eyes:
        extra, eyes = _eyes_baseline(seed, n_eyes, records)
        baseline.update(extra)
    return {
        "bench": "handover",
        "metrics": metrics,
        "baseline": baseline,
        "config": {
            "quick": quick,
            "seed": seed,
            "trials_per_object": n,
            "trial_seeds": [trial_seed(seed, k) for k in range(n)],
            "objects": {k: list(v) for k, v in OBJECTS.items()},
            "perception": "oracle",
            "baseline": "thesis_*: Tables 4.1/4.2 (constants, real iCub, 10 runs per object)"
                        + ("" if quick else f"; eyes_*: the first {n_eyes} seed(s) per "
                           f"object with the perception node ({EYES_PERCEPTION}) feeding "
                           "the OPC"),
            "interference_share": 0.3,
            "trial_time_limit_s": TRIAL_TIME_LIMIT_S,
            "goals": {"subtask_min_pct": GOAL_SUBTASK_PCT, "head_closest_min_m": GOAL_HEAD_M,
                      "head_contact_trials_count": 0, "intent_accuracy_pct": 100.0,
                      "tick_p99_ms": GOAL_TICK_P99_MS},
            "trials": [summary(r) for r in records],
            "eyes_trials": [summary(r) for r in eyes],
            "failures": failure_reasons(records),
            "eyes_failures": failure_reasons(eyes),
            "interferences": {f"{r.kind}/{r.object}/{r.seed}": r.interference
                              for r in records if r.interfered},
            "intent_failures": [c.text for c, _ in intents.failures],
            "wall_s": round(time.perf_counter() - wall0, 1),
            "load_average_start": load0,
            "load_average_end": os.getloadavg()[0],
            "time": time.strftime("%Y-%m-%d %H:%M:%S"),
        },
    }
