"""Reading a sweep folder: the jobs, their ``metrics.json`` and one row per simulation.

A job folder holds ``metrics.json`` (written by :mod:`nhmr_exp.experiment`) and perhaps a
recording.  A *batched* job (``batch.axes``: many simulations in one job) holds many
simulations: its ``runs`` list has one entry per simulation, and every entry becomes one row of
:func:`metrics_frame` exactly as if it were its own job.  Nothing in a ``metrics.json`` is
trusted: a value of an unexpected type or an unknown option becomes a note on the job (shown in
the report), never an exception, and no value from job data ever becomes part of a path
without :func:`~nhmr_exp.report.common.safe_name`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from nhmr_exp.report.common import NotASweep, as_float, natural_key, one_line, register_display
from nhmr_exp.report.quantities import QUANTITIES

__all__ = [
    "KNOWN_REDUCTIONS",
    "BASE_COLUMNS",
    "Job",
    "find_jobs",
    "metrics_frame",
    "param_text",
    "column",
    "per_run",
    "signals_frame",
    "signals_of",
    "status_array",
]

#: Reductions the figures know how to label (see :mod:`nhmr_exp.model.robot`).
KNOWN_REDUCTIONS: tuple[str, ...] = ("y_theta", "v_omega")
BASE_COLUMNS = ["job", "run", "controller", "status", "reason", "reduction", "t_end", "duration", "seed"]


def param_text(value: Any) -> str:
    """A config value as it appears in an override (``true``, ``null``, ``0.8``, ``[1, 2]``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(", ", ": "))
    return str(value)


def _text(value: Any, default: str) -> str:
    return default if value is None or value == "" else one_line(value)


@dataclass
class Job:
    """One job of a sweep: its folder, its parsed ``metrics.json`` and what looked wrong in it.

    Attributes
    ----------
    path : Path
        The job folder.
    metrics : dict
        The parsed ``metrics.json`` (a failed stand-in if it could not be read).
    notes : list of str
        One line per unexpected value found (shown on the job's report line).
    """

    path: Path
    metrics: dict
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        m = self.metrics
        red = m.get("reduction")
        if red not in (None, "") and red not in KNOWN_REDUCTIONS:
            self.notes.append(
                f"unexpected reduction={one_line(repr(red))[:60]}: allowed "
                f"{', '.join(KNOWN_REDUCTIONS)}; its figures use generic labels"
            )
        for key in ("sweep_params", "metrics", "batch"):
            if m.get(key) is not None and not isinstance(m.get(key), Mapping):
                self.notes.append(f"unexpected {key} of type {type(m.get(key)).__name__}: ignored")
        if m.get("runs") is not None and not isinstance(m.get("runs"), list):
            self.notes.append(f"unexpected runs of type {type(m.get('runs')).__name__}: ignored")
        ctrl = m.get("controller")
        if ctrl is not None and not isinstance(ctrl, str):
            self.notes.append(f"unexpected controller={one_line(repr(ctrl))[:60]}: read as text")

    @property
    def controller(self) -> str:
        """Controller option name (``unknown`` if missing)."""
        return _text(self.metrics.get("controller"), "unknown")

    @property
    def status(self) -> str:
        """Job-level status (``unknown`` if missing)."""
        return _text(self.metrics.get("status"), "unknown")

    @property
    def reason(self) -> str:
        """Job-level reason, one line."""
        return _text(self.metrics.get("reason"), "")

    @property
    def reduction(self) -> str:
        """Reduction name, ``y_theta`` if missing (any text otherwise; see :attr:`notes`)."""
        return _text(self.metrics.get("reduction"), "y_theta")

    @property
    def runs(self) -> list | None:
        """The ``runs`` of a batched job, None for a single-simulation job."""
        runs = self.metrics.get("runs")
        return runs if isinstance(runs, list) and runs else None

    @property
    def batched(self) -> bool:
        return self.runs is not None


def _read_metrics(file: Path) -> dict:
    """Parse one metrics.json; an unreadable one becomes a 'failed' job."""
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
        if not isinstance(data, dict):
            raise ValueError("top level is not a JSON object")
        if data.get("status") == "running":
            # run_job writes "running" first and the final record last: a job still "running"
            # was killed (SIGKILL, crashed worker) or is running now
            data = dict(data, status="incomplete", reason="no final metrics: the job was killed or is still running")
        return data
    except RecursionError:  # a crafted file nested deeper than the parser goes
        return {"status": "failed", "reason": f"unreadable {file.name}: nested too deeply to parse"}
    except (OSError, ValueError) as err:  # JSONDecodeError is a ValueError
        msg = err.strerror if isinstance(err, OSError) and err.strerror else one_line(err)
        return {"status": "failed", "reason": f"unreadable {file.name}: {msg}"}


def find_jobs(sweep_dir: str | os.PathLike) -> list[Job]:
    """All jobs under ``sweep_dir`` (any depth), in natural folder order.

    Anything under a ``report/`` folder is skipped, and so are symbolic links that lead out of
    ``sweep_dir``.  Raises :class:`NotASweep` if ``sweep_dir`` is not a folder or holds no
    ``metrics.json``.
    """
    root = Path(sweep_dir)
    if not root.is_dir():
        what = "does not exist" if not root.exists() else "is not a folder"
        raise NotASweep(f"not a sweep folder: {root} {what}")
    real_root = root.resolve()
    files = []
    for file in root.glob("**/metrics.json"):
        rel_parts = file.relative_to(root).parts[:-1]
        if "report" in rel_parts or not file.is_file():
            continue
        if not file.resolve().is_relative_to(real_root):
            continue
        files.append(file)
    if not files:
        raise NotASweep(f"not a sweep folder: no metrics.json found under {root}")
    files.sort(key=lambda f: tuple(natural_key(p) for p in f.relative_to(root).parts))
    jobs = [Job(path=f.parent, metrics=_read_metrics(f)) for f in files]
    for job in jobs:  # a controller's display facts as its job recorded them (its YAML's display:)
        register_display(job.controller, job.metrics.get("display"))
    return jobs


