"""Campaigns: many trials as a grid or a seeded random sample, from YAML or from Python.

A campaign file (``examples/campaigns/*.yaml``; the full format in ``docs/campaigns.md``)::

    name: planner-sweep            # required: names the output folder
    description: modular time limit against cost (thesis Fig. 5.10)
    time_limit_s: 120              # per trial, wall clock [s] (default 600)
    workers: 2                     # default for --workers
    trials:                        # one or more blocks, each expanded into trials
      - kind: planner              # a registered kind or package.module:function
        seeds: 20                  # 0..19; or a list [3, 5]; or {start: 100, count: 20}
        params: {mode: points}     # fixed parameters
        grid:                      # every combination of these values
          modular_time_s: [0.05, 0.1, 0.2]
        sample:                    # and/or count seeded random draws of these
          count: 4
          seed: 7
          params:
            total_time_s: {uniform: [1.0, 3.0]}   # also loguniform, randint, choice
        time_limit_s: 60           # this block's trials (overrides the campaign's)

A block's trials are every grid combination, times every sample draw, times every seed,
in that nesting (seeds innermost). Every parameter is checked against the kind's
function before anything runs (:func:`~pps_bt.campaigns.kinds.check_params`); errors
say ``file:line: reason``.

In Python, :func:`grid` and :func:`sample` build the same trials and :class:`Campaign`
holds them.
"""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.error import MarkedYAMLError, YAMLError

from pps_bt.campaigns.errors import CampaignConfigError, CampaignFileError
from pps_bt.campaigns.kinds import check_params
from pps_bt.campaigns.trial import DEFAULT_TIME_LIMIT_S, Param, Trial

__all__ = ["Campaign", "Choice", "Distribution", "LogUniform", "RandInt", "Uniform", "grid",
           "load_campaign", "parse_campaign", "sample"]


@dataclass(frozen=True)
class Uniform:
    """A float drawn uniformly in [lo, hi]."""

    lo: float
    hi: float

    def draw(self, rng: random.Random) -> Param:
        return rng.uniform(self.lo, self.hi)


@dataclass(frozen=True)
class LogUniform:
    """A float whose logarithm is uniform in [log lo, log hi] (0 < lo < hi)."""

    lo: float
    hi: float

    def draw(self, rng: random.Random) -> Param:
        return math.exp(rng.uniform(math.log(self.lo), math.log(self.hi)))


@dataclass(frozen=True)
class RandInt:
    """An integer drawn uniformly in [lo, hi], both included."""

    lo: int
    hi: int

    def draw(self, rng: random.Random) -> Param:
        return rng.randint(self.lo, self.hi)


@dataclass(frozen=True)
class Choice:
    """One of ``values``, each as likely."""

    values: tuple[Param, ...]

    def draw(self, rng: random.Random) -> Param:
        return self.values[rng.randrange(len(self.values))]


Distribution = Uniform | LogUniform | RandInt | Choice


def _check_distribution(name: str, d: Distribution) -> None:
    if isinstance(d, Choice):
        if not d.values:
            raise CampaignConfigError(f"{name}: choice needs at least one value")
        return
    if not (math.isfinite(d.lo) and math.isfinite(d.hi) and d.lo <= d.hi):
        raise CampaignConfigError(f"{name}: bounds [{d.lo}, {d.hi}] need lo <= hi, finite")
    if isinstance(d, LogUniform) and d.lo <= 0:
        raise CampaignConfigError(f"{name}: loguniform needs lo > 0, got {d.lo}")


def grid(kind: str, seeds: int | Sequence[int], params: Mapping[str, Param] | None = None,
         values: Mapping[str, Sequence[Param]] | None = None,
         time_limit_s: float = DEFAULT_TIME_LIMIT_S) -> list[Trial]:
    """Every combination of ``values`` (each with the fixed ``params``) times every seed.

    Args:
        kind: the trial kind.
        seeds: a count (seeds 0..n-1) or the seeds themselves.
        params: fixed parameters of every trial.
        values: parameter -> the values to try.
        time_limit_s: each trial's wall-clock limit [s].

    Raises:
        CampaignConfigError: bad parameters for the kind, empty value lists, bad seeds.
    """
    seed_list = _seeds(seeds)
    params = dict(params or {})
    values = dict(values or {})
    for name, vs in values.items():
        if isinstance(vs, str) or not isinstance(vs, Sequence) or not vs:
            raise CampaignConfigError(f"grid {name}: needs a non-empty list of values")
    combos = [dict(zip(values, combo, strict=True))
              for combo in itertools.product(*values.values())]
    return _expand(kind, seed_list, params, combos, time_limit_s)


