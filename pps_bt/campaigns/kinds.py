"""Trial kinds: the functions a campaign runs, by name or by ``package.module:function``.

A trial kind is a plain function ``fn(seed: int, **params) -> TrialOutcome`` (a bool or
a dict with the outcome's fields also do, see :func:`~pps_bt.campaigns.trial.outcome_from`)
that draws all its randomness from ``seed``. Workers import it by its module path, so it
must live in an importable module (not ``__main__``, not a closure).

Registered kinds (:data:`BUILTIN_KINDS`, adapters over the project's experiments, each
imported only when a trial of it runs):

* ``probe``: draws a few numbers from its seed, optionally sleeps, crashes or hangs; it
  checks a backend end to end and measures the runner's own overhead;
* ``planner``: one tabletop scene of thesis §5.3 planned and held to the independent check;
* ``grasp``: one pick and place of a prop on Table 2 by the skills, judged by ground truth;
* ``pursuit``: one safety run, a fresh partner whose head chases the arm;
* ``handover``: one dialogue in the sim (receive or give, thesis §4.3.3).

:func:`check_params` validates a trial's parameters against the function's signature
(unknown or missing names, and values against ``int``/``float``/``str``/``bool`` and
``Literal`` annotations) before anything runs, so a typo in a campaign file fails at once.
"""

from __future__ import annotations

import importlib
import inspect
import typing
from collections.abc import Callable, Mapping
from functools import cache
from typing import Any

from pps_bt.campaigns.errors import CampaignConfigError, UnknownKindError

__all__ = ["BUILTIN_KINDS", "TrialFunction", "check_params", "kind_path", "known_kinds",
           "load_kind", "register_kind"]

TrialFunction = Callable[..., Any]
"""``fn(seed: int, **params) -> TrialOutcome | bool | dict``."""

BUILTIN_KINDS: Mapping[str, str] = {
    "probe": "pps_bt.campaigns.probe:probe_trial",
    "planner": "pps_bt.campaigns.adapters:planner_trial",
    "grasp": "pps_bt.campaigns.adapters:grasp_trial",
    "pursuit": "pps_bt.campaigns.adapters:pursuit_trial",
    "handover": "pps_bt.experiments.bench_handover:campaign_trial",
}
"""Kind name -> ``module:function`` of its trial function."""

_REGISTRY: dict[str, str] = dict(BUILTIN_KINDS)


def known_kinds() -> tuple[str, ...]:
    """The registered kind names, sorted."""
    return tuple(sorted(_REGISTRY))


def register_kind(name: str, fn: TrialFunction | str) -> None:
    """Register ``fn`` (a function or its ``module:function`` path) as kind ``name``.

    Only the path is stored: workers (local processes, Ray nodes) import it themselves,
    and a process pool's workers see only the built-in registry, so a campaign names a
    user kind by its path or registers it in a module its workers import.

    Raises:
        CampaignConfigError: a bad name, or a function workers cannot import.
    """
    if not name.isidentifier():
        raise CampaignConfigError(f"kind name {name!r} must be an identifier")
    if isinstance(fn, str):
        path = fn
    else:
        module, qualname = getattr(fn, "__module__", ""), getattr(fn, "__qualname__", "")
        if module == "__main__" or "<locals>" in qualname or not module:
            raise CampaignConfigError(
                f"{qualname or fn!r} cannot be imported by a worker (defined in __main__ or "
                "inside a function): move it to a module and register that")
        path = f"{module}:{qualname}"
    _REGISTRY[name] = path


def kind_path(kind: str) -> str:
    """The ``module:function`` path of ``kind`` (a registered name or a path itself).

    Raises:
        UnknownKindError: neither a registered name nor a path.
    """
    if ":" in kind:
        module, _, func = kind.partition(":")
        if module and func and all(p.isidentifier() for p in (*module.split("."),
                                                               *func.split("."))):
            return kind
        raise UnknownKindError(f"trial kind {kind!r} is not a 'package.module:function' path")
    if kind in _REGISTRY:
        return _REGISTRY[kind]
    raise UnknownKindError(f"unknown trial kind {kind!r}: use one of {list(known_kinds())} "
                           "or a 'package.module:function' path")


@cache
def _import(path: str) -> TrialFunction:
    module_name, _, qualname = path.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise UnknownKindError(f"trial kind {path!r}: module {module_name!r} cannot be "
                               f"imported ({exc})") from exc
    for part in qualname.split("."):
        if not hasattr(obj, part):
            raise UnknownKindError(f"trial kind {path!r}: {module_name} has no {qualname!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise UnknownKindError(f"trial kind {path!r} is not a function")
    return typing.cast(TrialFunction, obj)


def load_kind(kind: str) -> TrialFunction:
    """The trial function of ``kind`` (imported once per process).

    Raises:
        UnknownKindError: unknown, not importable, or not callable.
    """
    return _import(kind_path(kind))


def _type_error(name: str, value: Any, hint: Any) -> str | None:
    """Why ``value`` does not fit ``hint`` (None when it does or the hint says nothing)."""
    if typing.get_origin(hint) is typing.Literal:
        choices = typing.get_args(hint)
        return None if value in choices else f"{name} = {value!r}: use one of {list(choices)}"
    if hint is bool:
        return None if isinstance(value, bool) else f"{name} = {value!r} must be true/false"
    if hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
        return None if ok else f"{name} = {value!r} must be an integer"
    if hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return None if ok else f"{name} = {value!r} must be a number"
    if hint is str:
        return None if isinstance(value, str) else f"{name} = {value!r} must be a string"
    return None


def check_params(kind: str, params: Mapping[str, Any]) -> None:
    """Check ``params`` against the signature of ``kind``'s trial function.

    Raises:
        UnknownKindError: the kind does not exist.
        CampaignConfigError: an unknown or missing parameter, or a value of the wrong type
            (the message lists what the function accepts).
    """
    fn = load_kind(kind)
    sig = inspect.signature(fn)
    names = list(sig.parameters)
    if not names or names[0] != "seed":
        raise CampaignConfigError(f"trial kind {kind!r}: its function's first parameter "
                                  f"must be 'seed', it is {names[:1]}")
    accepted = {n: p for n, p in list(sig.parameters.items())[1:]
                if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    shown = ", ".join(f"{n}={p.default!r}" if p.default is not p.empty else n
                      for n, p in accepted.items()) or "none"
    for name in params:
        if name not in accepted and not takes_any:
            raise CampaignConfigError(
                f"trial kind {kind!r} has no parameter {name!r}; it takes: {shown}")
    missing = [n for n, p in accepted.items() if p.default is p.empty and n not in params]
    if missing:
        raise CampaignConfigError(
            f"trial kind {kind!r} needs parameter(s) {missing}; it takes: {shown}")
    try:
        hints = typing.get_type_hints(fn)
    except Exception:  # noqa: BLE001 - unresolvable annotations: names checked, types not
        hints = {}
    for name, value in params.items():
        why = _type_error(name, value, hints.get(name))
        if why is not None:
            raise CampaignConfigError(f"trial kind {kind!r}: parameter {why}")
