"""A campaign folder's report with plots: ``report.md``, ``report.html``, ``plots/*.png``.

The tables come from :mod:`pps_bt.campaigns.report`; this module adds the pictures
(matplotlib stays out of the library packages):

* per kind and metric, a histogram of the metric per group (the form of thesis Fig. 5.9,
  the plan-time histogram), at most :data:`MAX_HISTOGRAMS` metrics per kind;
* per sweep, the success rate and each metric's mean with its 95 % interval against the
  swept parameter (the form of Fig. 5.10, cost against the planner's budget).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from pps_bt.campaigns.journal import read_results
from pps_bt.campaigns.report import CampaignTables, tables, to_html, to_markdown
from pps_bt.campaigns.runner import CAMPAIGN_FILE
from pps_bt.campaigns.trial import Trial, TrialResult

__all__ = ["MAX_HISTOGRAMS", "plot", "write_report"]

MAX_HISTOGRAMS = 8
"""Histograms drawn per kind (the first metrics in the order the trials report them)."""
_MAX_SWEEP_METRICS = 4
_MAX_GROUPS = 8


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")[:80] or "plot"


def plot(t: CampaignTables, out_dir: Path) -> list[tuple[str, str]]:
    """Draw the plots of ``t`` into ``out_dir``; return (caption, file name) pairs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    made: list[tuple[str, str]] = []
    for kind in dict.fromkeys(g.kind for g in t.groups):
        groups = [g for g in t.groups if g.kind == kind][:_MAX_GROUPS]
        metrics = list(dict.fromkeys(m for g in groups for m in g.metrics))
        for m in [m for m in metrics if any(g.metrics[m].n > 1 for g in groups
                                            if m in g.metrics)][:MAX_HISTOGRAMS]:
            fig, ax = plt.subplots(figsize=(6, 3.6))
            data = [(g.group, g.metrics[m].values) for g in groups
                    if m in g.metrics and g.metrics[m].n]
            lo = min(min(v) for _, v in data)
            hi = max(max(v) for _, v in data)
            bins = 20 if hi > lo else 1
            for label, values in data:
                ax.hist(values, bins=bins, range=(lo, hi if hi > lo else lo + 1), alpha=0.55,
                        label=f"{label} (n {len(values)})")
            ax.set_xlabel(m)
            ax.set_ylabel("trials")
            ax.set_title(f"{kind}: {m}")
            ax.legend(fontsize=7)
            fig.tight_layout()
            name = f"hist_{_slug(kind)}_{_slug(m)}.png"
            fig.savefig(out_dir / name, dpi=90)
            plt.close(fig)
            made.append((f"{kind}: histogram of {m}", name))
    for sw in t.sweeps:
        metrics = list(dict.fromkeys(m for _, g in sw.points for m in g.metrics))
        metrics = metrics[:_MAX_SWEEP_METRICS]
        fig, axes = plt.subplots(1, 1 + len(metrics), figsize=(3.4 * (1 + len(metrics)), 3.2),
                                 squeeze=False)
        xs = [x for x, _ in sw.points]
        rate = [g.success for _, g in sw.points]
        pct = [r.pct for r in rate]
        iv = [r.interval_pct for r in rate]
        ax = axes[0][0]
        ax.errorbar(xs, pct, yerr=[[p - lo for p, (lo, _) in zip(pct, iv, strict=True)],
                                   [hi - p for p, (_, hi) in zip(pct, iv, strict=True)]],
                    marker="o", capsize=3)
        ax.set_xlabel(sw.param)
        ax.set_ylabel("task success [%]")
        ax.set_ylim(-2, 102)
        for ax, m in zip(axes[0][1:], metrics, strict=True):
            pts = [(x, g.metrics[m]) for x, g in sw.points if m in g.metrics and g.metrics[m].n]
            ys = [s.mean for _, s in pts]
            err = [[0.0 if not math.isfinite(s.lo) else s.mean - s.lo for _, s in pts],
                   [0.0 if not math.isfinite(s.hi) else s.hi - s.mean for _, s in pts]]
            ax.errorbar([x for x, _ in pts], ys, yerr=err, marker="o", capsize=3)
            ax.set_xlabel(sw.param)
            ax.set_ylabel(f"{m} (mean, 95 % CI)")
        fig.suptitle(f"{sw.kind}: sweep of {sw.param}" + (f" ({sw.fixed})" if sw.fixed else ""),
                     fontsize=9)
        fig.tight_layout()
        name = f"sweep_{_slug(sw.kind)}_{_slug(sw.param)}_{_slug(sw.fixed)}.png"
        fig.savefig(out_dir / name, dpi=90)
        plt.close(fig)
        made.append((f"{sw.kind}: sweep of {sw.param}", name))
    return made


def write_report(directory: str | Path, results: list[TrialResult] | None = None,
                 plots: bool = True) -> Path:
    """Write the report of the campaign folder ``directory`` (its results unless
    ``results`` are given, those of the trials in its ``campaign.json``); return the path
    of ``report.md``."""
    d = Path(directory)
    results = read_results(d) if results is None else results
    meta: dict[str, Any] = {}
    if (d / CAMPAIGN_FILE).exists():
        meta = json.loads((d / CAMPAIGN_FILE).read_text(encoding="utf-8"))
    if "trials" in meta:  # only the campaign's trials: a journal may hold an older version's
        ids = {Trial.from_json(raw).id for raw in meta["trials"]}
        results = [r for r in results if r.trial.id in ids]
    t = tables(results, name=str(meta.get("name", d.name)),
               planned=len(meta["trials"]) if "trials" in meta else None)
    made = [(c, f"plots/{n}") for c, n in plot(t, d / "plots")] if plots else []
    (d / "report.md").write_text(to_markdown(t, made), encoding="utf-8")
    (d / "report.html").write_text(to_html(t, made), encoding="utf-8")
    return d / "report.md"
