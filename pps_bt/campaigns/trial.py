"""Trials and their results: the values that cross between a campaign and its workers.

A :class:`Trial` is one run of a trial kind (a function ``(seed, **params) ->
TrialOutcome``, see :mod:`pps_bt.campaigns.kinds`) with its parameters and seed; its
:attr:`Trial.id` depends on those three only, so a restarted campaign recognises the
trials it already ran. The function returns a :class:`TrialOutcome` (what happened, by
the trial's own judgement); the runner wraps it into a :class:`TrialResult` with the
status (``ok``, ``crashed``, ``timeout``), the traceback of a crash, the timings and the
worker's memory. Everything here is plain data, JSON-ready through ``to_json``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any, Literal, get_args

from pps_bt.campaigns.errors import CampaignConfigError

__all__ = ["DEFAULT_TIME_LIMIT_S", "MACHINE_METRIC_SUFFIXES", "Param", "STATUSES",
           "SUBTASK_VERDICTS", "Status", "SubtaskVerdict", "Trial", "TrialOutcome",
           "TrialResult", "outcome_from"]

Param = str | int | float | bool
"""A trial parameter's value: a JSON scalar (lists would make grids ambiguous)."""

Status = Literal["ok", "crashed", "timeout"]
STATUSES: tuple[Status, ...] = get_args(Status)
"""``ok``: the trial function returned; ``crashed``: it raised, or its worker died;
``timeout``: it ran past its time limit and its worker was killed."""

SubtaskVerdict = Literal["success", "failed", "not reached"]
SUBTASK_VERDICTS: tuple[SubtaskVerdict, ...] = get_args(SubtaskVerdict)
"""A sub-task's verdict in a trial (judged in sequence: the first that is not a success
is failed, the later ones are not reached; the form of thesis Tables 4.1/4.2)."""

MACHINE_METRIC_SUFFIXES = ("_wall_s", "_wall_ms", "_cpu_s", "_cpu_ms")
"""Metric name endings of figures that measure the machine, not the trial."""

DEFAULT_TIME_LIMIT_S = 600.0
"""A trial's wall-clock limit unless the campaign sets one [s]."""


def _frozen(mapping: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping))


def _reduce(obj: Any) -> tuple[Any, tuple[Any, ...]]:
    """Pickle support for the dataclasses here (their read-only mappings do not pickle)."""
    values = (getattr(obj, f.name) for f in fields(obj))
    return type(obj), tuple(dict(v) if isinstance(v, MappingProxyType) else v for v in values)


@dataclass(frozen=True)
class Trial:
    """One run of a trial kind.

    Attributes:
        kind: a registered kind (``planner``, ``handover``, ...) or a
            ``package.module:function`` path.
        seed: the trial's seed; the trial function draws all its randomness from it.
        params: the keyword arguments of the trial function (JSON scalars), read-only.
        time_limit_s: wall-clock limit [s]; past it the worker is killed and the trial
            recorded as ``timeout``. Not part of :attr:`id`.
    """

    kind: str
    seed: int
    params: Mapping[str, Param] = field(default_factory=dict)
    time_limit_s: float = DEFAULT_TIME_LIMIT_S

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or not self.kind:
            raise CampaignConfigError(f"trial kind {self.kind!r} must be a non-empty name")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise CampaignConfigError(f"trial seed {self.seed!r} must be an integer")
        for name, value in self.params.items():
            if not isinstance(name, str) or not name.isidentifier():
                raise CampaignConfigError(f"parameter name {name!r} must be an identifier")
            if not isinstance(value, str | int | float | bool):
                raise CampaignConfigError(
                    f"parameter {name} = {value!r} must be a string, number or boolean")
            if isinstance(value, float) and not math.isfinite(value):
                raise CampaignConfigError(f"parameter {name} = {value} must be finite")
        if "seed" in self.params:
            raise CampaignConfigError("'seed' is the trial's own seed, not a parameter")
        if not (isinstance(self.time_limit_s, int | float) and self.time_limit_s > 0
                and math.isfinite(self.time_limit_s)):
            raise CampaignConfigError(
                f"time_limit_s = {self.time_limit_s!r} must be a positive number of seconds")
        object.__setattr__(self, "params", _frozen(dict(sorted(self.params.items()))))

    def __hash__(self) -> int:
        return hash(self.id)

    __reduce__ = _reduce

    @property
    def id(self) -> str:
        """16 hex digits from the kind, parameters and seed (stable across runs)."""
        key = json.dumps([self.kind, dict(self.params), self.seed], sort_keys=True)
        return hashlib.sha1(key.encode("utf-8")).hexdigest()[:16]

    @property
    def group(self) -> str:
        """The trial without its seed (``planner mode=points``): the rows of a report."""
        return " ".join([self.kind, *(f"{k}={v}" for k, v in self.params.items())])

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"kind": self.kind, "seed": self.seed, "params": dict(self.params),
                "time_limit_s": self.time_limit_s}

    @classmethod
    def from_json(cls, raw: Mapping[str, Any]) -> Trial:
        """The trial of :meth:`to_json`."""
        return cls(str(raw["kind"]), int(raw["seed"]), dict(raw.get("params") or {}),
                   float(raw.get("time_limit_s", DEFAULT_TIME_LIMIT_S)))


