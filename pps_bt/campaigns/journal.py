"""A campaign's results on disk: a crash-safe JSONL journal and its Parquet table.

The journal (``results.jsonl``) gets one line per finished trial, flushed and fsynced
before the next trial is recorded, so a campaign killed at any moment loses at most the
trials that were running; a torn last line (the write the kill cut) is skipped on
reading. A restarted campaign reads it to skip what already finished (and cuts the torn line
before it appends).

The Parquet table (``results.parquet``) is the journal consolidated for analysis (pandas,
polars, DuckDB): one row per trial with typed columns ``kind``, ``seed``, ``status``,
``success``, ``wall_s``, ..., one column per parameter (``param.<name>``), per metric
(``metric.<name>``, float64) and per sub-task (``subtask.<name>``: its verdict), and the
full record in JSON columns (``params_json``, ``subtasks_json``, ``data_json``), from
which :func:`read_parquet` rebuilds the results exactly.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import IO, Any

from pps_bt.campaigns.errors import CampaignError
from pps_bt.campaigns.trial import TrialResult

__all__ = ["JOURNAL", "PARQUET", "Journal", "read_journal", "read_parquet", "read_results",
           "write_parquet"]

JOURNAL = "results.jsonl"
PARQUET = "results.parquet"


def read_journal(path: str | Path) -> list[TrialResult]:
    """The results recorded in a journal, in the order they finished (a torn last line,
    left by a kill during its write, is skipped; later duplicates of a trial win)."""
    path = Path(path)
    if not path.exists():
        return []
    out: dict[str, TrialResult] = {}
    lines = path.read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            result = TrialResult.from_json(json.loads(line))
        except (ValueError, KeyError, TypeError) as exc:
            if number == len(lines):
                break  # the line a kill cut short
            raise CampaignError(f"{path}:{number}: not a trial result ({exc}); the journal "
                                "is damaged: move the line out to resume") from exc
        out.pop(result.trial.id, None)
        out[result.trial.id] = result
    return list(out.values())


class Journal:
    """Appends results to a JSONL file, each on disk before :meth:`append` returns."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: IO[str] | None = None

    def append(self, result: TrialResult) -> None:
        """Write ``result`` as one line and fsync it."""
        if self._f is None:
            self._drop_torn_tail()
            self._f = self.path.open("a", encoding="utf-8")
        self._f.write(json.dumps(result.to_json(), allow_nan=False) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def _drop_torn_tail(self) -> None:
        """Cut a last line without its newline (a write a kill cut short)."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    def close(self) -> None:
        """Close the file (appending again reopens it)."""
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _column_values(values: list[Any]) -> list[Any]:
    """One parameter's values as one Parquet type: as they are if they share a type
    (ints widen to floats), else as strings."""
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {int, float} and float in kinds:
        return [None if v is None else float(v) for v in values]
    if len(kinds) <= 1:
        return values
    return [None if v is None else str(v) for v in values]


def write_parquet(results: Sequence[TrialResult], path: str | Path) -> Path:
    """Write ``results`` (sorted by campaign index) as a Parquet table (see the module
    docstring for its columns), atomically (a temporary file renamed over ``path``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sorted(results, key=lambda r: r.index)
    cols: dict[str, list[Any]] = {
        "id": [r.trial.id for r in rows], "index": [r.index for r in rows],
        "kind": [r.trial.kind for r in rows], "seed": [r.trial.seed for r in rows],
        "group": [r.trial.group for r in rows], "status": [r.status for r in rows],
        "success": [r.success for r in rows], "failure": [r.failure for r in rows],
        "reason": [r.reason for r in rows], "traceback": [r.traceback for r in rows],
        "wall_s": [r.wall_s for r in rows], "rss_mb": [r.rss_mb for r in rows],
        "worker": [r.worker for r in rows], "finished_at": [r.finished_at for r in rows],
        "bag": [r.bag for r in rows], "time_limit_s": [r.trial.time_limit_s for r in rows],
    }
    params = sorted({k for r in rows for k in r.trial.params})
    metrics = sorted({k for r in rows for k in r.metrics})
    subtasks = list(dict.fromkeys(k for r in rows for k in r.subtasks))
    for name in params:
        cols[f"param.{name}"] = _column_values([r.trial.params.get(name) for r in rows])
    for name in metrics:
        cols[f"metric.{name}"] = [r.metrics.get(name, float("nan")) for r in rows]
    for name in subtasks:
        cols[f"subtask.{name}"] = [r.subtasks.get(name) for r in rows]
    for name, field in (("params_json", "params"), ("subtasks_json", "subtasks"),
                        ("metrics_json", "metrics"), ("data_json", "data")):
        cols[name] = [json.dumps(r.to_json()[field], allow_nan=False) for r in rows]
    schema_fields = {"wall_s": pa.float64(), "rss_mb": pa.float64(),
                     "finished_at": pa.float64(), "time_limit_s": pa.float64(),
                     **{f"metric.{m}": pa.float64() for m in metrics}}
    arrays = {k: pa.array(v, type=schema_fields.get(k)) for k, v in cols.items()}
    table = pa.table(arrays)
    path = Path(path)
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def read_parquet(path: str | Path) -> list[TrialResult]:
    """The results of a table written by :func:`write_parquet`."""
    import pyarrow.parquet as pq

    table = pq.read_table(path).to_pylist()
    out = []
    for row in table:
        raw: dict[str, Any] = {
            "index": row["index"], "kind": row["kind"], "seed": row["seed"],
            "params": json.loads(row["params_json"]), "time_limit_s": row["time_limit_s"],
            "status": row["status"], "success": row["success"],
            "subtasks": json.loads(row["subtasks_json"]),
            "metrics": json.loads(row["metrics_json"]), "failure": row["failure"],
            "bag": row["bag"], "data": json.loads(row["data_json"]),
            "traceback": row["traceback"], "wall_s": row["wall_s"], "worker": row["worker"],
            "rss_mb": row["rss_mb"], "finished_at": row["finished_at"]}
        out.append(TrialResult.from_json(raw))
    return out


def read_results(directory: str | Path) -> list[TrialResult]:
    """A campaign directory's results, sorted by campaign index: from its journal, or
    from its Parquet table when the journal is gone.

    Raises:
        CampaignError: the directory holds neither.
    """
    d = Path(directory)
    if (d / JOURNAL).exists():
        results: Iterable[TrialResult] = read_journal(d / JOURNAL)
    elif (d / PARQUET).exists():
        results = read_parquet(d / PARQUET)
    else:
        raise CampaignError(f"{d} holds no campaign results ({JOURNAL} or {PARQUET}); "
                            "run one with 'pps-bt campaign run FILE.yaml --out DIR'")
    return sorted(results, key=lambda r: r.index)