def sample(kind: str, seeds: int | Sequence[int], count: int,
           draws: Mapping[str, Distribution], draw_seed: int = 0,
           params: Mapping[str, Param] | None = None,
           time_limit_s: float = DEFAULT_TIME_LIMIT_S) -> list[Trial]:
    """``count`` parameter sets drawn from ``draws`` (with ``random.Random(draw_seed)``,
    parameters in sorted name order), each with the fixed ``params``, times every seed.

    Raises:
        CampaignConfigError: bad distributions or parameters, count < 1.
    """
    if count < 1:
        raise CampaignConfigError(f"sample count {count} must be >= 1")
    for name, d in draws.items():
        _check_distribution(name, d)
    rng = random.Random(draw_seed)
    combos = [{name: draws[name].draw(rng) for name in sorted(draws)} for _ in range(count)]
    return _expand(kind, _seeds(seeds), dict(params or {}), combos, time_limit_s)


def _seeds(seeds: int | Sequence[int]) -> list[int]:
    if isinstance(seeds, bool):
        raise CampaignConfigError(f"seeds = {seeds!r}: a count or a list of integers")
    if isinstance(seeds, int):
        if seeds < 1:
            raise CampaignConfigError(f"seeds = {seeds}: the count must be >= 1")
        return list(range(seeds))
    out = list(seeds)
    if not out or any(isinstance(s, bool) or not isinstance(s, int) for s in out):
        raise CampaignConfigError(f"seeds = {seeds!r}: a count or a list of integers")
    if len(set(out)) != len(out):
        raise CampaignConfigError(f"seeds = {seeds!r} repeat a seed")
    return out


def _expand(kind: str, seeds: list[int], params: dict[str, Param],
            combos: list[dict[str, Param]], time_limit_s: float) -> list[Trial]:
    for combo in combos:
        both = set(combo) & set(params)
        if both:
            raise CampaignConfigError(f"parameter(s) {sorted(both)} given both fixed and "
                                      "varied: keep one")
    for combo in combos or [{}]:
        check_params(kind, {**params, **combo})
    return [Trial(kind, s, {**params, **combo}, time_limit_s)
            for combo in (combos or [{}]) for s in seeds]


@dataclass(frozen=True)
class Campaign:
    """A named list of trials.

    Attributes:
        name: names the output folder (``runs/campaigns/<name>``).
        trials: the trials, in the order they are handed to workers.
        description: what the campaign is for.
        workers: the default number of workers (None: the CPUs available).
        source: the YAML file it came from ("" if built in Python).
    """

    name: str
    trials: tuple[Trial, ...]
    description: str = ""
    workers: int | None = None
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not self.name or not all(c.isalnum() or c in "-_." for c in self.name):
            raise CampaignConfigError(
                f"campaign name {self.name!r}: letters, digits, '-', '_', '.' only")
        if not self.trials:
            raise CampaignConfigError(f"campaign {self.name!r} has no trials")
        object.__setattr__(self, "trials", tuple(self.trials))
        seen: dict[str, int] = {}
        for i, t in enumerate(self.trials):
            if t.id in seen:
                raise CampaignConfigError(
                    f"campaign {self.name!r}: trials {seen[t.id]} and {i} are the same "
                    f"({t.group}, seed {t.seed}): give each its own seed")
            seen[t.id] = i


# ------------------------------------------------------------------------------ YAML
_TOP = ("name", "description", "time_limit_s", "workers", "trials")
_BLOCK = ("kind", "seeds", "params", "grid", "sample", "time_limit_s")
_SAMPLE = ("count", "seed", "params")
_DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice")


class _Reader:
    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, line: int, reason: str) -> CampaignFileError:
        return CampaignFileError(self.path, line, reason)

    @staticmethod
    def key_line(node: CommentedMap, key: str) -> int:
        return int(node.lc.key(key)[0]) + 1

    @staticmethod
    def item_line(node: CommentedSeq, index: int) -> int:
        return int(node.lc.item(index)[0]) + 1

    def mapping(self, node: Any, line: int, what: str, keys: tuple[str, ...]) -> CommentedMap:
        if not isinstance(node, CommentedMap):
            raise self.fail(line, f"{what} must be a mapping of {', '.join(keys)}")
        for key in node:
            if key not in keys:
                raise self.fail(self.key_line(node, key),
                                f"{what}: unknown key {key!r}; known: {', '.join(keys)}")
        return node

    def scalar(self, node: CommentedMap, key: str, what: str) -> Param:
        value = node[key]
        if isinstance(value, bool | int | float | str):
            return value if not isinstance(value, str) else str(value)
        raise self.fail(self.key_line(node, key),
                        f"{what}.{key} = {value!r} must be a string, number or boolean")

    def number(self, node: CommentedMap, key: str, what: str, integer: bool = False,
               positive: bool = True) -> float:
        value = node[key]
        bad = isinstance(value, bool) or not isinstance(value, int | float) or (
            integer and not isinstance(value, int))
        if bad or (positive and value <= 0) or not math.isfinite(float(value)):
            raise self.fail(self.key_line(node, key),
                            f"{what}.{key} = {value!r} must be a "
                            f"{'positive ' if positive else ''}"
                            f"{'integer' if integer else 'number'}")
        return float(value)


