"""A campaign's tables: success per group and sub-task, and figures, with intervals.

The rows are the campaign's **groups**: trials of one kind with the same parameters,
seeds aside (:attr:`~pps_bt.campaigns.trial.Trial.group`: ``handover task=give
object=box``), so a grid over objects gives the per-object tables of thesis §4.3.3 and
a planner campaign the §5.3 tables (success, plan time, EE and elbow cost). Per group:

* task success over every trial (a crashed or timed-out trial counts as a failure), with
  its Wilson 95 % interval;
* each sub-task's success over the trials that reached it (the form of Tables 4.1/4.2,
  judged in sequence), crashed and timed-out trials left out;
* each metric over the ``ok`` trials where it has a value: mean with its Student-t 95 %
  interval, median, p95, min, max;
* the failure reasons counted, crashes and timeouts included.

**Sweeps**: where a numeric parameter takes several values and the group's other
parameters stay fixed, the groups form a sweep (thesis Fig. 5.10), listed in order of it.

This module makes the numbers and writes them as Markdown or HTML; the plots are drawn
outside the library (:mod:`pps_bt.experiments.campaign_report`).
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from pps_bt.campaigns.stats import mean_ci, wilson_pct
from pps_bt.campaigns.trial import Param, TrialResult

__all__ = ["CampaignTables", "GroupTable", "MetricSummary", "Rate", "Sweep", "tables",
           "to_html", "to_markdown"]


@dataclass(frozen=True)
class Rate:
    """``k`` successes in ``n`` trials, with the Wilson 95 % interval."""

    k: int
    n: int

    @property
    def pct(self) -> float:
        """Successes over trials [%] (NaN if none)."""
        return 100.0 * self.k / self.n if self.n else math.nan

    @property
    def interval_pct(self) -> tuple[float, float]:
        """Wilson 95 % interval [%]."""
        return wilson_pct(self.k, self.n)

    def __str__(self) -> str:
        if not self.n:
            return "-"
        lo, hi = self.interval_pct
        return f"{self.pct:.1f} % [{lo:.1f}, {hi:.1f}] ({self.k}/{self.n})"


@dataclass(frozen=True)
class MetricSummary:
    """One figure over a group's trials (the unit is the metric name's suffix).

    Attributes:
        n: trials with a value; mean, lo, hi: the mean and its t 95 % interval;
        median, p95, min, max: as named.
        values: the values themselves, in campaign order (for plots and tests).
    """

    n: int
    mean: float
    lo: float
    hi: float
    median: float
    p95: float
    min: float
    max: float
    values: tuple[float, ...] = field(repr=False, default=())

    @classmethod
    def of(cls, values: Sequence[float]) -> MetricSummary:
        """The summary of ``values`` (finite ones only)."""
        v = [float(x) for x in values if math.isfinite(x)]
        mean, lo, hi = mean_ci(v)
        if not v:
            return cls(0, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan,
                       math.nan)
        s = sorted(v)
        return cls(len(v), mean, lo, hi, _quantile(s, 0.5), _quantile(s, 0.95), s[0], s[-1],
                   tuple(v))


def _quantile(s: Sequence[float], q: float) -> float:
    """Linear-interpolation quantile of sorted ``s`` (numpy's default)."""
    pos = q * (len(s) - 1)
    i = int(math.floor(pos))
    j = min(i + 1, len(s) - 1)
    return s[i] + (s[j] - s[i]) * (pos - i)


@dataclass(frozen=True)
class GroupTable:
    """One group's figures (see the module docstring).

    Attributes:
        group: its label; kind, params: what it ran.
        trials: its trials; ok, crashed, timeout: by status.
        success: task success over all its trials.
        subtasks: sub-task -> success over the ``ok`` trials that reached it, in order.
        metrics: metric -> summary over the ``ok`` trials.
        failures: reason -> count, most frequent first.
        wall: the trials' wall-clock time [s].
    """

    group: str
    kind: str
    params: Mapping[str, Param]
    trials: int
    ok: int
    crashed: int
    timeout: int
    success: Rate
    subtasks: Mapping[str, Rate]
    metrics: Mapping[str, MetricSummary]
    failures: Mapping[str, int]
    wall: MetricSummary


@dataclass(frozen=True)
class Sweep:
    """Groups that differ only in the numeric parameter ``param``, in its order.

    Attributes:
        kind: their kind; param: the swept parameter; fixed: the other parameters' label.
        points: (value, group) pairs, ascending.
    """

    kind: str
    param: str
    fixed: str
    points: tuple[tuple[float, GroupTable], ...]


@dataclass(frozen=True)
class CampaignTables:
    """Everything a report shows.

    Attributes:
        name: the campaign; planned: its trials (None: unknown); results: those finished.
        groups: per group, in campaign order; sweeps: see :class:`Sweep`.
        wall_s: the sum of the trials' wall-clock times [s]; rss_max_mb: the largest
            worker memory seen [MiB]; workers: the distinct workers that ran trials.
    """

    name: str
    planned: int | None
    results: int
    groups: tuple[GroupTable, ...]
    sweeps: tuple[Sweep, ...]
    wall_s: float
    rss_max_mb: float
    workers: int


def _group_table(rs: Sequence[TrialResult]) -> GroupTable:
    first = rs[0].trial
    ok = [r for r in rs if r.status == "ok"]
    names = list(dict.fromkeys(n for r in ok for n in r.subtasks))
    subtasks: dict[str, Rate] = {}
    for name in names:
        verdicts = [r.subtasks.get(name) for r in ok]
        k = sum(v == "success" for v in verdicts)
        subtasks[name] = Rate(k, k + sum(v == "failed" for v in verdicts))
    metric_names = list(dict.fromkeys(m for r in ok for m in r.metrics))
    failures: dict[str, int] = {}
    for r in rs:
        if not r.success:
            why = r.reason or "failed (no reason given)"
            failures[why] = failures.get(why, 0) + 1
    return GroupTable(
        group=first.group, kind=first.kind, params=first.params, trials=len(rs),
        ok=len(ok), crashed=sum(r.status == "crashed" for r in rs),
        timeout=sum(r.status == "timeout" for r in rs),
        success=Rate(sum(r.success for r in rs), len(rs)), subtasks=subtasks,
        metrics={m: MetricSummary.of([r.metrics.get(m, math.nan) for r in ok])
                 for m in metric_names},
        failures=dict(sorted(failures.items(), key=lambda kv: -kv[1])),
        wall=MetricSummary.of([r.wall_s for r in rs]))


def _sweeps(groups: Sequence[GroupTable]) -> list[Sweep]:
    out: list[Sweep] = []
    for kind in dict.fromkeys(g.kind for g in groups):
        of_kind = [g for g in groups if g.kind == kind]
        params = dict.fromkeys(p for g in of_kind for p in g.params)
        for p in params:
            buckets: dict[str, list[tuple[float, GroupTable]]] = {}
            for g in of_kind:
                v = g.params.get(p)
                if isinstance(v, bool) or not isinstance(v, int | float):
                    continue
                fixed = " ".join(f"{k}={x}" for k, x in g.params.items() if k != p)
                buckets.setdefault(fixed, []).append((float(v), g))
            for fixed, pts in buckets.items():
                if len({x for x, _ in pts}) >= 2:
                    out.append(Sweep(kind, p, fixed, tuple(sorted(pts, key=lambda t: t[0]))))
    return out


def tables(results: Sequence[TrialResult], name: str = "",
           planned: int | None = None) -> CampaignTables:
    """The report's tables over ``results`` (see the module docstring)."""
    by_group: dict[str, list[TrialResult]] = {}
    for r in sorted(results, key=lambda r: r.index):
        by_group.setdefault(r.trial.group, []).append(r)
    groups = tuple(_group_table(rs) for rs in by_group.values())
    rss = [r.rss_mb for r in results if math.isfinite(r.rss_mb)]
    return CampaignTables(
        name=name, planned=planned, results=len(results), groups=groups,
        sweeps=tuple(_sweeps(groups)),
        wall_s=math.fsum(r.wall_s for r in results if math.isfinite(r.wall_s)),
        rss_max_mb=max(rss) if rss else math.nan,
        workers=len({r.worker for r in results if r.worker}))


# ------------------------------------------------------------------------------ text
def _num(x: float) -> str:
    if not math.isfinite(x):
        return "-"
    a = abs(x)
    return f"{x:.3g}" if a and (a < 0.01 or a >= 1e4) else f"{x:.3f}".rstrip("0").rstrip(".")


def _ci(s: MetricSummary) -> str:
    if not s.n:
        return "-"
    if not math.isfinite(s.lo):
        return _num(s.mean)
    return f"{_num(s.mean)} [{_num(s.lo)}, {_num(s.hi)}]"


def _sections(t: CampaignTables) -> list[tuple[str, list[str], list[list[str]]]]:
    """(title, header, rows) of every table, shared by the Markdown and HTML forms."""
    out: list[tuple[str, list[str], list[list[str]]]] = []
    out.append(("Task success per group (Wilson 95 % interval)",
                ["group", "trials", "success", "crashed", "timeout", "wall p50 [s]"],
                [[g.group, str(g.trials), str(g.success), str(g.crashed), str(g.timeout),
                  _num(g.wall.median)] for g in t.groups]))
    for kind in dict.fromkeys(g.kind for g in t.groups):
        # one table per set of sub-tasks (a handover campaign: receive and give)
        for names in dict.fromkeys(tuple(g.subtasks) for g in t.groups
                                   if g.kind == kind and g.subtasks):
            gs = [g for g in t.groups if g.kind == kind and tuple(g.subtasks) == names]
            out.append((f"{kind}: success per sub-task, over the trials that reached it",
                        ["group", *names],
                        [[g.group, *(str(g.subtasks[n]) for n in names)] for g in gs]))
        gm = [g for g in t.groups if g.kind == kind and g.metrics]
        metrics = list(dict.fromkeys(m for g in gm for m in g.metrics))
        if metrics:
            rows = [[g.group, m, str(g.metrics[m].n), _ci(g.metrics[m]),
                     _num(g.metrics[m].median), _num(g.metrics[m].p95),
                     _num(g.metrics[m].min), _num(g.metrics[m].max)]
                    for g in gm for m in metrics if m in g.metrics]
            out.append((f"{kind}: figures (mean with t 95 % interval; unit in the name)",
                        ["group", "metric", "n", "mean [95 % CI]", "median", "p95", "min",
                         "max"], rows))
    for sw in t.sweeps:
        metrics = list(dict.fromkeys(m for _, g in sw.points for m in g.metrics))
        out.append((f"{sw.kind}: sweep of {sw.param}" + (f" ({sw.fixed})" if sw.fixed else ""),
                    [sw.param, "success", *metrics],
                    [[_num(x), str(g.success), *(_ci(g.metrics[m]) if m in g.metrics else "-"
                                                 for m in metrics)] for x, g in sw.points]))
    fails = [[g.group, why, str(n)] for g in t.groups for why, n in g.failures.items()]
    if fails:
        out.append(("Failures", ["group", "reason", "trials"], fails))
    return out


def _overview(t: CampaignTables) -> str:
    done = f"{t.results} of {t.planned}" if t.planned is not None else str(t.results)
    return (f"{done} trials finished in {len(t.groups)} group(s); trial time "
            f"{_num(t.wall_s)} s in all over {t.workers} worker(s); largest worker "
            f"memory {_num(t.rss_max_mb)} MiB.")


def _md_cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def to_markdown(t: CampaignTables, plots: Sequence[tuple[str, str]] = ()) -> str:
    """The report as Markdown; ``plots``: (caption, path relative to the report)."""
    lines = [f"# Campaign {t.name}" if t.name else "# Campaign", "", _overview(t), ""]
    for title, header, rows in _sections(t):
        lines += [f"## {title}", "", "| " + " | ".join(header) + " |",
                  "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows]
        lines.append("")
    if plots:
        lines += ["## Plots", ""]
        lines += [f"![{caption}]({path})" for caption, path in plots]
        lines.append("")
    return "\n".join(lines)


def to_html(t: CampaignTables, plots: Sequence[tuple[str, str]] = ()) -> str:
    """The report as a standalone HTML page; ``plots`` as for :func:`to_markdown`."""
    e = html.escape
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
             f"<title>Campaign {e(t.name)}</title><style>body{{font-family:sans-serif;"
             "max-width:75em;margin:auto}table{border-collapse:collapse;margin:1em 0}"
             "td,th{border:1px solid #bbb;padding:.2em .5em;text-align:left}"
             "th{background:#eee}img{max-width:48%;margin:.5%}</style></head><body>",
             f"<h1>Campaign {e(t.name)}</h1><p>{e(_overview(t))}</p>"]
    for title, header, rows in _sections(t):
        parts.append(f"<h2>{e(title)}</h2><table><tr>"
                     + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr>")
        parts += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in rows]
        parts.append("</table>")
    if plots:
        parts.append("<h2>Plots</h2>")
        parts += [f"<img src='{e(path)}' alt='{e(caption)}' title='{e(caption)}'>"
                  for caption, path in plots]
    parts.append("</body></html>")
    return "\n".join(parts)
