"""Campaigns: many seeded trials on a local process pool or a Ray cluster, with reports.

A :class:`Trial` is (kind, parameters, seed); its kind is a function ``(seed, **params)
-> TrialOutcome`` (:mod:`pps_bt.campaigns.kinds`: ``planner``, ``grasp``, ``pursuit``,
``handover``, ``probe``, or any ``package.module:function``). :func:`run_trials` runs a
list of them on worker processes or Ray actors, records crashes and hangs (per-trial time
limit) and, with a journal, resumes where a stopped run left. A :class:`Campaign` (a grid
or a seeded sample of trials, from YAML with :func:`load_campaign` or built with
:func:`grid` / :func:`sample`) runs into a folder with :func:`run_campaign`: a JSONL
journal, a Parquet table, and a report (:mod:`pps_bt.campaigns.report`).

This package imports neither the simulator nor the experiments: a kind's module is
imported by the worker that runs it.
"""

from pps_bt.campaigns.campaign import (
    Campaign,
    Choice,
    Distribution,
    LogUniform,
    RandInt,
    Uniform,
    grid,
    load_campaign,
    parse_campaign,
    sample,
)
from pps_bt.campaigns.errors import (
    BackendError,
    CampaignConfigError,
    CampaignError,
    CampaignFileError,
    UnknownKindError,
)
from pps_bt.campaigns.journal import read_results, write_parquet
from pps_bt.campaigns.kinds import BUILTIN_KINDS, check_params, known_kinds, register_kind
from pps_bt.campaigns.runner import run_campaign, run_trials
from pps_bt.campaigns.trial import STATUSES, Trial, TrialOutcome, TrialResult

__all__ = [
    "BUILTIN_KINDS", "STATUSES", "BackendError", "Campaign", "CampaignConfigError",
    "CampaignError", "CampaignFileError", "Choice", "Distribution", "LogUniform", "RandInt",
    "Trial", "TrialOutcome", "TrialResult", "Uniform", "UnknownKindError", "check_params",
    "grid", "known_kinds", "load_campaign", "parse_campaign", "read_results",
    "register_kind", "run_campaign", "run_trials", "sample", "write_parquet",
]
