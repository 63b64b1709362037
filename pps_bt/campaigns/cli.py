"""``pps-bt campaign run FILE.yaml``, ``pps-bt campaign report DIR``,
``pps-bt campaign compare DIR_A DIR_B``.

``run`` runs (or resumes) a campaign into ``--out`` (default ``runs/campaigns/<name>``)
on ``--workers`` local processes or on Ray (``--ray auto``: a local cluster; or a
cluster's address), with a progress bar, and writes the results and the report;
``report`` rewrites the report of a folder; ``compare`` prints what changed between two
folders with its significance (and writes it with ``--out``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]


def _run(args: argparse.Namespace) -> int:
    from pps_bt.campaigns.campaign import load_campaign
    from pps_bt.campaigns.runner import run_campaign
    from pps_bt.experiments.campaign_report import write_report

    campaign = load_campaign(args.file)
    out = Path(args.out) if args.out else Path("runs") / "campaigns" / campaign.name
    print(f"campaign {campaign.name}: {len(campaign.trials)} trials into {out}",
          file=sys.stderr)
    try:
        results = run_campaign(campaign, out, workers=args.workers, ray=args.ray,
                               progress=not args.no_progress)
    except KeyboardInterrupt:
        from pps_bt.campaigns.journal import JOURNAL, read_journal

        done = len(read_journal(out / JOURNAL))
        print(f"interrupted: {done} trial result(s) in {out / JOURNAL}; run the same "
              "command again to resume", file=sys.stderr)
        return 130
    report = write_report(out, results)
    bad = [r for r in results if r.status != "ok"]
    print(f"{sum(r.success for r in results)} of {len(results)} trials succeeded, "
          f"{len(bad)} crashed or timed out; report: {report}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from pps_bt.experiments.campaign_report import write_report

    print(write_report(args.dir, plots=not args.no_plots))
    return 0


def _compare(args: argparse.Namespace) -> int:
    from pps_bt.campaigns.compare import compare, to_markdown
    from pps_bt.campaigns.journal import read_results

    text = to_markdown(compare(read_results(args.dir_a), read_results(args.dir_b)),
                       label_a=str(args.dir_a), label_b=str(args.dir_b), alpha=args.alpha)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    print(text)
    return 0


def register(subparsers: Any) -> None:
    """Add the ``campaign`` subcommand and its actions to the ``pps-bt`` parser."""
    campaign = subparsers.add_parser(
        "campaign", help="many seeded trials on local workers or Ray, with reports")
    actions = campaign.add_subparsers(dest="campaign_command", metavar="ACTION",
                                      required=True)
    run = actions.add_parser("run", help="run or resume a campaign file")
    run.add_argument("file", help="campaign YAML file (see docs/campaigns.md)")
    run.add_argument("--workers", type=int, default=None,
                     help="worker processes (or Ray actors); default: the file's, else "
                          "the CPUs; 0: in this process, one after another (debuggers, "
                          "profilers; time limits only warned about)")
    run.add_argument("--ray", metavar="ADDR", default=None,
                     help="run on Ray: 'auto' starts a local cluster, else a cluster "
                          "address (ray://head:10001)")
    run.add_argument("--out", default=None, help="output folder (default "
                     "runs/campaigns/<name>); an existing one is resumed")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)
    report = actions.add_parser("report", help="write report.md/.html of a campaign folder")
    report.add_argument("dir", help="the campaign's output folder")
    report.add_argument("--no-plots", action="store_true", help="tables only")
    report.set_defaults(func=_report)
    comp = actions.add_parser("compare", help="what changed from DIR_A to DIR_B")
    comp.add_argument("dir_a")
    comp.add_argument("dir_b")
    comp.add_argument("--alpha", type=float, default=0.05, help="significance level")
    comp.add_argument("--out", default=None, help="also write the Markdown here")
    comp.set_defaults(func=_compare)