def _block_trials(rd: _Reader, node: CommentedMap, where: int, i: int,
                  time_limit_s: float) -> list[Trial]:
    what = f"trials[{i}]"
    if "kind" not in node or not isinstance(node["kind"], str):
        raise rd.fail(where, f"{what} needs 'kind': a registered kind or a "
                      "'package.module:function' path")
    kind = str(node["kind"])
    line_of: dict[str, int] = {"kind": rd.key_line(node, "kind")}
    if "time_limit_s" in node:
        time_limit_s = rd.number(node, "time_limit_s", what)
    raw_seeds = node.get("seeds", 1)
    seeds_line = rd.key_line(node, "seeds") if "seeds" in node else where
    if isinstance(raw_seeds, CommentedMap):
        rd.mapping(raw_seeds, seeds_line, f"{what}.seeds", ("start", "count"))
        start = int(rd.number(raw_seeds, "start", f"{what}.seeds", True, False)) \
            if "start" in raw_seeds else 0
        count = int(rd.number(raw_seeds, "count", f"{what}.seeds", True)) \
            if "count" in raw_seeds else 1
        seeds: int | list[int] = list(range(start, start + count))
    elif isinstance(raw_seeds, CommentedSeq):
        seeds = list(raw_seeds)
    else:
        seeds = raw_seeds
    try:
        seed_list = _seeds(seeds)
    except CampaignConfigError as exc:
        raise rd.fail(seeds_line, f"{what}.seeds: {exc}") from None

    params: dict[str, Param] = {}
    if "params" in node:
        m = rd.mapping(node["params"], rd.key_line(node, "params"), f"{what}.params",
                       tuple(node["params"]) if isinstance(node["params"], CommentedMap)
                       else ())
        for key in m:
            params[str(key)] = rd.scalar(m, key, f"{what}.params")
            line_of[str(key)] = rd.key_line(m, key)
    values: dict[str, list[Param]] = {}
    if "grid" in node:
        g = node["grid"]
        if not isinstance(g, CommentedMap):
            raise rd.fail(rd.key_line(node, "grid"),
                          f"{what}.grid must map parameters to lists of values")
        for key in g:
            vs = g[key]
            if not isinstance(vs, CommentedSeq) or not vs or not all(
                    isinstance(v, bool | int | float | str) for v in vs):
                raise rd.fail(rd.key_line(g, key), f"{what}.grid.{key} must be a non-empty "
                              "list of strings, numbers or booleans")
            values[str(key)] = [str(v) if isinstance(v, str) else v for v in vs]
            line_of[str(key)] = rd.key_line(g, key)
    draws: dict[str, Distribution] = {}
    count, draw_seed = 1, 0
    if "sample" in node:
        s = rd.mapping(node["sample"], rd.key_line(node, "sample"), f"{what}.sample", _SAMPLE)
        count = int(rd.number(s, "count", f"{what}.sample", True)) if "count" in s else 1
        draw_seed = int(rd.number(s, "seed", f"{what}.sample", True, False)) \
            if "seed" in s else 0
        p = s.get("params")
        if not isinstance(p, CommentedMap) or not p:
            raise rd.fail(rd.key_line(s, "params") if "params" in s else
                          rd.key_line(node, "sample"),
                          f"{what}.sample needs 'params': parameter -> "
                          f"{{{' | '.join(_DISTRIBUTIONS)}: ...}}")
        for key in p:
            draws[str(key)] = _distribution(rd, p, str(key), f"{what}.sample.params")
            line_of[str(key)] = rd.key_line(p, key)
    try:
        combos = [dict(zip(values, c, strict=True))
                  for c in itertools.product(*values.values())]
        if draws:
            rng = random.Random(draw_seed)
            drawn = [{k: draws[k].draw(rng) for k in sorted(draws)} for _ in range(count)]
            combos = [{**c, **d} for c in combos for d in drawn]
        return _expand(kind, seed_list, params, combos, time_limit_s)
    except CampaignConfigError as exc:
        line = next((ln for name, ln in line_of.items() if f"{name!r}" in str(exc)
                     or f"parameter {name} " in str(exc)), line_of["kind"])
        raise rd.fail(line, f"{what}: {exc}") from None