def _params(value: Any) -> dict[str, str]:
    if not isinstance(value, Mapping):
        return {}
    return {one_line(k): param_text(v) for k, v in value.items()}


def _metric_values(row: dict, values: Any) -> None:
    if isinstance(values, Mapping):
        for key, value in values.items():
            key = one_line(key)
            if key not in row:
                row[key] = as_float(value)


def _rows(job: Job) -> list[dict[str, Any]]:
    """The frame rows of one job: one for a single simulation, one per entry of a batch's runs."""
    m = job.metrics
    base: dict[str, Any] = {
        "job": str(job.path),
        "run": -1,
        "controller": job.controller,
        "status": job.status,
        "reason": job.reason,
        "reduction": job.reduction,
        "t_end": as_float(m.get("t_end")),
        "duration": as_float(m.get("duration")),
        "seed": m.get("seed") if isinstance(m.get("seed"), (int, str)) else None,
    }
    params = _params(m.get("sweep_params"))
    if not job.batched:
        row = dict(base)
        row.update({f"param.{k}": v for k, v in params.items()})
        _metric_values(row, m.get("metrics"))
        return [row]
    rows = []
    for i, run in enumerate(job.runs or ()):
        row = dict(base)
        if not isinstance(run, Mapping):
            row.update(run=i, status="failed", reason=f"malformed entry {i} of runs in metrics.json")
            row.update({f"param.{k}": v for k, v in params.items()})
            rows.append(row)
            continue
        index = run.get("index", i)
        row["run"] = index if isinstance(index, int) and not isinstance(index, bool) else i
        row["status"] = _text(run.get("status"), "unknown")
        row["reason"] = _text(run.get("reason"), "")
        row["t_end"] = as_float(run.get("t_end"))
        seed = run.get("seed", base["seed"])
        row["seed"] = seed if isinstance(seed, (int, str)) and not isinstance(seed, bool) else None
        # the job's sweep_params updated with this simulation's batch params (contract)
        merged = dict(params)
        merged.update(_params(run.get("params")))
        row.update({f"param.{k}": v for k, v in merged.items()})
        _metric_values(row, run.get("metrics"))
        rows.append(row)
    return rows


def metrics_frame(jobs: Iterable[Job]) -> pd.DataFrame:
    """One row per simulation (a single job is one row, a batched job one row per run).

    Columns: ``job`` (folder), ``run`` (index in a batch, -1 for a single job),
    ``controller``, ``status``, ``reason``, ``reduction``, ``t_end`` [s], ``duration`` [s],
    ``seed``, one ``param.<key>`` per swept parameter (text, as in an override) and one column
    per metric key (floats; null or text → NaN, "inf"/"NaN" kept as such).
    """
    rows = [row for job in jobs for row in _rows(job)]
    frame = pd.DataFrame(rows, columns=None if rows else BASE_COLUMNS)
    if rows:
        params = sorted(c for c in frame.columns if c.startswith("param."))
        metrics = [c for c in frame.columns if c not in BASE_COLUMNS and c not in params]
        frame = frame[BASE_COLUMNS + params + metrics]
        for c in params:  # a key missing from some rows is "" (not NaN) so that groups stay whole
            frame[c] = frame[c].where(frame[c].notna(), "")
    return frame


# -- per-run quantities (shared by the tables and the studies) ------------------------------


def column(sub: pd.DataFrame, name: str) -> np.ndarray:
    if name not in sub.columns:
        return np.full(len(sub), np.nan)
    return pd.to_numeric(sub[name], errors="coerce").to_numpy(dtype=float, na_value=np.nan)


def per_run(sub: pd.DataFrame) -> dict[str, np.ndarray]:
    """The quantities of :data:`~nhmr_exp.report.quantities.QUANTITIES` of each run of ``sub``,
    shape (len(sub),) each; non-finite values (NaN, ±inf, missing) are kept as they are: the
    callers count them (the tables' statistics)."""
    return {q.key: q.of(lambda name: column(sub, name)) for q in QUANTITIES.values()}


def status_array(sub: pd.DataFrame) -> np.ndarray:
    return sub["status"].astype(str).to_numpy() if "status" in sub else np.array(["unknown"] * len(sub))


def signals_frame(signals: Mapping[str, Any], t_end: float) -> pd.DataFrame:
    """Flat signal arrays → DataFrame (columns of the time's length), cut at ``t_end``."""
    arrays = {str(k): np.asarray(v).reshape(-1) for k, v in signals.items() if np.ndim(v) <= 1}
    if "time" not in arrays:
        raise ValueError("recording has no 'time' signal")
    n = arrays["time"].size
    frame = pd.DataFrame({k: v for k, v in arrays.items() if v.size == n})
    if math.isfinite(t_end):
        time = pd.to_numeric(frame["time"], errors="coerce")
        frame = frame[~(time > t_end + 1e-9 * max(1.0, abs(t_end)))].reset_index(drop=True)
    return frame


def signals_of(run: Any) -> Mapping[str, Any]:
    signals = run.signals
    return signals() if callable(signals) else signals


def param_column(frame: pd.DataFrame, key: str) -> pd.Series:
    """The sweep parameter ``key`` of every row as text (``param.<key>``; "" where not swept)."""
    col = f"param.{key}"
    return frame[col].astype(str) if col in frame.columns else pd.Series([""] * len(frame), index=frame.index)
