"""What changed between two campaigns (two versions of the code, two settings).

Groups (kind and parameters, seeds aside) are matched by label. For each group in both,
task success and each sub-task's success are compared with Fisher's exact test, and each
metric's distribution with the Mann-Whitney U test; a change is flagged significant at
``alpha`` (5 % by default). Run the two campaigns on the same seeds: the tests then
compare the code, not the draws (they do not pair the seeds, so they stay conservative).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pps_bt.campaigns.report import Rate, tables
from pps_bt.campaigns.stats import fisher_p, mann_whitney_p
from pps_bt.campaigns.trial import TrialResult

__all__ = ["Comparison", "MetricChange", "RateChange", "compare", "to_markdown"]


@dataclass(frozen=True)
class RateChange:
    """A rate in both campaigns: ``name`` is ``task`` or a sub-task; ``p`` Fisher's."""

    group: str
    name: str
    a: Rate
    b: Rate
    p: float


@dataclass(frozen=True)
class MetricChange:
    """A metric in both: trials with a value, medians, and the Mann-Whitney ``p``."""

    group: str
    metric: str
    n_a: int
    n_b: int
    median_a: float
    median_b: float
    p: float


@dataclass(frozen=True)
class Comparison:
    """Campaign B against campaign A.

    Attributes:
        rates, metrics: per group in both; only_a, only_b: groups in one only.
    """

    rates: tuple[RateChange, ...]
    metrics: tuple[MetricChange, ...]
    only_a: tuple[str, ...]
    only_b: tuple[str, ...]


def compare(a: Sequence[TrialResult], b: Sequence[TrialResult]) -> Comparison:
    """Compare the results of campaign ``b`` with those of ``a``."""
    ta = {g.group: g for g in tables(a).groups}
    tb = {g.group: g for g in tables(b).groups}
    rates: list[RateChange] = []
    metrics: list[MetricChange] = []
    for name in (n for n in ta if n in tb):
        ga, gb = ta[name], tb[name]
        rates.append(RateChange(name, "task", ga.success, gb.success,
                                fisher_p(ga.success.k, ga.success.n, gb.success.k,
                                         gb.success.n)))
        for sub in (s for s in ga.subtasks if s in gb.subtasks):
            ra, rb = ga.subtasks[sub], gb.subtasks[sub]
            rates.append(RateChange(name, sub, ra, rb, fisher_p(ra.k, ra.n, rb.k, rb.n)))
        for m in (m for m in ga.metrics if m in gb.metrics):
            sa, sb = ga.metrics[m], gb.metrics[m]
            metrics.append(MetricChange(name, m, sa.n, sb.n, sa.median, sb.median,
                                        mann_whitney_p(list(sa.values), list(sb.values))))
    return Comparison(tuple(rates), tuple(metrics), tuple(n for n in ta if n not in tb),
                      tuple(n for n in tb if n not in ta))


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.1f} %"


def _num(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.4g}"


def to_markdown(c: Comparison, label_a: str = "A", label_b: str = "B",
                alpha: float = 0.05) -> str:
    """The comparison as Markdown; significant changes (p < ``alpha``) marked **yes**."""
    sig = sum(r.p < alpha for r in c.rates) + sum(m.p < alpha for m in c.metrics)
    lines = [f"# {label_b} against {label_a}", "",
             f"{sig} significant change(s) at p < {alpha:g} (Fisher's exact test for rates, "
             "Mann-Whitney U for figures).", "",
             "## Rates", "", f"| group | rate | {label_a} | {label_b} | change | p | "
             "significant |", "|---|---|---|---|---|---|---|"]
    for r in c.rates:
        lines.append(f"| {r.group} | {r.name} | {_pct(r.a.pct)} ({r.a.k}/{r.a.n}) | "
                     f"{_pct(r.b.pct)} ({r.b.k}/{r.b.n}) | {r.b.pct - r.a.pct:+.1f} pt | "
                     f"{r.p:.3g} | {'**yes**' if r.p < alpha else 'no'} |")
    lines += ["", "## Figures (medians)", "",
              f"| group | metric | {label_a} | {label_b} | ratio | p | significant |",
              "|---|---|---|---|---|---|---|"]
    for m in c.metrics:
        ratio = m.median_b / m.median_a if m.median_a else math.nan
        lines.append(f"| {m.group} | {m.metric} | {_num(m.median_a)} (n {m.n_a}) | "
                     f"{_num(m.median_b)} (n {m.n_b}) | {_num(ratio)}x | {m.p:.3g} | "
                     f"{'**yes**' if m.p < alpha else 'no'} |")
    for label, groups in ((label_a, c.only_a), (label_b, c.only_b)):
        if groups:
            lines += ["", f"Only in {label}: " + "; ".join(groups)]
    lines.append("")
    return "\n".join(lines)