def _clean_metrics(metrics: Mapping[str, Any], where: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, value in metrics.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise CampaignConfigError(f"{where}: metric {name} = {value!r} is not a number")
        out[str(name)] = float(value)
    return out


def _clean_subtasks(subtasks: Mapping[str, Any], where: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for name, verdict in subtasks.items():
        if verdict not in SUBTASK_VERDICTS:
            raise CampaignConfigError(
                f"{where}: sub-task {name} = {verdict!r}; use one of {SUBTASK_VERDICTS}")
        out[str(name)] = str(verdict)
    return out


@dataclass(frozen=True)
class TrialOutcome:
    """What a trial function returns: the trial's own judgement of its run.

    Attributes:
        success: the trial's task succeeded.
        subtasks: sub-task -> verdict (:data:`SUBTASK_VERDICTS`), in the task's order.
        metrics: name -> number, the unit in the name's suffix (``cost_hand_m``,
            ``closest_head_m``); NaN where a figure has no value. Figures that measure
            the machine rather than the trial (wall-clock or CPU time) end in
            ``_wall_s``, ``_wall_ms``, ``_cpu_s`` or ``_cpu_ms``: they are left out when
            results of two backends are compared (:meth:`TrialResult.outcome_key`).
        failure: why it failed (an expected failure, e.g. ``Plan failed: no path``).
        bag: the path of the run's bag, ``""`` if none was recorded.
        data: the kind's own JSON-ready record (e.g. a handover trial's full record).
    """

    success: bool
    subtasks: Mapping[str, str] = field(default_factory=dict)
    metrics: Mapping[str, float] = field(default_factory=dict)
    failure: str = ""
    bag: str = ""
    data: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "success", bool(self.success))
        object.__setattr__(self, "subtasks",
                           _frozen(_clean_subtasks(self.subtasks, "trial outcome")))
        object.__setattr__(self, "metrics",
                           _frozen(_clean_metrics(self.metrics, "trial outcome")))
        object.__setattr__(self, "data", _frozen(self.data))

    __reduce__ = _reduce


def outcome_from(value: Any) -> TrialOutcome:
    """A trial function's return value as a :class:`TrialOutcome`: an outcome itself, a
    bool (success only) or a mapping with the outcome's fields (for plug-in functions
    that do not import pps_bt).

    Raises:
        CampaignConfigError: anything else, or a mapping with unknown keys.
    """
    if isinstance(value, TrialOutcome):
        return value
    if isinstance(value, bool):
        return TrialOutcome(success=value)
    if isinstance(value, Mapping):
        known = {"success", "subtasks", "metrics", "failure", "bag", "data"}
        extra = set(value) - known
        if extra or "success" not in value:
            raise CampaignConfigError(
                f"a trial function's dict needs 'success' and only {sorted(known)}; "
                f"it has {sorted(value)}")
        return TrialOutcome(**dict(value))
    raise CampaignConfigError(
        f"a trial function must return a TrialOutcome, a bool or a dict, not "
        f"{type(value).__name__}")


def _json_float(x: float) -> float | None:
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class TrialResult:
    """A finished trial, as the runner records it.

    Attributes:
        trial: the trial; index: its position in the campaign.
        status: ``ok``, ``crashed`` or ``timeout`` (:data:`STATUSES`).
        success: the outcome's success (False unless ``ok``).
        subtasks, metrics, failure, bag, data: the outcome's (empty unless ``ok``).
        traceback: the crash's traceback, or what killed the worker; ``""`` if ``ok``.
        wall_s: the trial function's wall-clock time in its worker [s] (for a timeout,
            the time until it was killed).
        worker: which worker ran it (``local-0 pid 1234``, ``ray pid 99 on node``).
        rss_mb: the worker's resident memory after the trial [MiB] (NaN if unknown).
        finished_at: when it was recorded, Unix time [s].
    """

    trial: Trial
    index: int
    status: Status
    success: bool = False
    subtasks: Mapping[str, str] = field(default_factory=dict)
    metrics: Mapping[str, float] = field(default_factory=dict)
    failure: str = ""
    bag: str = ""
    data: Mapping[str, Any] = field(default_factory=dict)
    traceback: str = ""
    wall_s: float = math.nan
    worker: str = ""
    rss_mb: float = math.nan
    finished_at: float = math.nan

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise CampaignConfigError(f"status {self.status!r}: use one of {STATUSES}")
        object.__setattr__(self, "subtasks", _frozen(self.subtasks))
        object.__setattr__(self, "metrics", _frozen(self.metrics))
        object.__setattr__(self, "data", _frozen(self.data))

    __reduce__ = _reduce

    @classmethod
    def from_outcome(cls, trial: Trial, index: int, outcome: TrialOutcome,
                     **timing: Any) -> TrialResult:
        """An ``ok`` result of ``outcome``; ``timing``: wall_s, worker, rss_mb, finished_at."""
        return cls(trial, index, "ok", outcome.success, outcome.subtasks, outcome.metrics,
                   outcome.failure, outcome.bag, outcome.data, **timing)

    @property
    def reason(self) -> str:
        """Why it did not succeed: the failure, or the last line of the traceback."""
        if self.status == "ok":
            return self.failure
        lines = [ln for ln in self.traceback.strip().splitlines() if ln.strip()]
        return f"{self.status}: {lines[-1].strip() if lines else '?'}"

    def outcome_key(self) -> tuple[Any, ...]:
        """Everything that depends on the trial and its seed only (no timings, no
        worker): equal for the same trial on any backend."""
        metrics = tuple((k, None if math.isnan(v) else round(v, 9))
                        for k, v in sorted(self.metrics.items())
                        if not k.endswith(MACHINE_METRIC_SUFFIXES))
        return (self.trial.id, self.status, self.success, tuple(self.subtasks.items()),
                metrics, self.failure)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN as None), one line of the campaign's journal."""
        return {
            "id": self.trial.id, "index": self.index, **self.trial.to_json(),
            "status": self.status, "success": self.success,
            "subtasks": dict(self.subtasks),
            "metrics": {k: _json_float(v) for k, v in self.metrics.items()},
            "failure": self.failure, "bag": self.bag, "data": dict(self.data),
            "traceback": self.traceback, "wall_s": _json_float(self.wall_s),
            "worker": self.worker, "rss_mb": _json_float(self.rss_mb),
            "finished_at": _json_float(self.finished_at),
        }

    @classmethod
    def from_json(cls, raw: Mapping[str, Any]) -> TrialResult:
        """The result of :meth:`to_json`."""
        def num(x: Any) -> float:
            return math.nan if x is None else float(x)

        return cls(
            trial=Trial.from_json(raw), index=int(raw["index"]), status=raw["status"],
            success=bool(raw["success"]), subtasks=dict(raw.get("subtasks") or {}),
            metrics={k: num(v) for k, v in (raw.get("metrics") or {}).items()},
            failure=str(raw.get("failure", "")), bag=str(raw.get("bag", "")),
            data=dict(raw.get("data") or {}), traceback=str(raw.get("traceback", "")),
            wall_s=num(raw.get("wall_s")), worker=str(raw.get("worker", "")),
            rss_mb=num(raw.get("rss_mb")), finished_at=num(raw.get("finished_at")))