def _distribution(rd: _Reader, node: CommentedMap, key: str, what: str) -> Distribution:
    spec = node[key]
    line = rd.key_line(node, key)
    if not isinstance(spec, CommentedMap) or len(spec) != 1 or next(iter(spec)) not in \
            _DISTRIBUTIONS:
        raise rd.fail(line, f"{what}.{key} must be one of {{uniform: [lo, hi]}}, "
                      "{loguniform: [lo, hi]}, {randint: [lo, hi]}, {choice: [a, b, ...]}")
    name = next(iter(spec))
    args = spec[name]
    if not isinstance(args, CommentedSeq) or not args:
        raise rd.fail(line, f"{what}.{key}.{name} needs a list")
    try:
        d: Distribution
        if name == "choice":
            d = Choice(tuple(str(a) if isinstance(a, str) else a for a in args))
        elif len(args) != 2 or any(isinstance(a, bool) or not isinstance(a, int | float)
                                   for a in args):
            raise CampaignConfigError(f"{name} needs [lo, hi] (two numbers), got {list(args)}")
        elif name == "randint":
            if not all(isinstance(a, int) for a in args):
                raise CampaignConfigError(f"randint needs integer bounds, got {list(args)}")
            d = RandInt(int(args[0]), int(args[1]))
        elif name == "uniform":
            d = Uniform(float(args[0]), float(args[1]))
        else:
            d = LogUniform(float(args[0]), float(args[1]))
        _check_distribution(key, d)
    except CampaignConfigError as exc:
        raise rd.fail(line, f"{what}.{key}: {exc}") from None
    return d


def parse_campaign(text: str, path: str = "<string>") -> Campaign:
    """The campaign of a YAML text (``path`` names it in errors).

    Raises:
        CampaignFileError: ``file:line: reason`` for the first problem found (YAML syntax,
            unknown keys, an unknown kind, a parameter the kind does not take or of the
            wrong type, bad seeds or distributions, repeated trials).
    """
    rd = _Reader(path)
    try:
        doc = YAML(typ="rt").load(text)
    except MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        raise rd.fail(mark.line + 1 if mark is not None else 0,
                      f"not valid YAML: {exc.problem or exc}") from None
    except YAMLError as exc:
        raise rd.fail(0, f"not valid YAML: {exc}") from None
    if doc is None:
        raise rd.fail(1, "the file is empty; a campaign needs 'name' and 'trials'")
    top = rd.mapping(doc, 1, "the campaign", _TOP)
    if not isinstance(top.get("name"), str):
        raise rd.fail(rd.key_line(top, "name") if "name" in top else 1,
                      "the campaign needs 'name': a string (it names the output folder)")
    time_limit_s = rd.number(top, "time_limit_s", "the campaign") if "time_limit_s" in top \
        else DEFAULT_TIME_LIMIT_S
    workers = int(rd.number(top, "workers", "the campaign", True)) if "workers" in top \
        else None
    blocks = top.get("trials")
    if not isinstance(blocks, CommentedSeq) or not blocks:
        raise rd.fail(rd.key_line(top, "trials") if "trials" in top else 1,
                      "the campaign needs 'trials': a non-empty list of blocks "
                      "(kind, seeds, params, grid, sample, time_limit_s)")
    trials: list[Trial] = []
    first_line: dict[str, int] = {}
    for i, node in enumerate(blocks):
        where = rd.item_line(blocks, i)
        block = rd.mapping(node, where, f"trials[{i}]", _BLOCK)
        for t in _block_trials(rd, block, where, i, time_limit_s):
            if t.id in first_line:
                raise rd.fail(where, f"trials[{i}] repeats a trial of line "
                              f"{first_line[t.id]} ({t.group}, seed {t.seed})")
            first_line[t.id] = where
            trials.append(t)
    description = top.get("description", "")
    try:
        return Campaign(str(top["name"]), tuple(trials), str(description or ""), workers,
                        path)
    except CampaignConfigError as exc:
        raise rd.fail(rd.key_line(top, "name"), str(exc)) from None


def load_campaign(path: str | Path) -> Campaign:
    """The campaign of a YAML file (see the module docstring).

    Raises:
        CampaignFileError: the file is missing or wrong (``file:line: reason``).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise CampaignFileError(str(p), 0, f"cannot read the campaign file: "
                                f"{exc.strerror or exc}") from None
    return parse_campaign(text, str(p))
