"""The one builder of synthetic runs for the report's tests: job records as ``metrics.json`` holds
them (:func:`job_record`, :func:`batch_record`), written into sweep folders (:func:`write_job`,
:func:`write_sweep`) or read straight into the report's frame (:func:`frame_of`), and the signals
of a recorded run (:func:`signals`), without a simulation or a recording."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from nhmr_exp.report.jobs import Job, metrics_frame


def run_metrics(
    l2: Sequence[float | None] = (0.01, 0.01),
    *,
    peak: float | None = 1.0,
    peak_left: float | None = None,
    energy: float | None = 1.0,
    chattering: Sequence[float] | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """The metrics of one simulation (:func:`nhmr_exp.model.metrics.compute_metrics`'s keys):
    ``l2.eta1``, ``l2.eta2``, the right wheel's peak torque ``peak`` (the left one's
    ``peak_left``, default ``peak``) and their max ``peak_tau``, ``energy``, and
    ``chattering.right|left`` when given; ``extra`` adds or replaces keys (``{"l2.pos": ...}``)."""
    left = peak if peak_left is None else peak_left
    out: dict[str, Any] = {"l2.eta1": l2[0], "l2.eta2": l2[1]}
    if peak is not None:
        out.update({"peak_tau.right": peak, "peak_tau.left": left, "peak_tau": max(abs(peak), abs(left or 0.0))})
    if energy is not None:
        out["energy"] = energy
    if chattering is not None:
        out["chattering.right"], out["chattering.left"] = chattering
    out.update(extra)
    return out


def job_record(
    controller: str,
    metrics: Mapping[str, Any] | None = None,
    *,
    status: str = "completed",
    reason: str = "",
    seed: int | str | None = 0,
    sweep_params: Mapping[str, Any] | None = None,
    duration: float = 20.0,
    t_end: float | None = None,
    reduction: str = "y_theta",
    **extra: Any,
) -> dict[str, Any]:
    """A single-simulation job's ``metrics.json``, as :func:`nhmr_exp.experiment.job.run_job`
    writes it: ``t_end`` defaults to ``duration``; ``extra`` adds top-level keys (``choices``,
    ``display``, ``path``, ``overrides``)."""
    return {
        "status": status,
        "reason": reason,
        "controller": controller,
        "reduction": reduction,
        "seed": seed,
        "duration": duration,
        "t_end": duration if t_end is None else t_end,
        "sweep_params": dict(sweep_params or {}),
        "metrics": dict(metrics or {}),
        **extra,
    }


def batch_record(controller: str, runs: Sequence[Mapping[str, Any]], **job: Any) -> dict[str, Any]:
    """A batched job's ``metrics.json``: :func:`job_record` (no metrics of its own) with its
    ``runs`` (one entry per simulation: ``index``, ``params``, ``seed``, ``status``, ``t_end``,
    ``metrics``) and a ``batch`` node naming the axes of the ``params``."""
    axes: dict[str, list] = {}
    for run in runs:
        for k, v in (run.get("params") or {}).items():
            axes.setdefault(k, []).append(v)
    rec = job_record(controller, {}, **job)
    rec.update(batch={"axes": axes, "n": len(runs)}, runs=[dict(r) for r in runs], mcap=None)
    return rec


def write_job(root: Path, rel: str, record: Mapping[str, Any], *, recording: bool = False) -> Path:
    """``root/rel/metrics.json`` holding ``record`` (and a stand-in ``run.mcap`` that only a fake
    loader reads, with ``recording``); returns the job folder."""
    folder = root / rel
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "metrics.json").write_text(json.dumps(record), encoding="utf-8")
    if recording:
        (folder / "run.mcap").write_bytes(b"fake mcap")
    return folder


def write_sweep(root: Path, records: Iterable[Mapping[str, Any]]) -> Path:
    """A sweep folder of one job per record (folders ``0``, ``1``, ...); returns ``root``."""
    for i, rec in enumerate(records):
        write_job(root, str(i), rec)
    return root


def frame_of(records: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """The report's frame (:func:`nhmr_exp.report.jobs.metrics_frame`) of ``records``, as if each
    were a job folder ``0``, ``1``, ... of a sweep (nothing is written)."""
    return metrics_frame([Job(path=Path(str(i)), metrics=dict(rec)) for i, rec in enumerate(records)])


def signals(scale: float, *, t_end: float = 20.0, n: int = 801, diverge: bool = False) -> pd.DataFrame:
    """The signals of a recorded run as the figures read them (one column per signal of the
    y-θ reduction): damped sines of amplitude ``scale`` around a sinusoidal reference, ``n``
    samples over ``t_end`` s; ``diverge`` adds a growing error and a last non-finite η1."""
    t = np.linspace(0.0, t_end, n)
    yd, thd = 0.5 * np.sin(0.5 * t), 0.3 * np.cos(0.5 * t)
    e1, e2 = scale * np.exp(-t) * np.cos(3 * t), 0.8 * scale * np.exp(-0.7 * t) * np.sin(2 * t)
    if diverge:
        e1 = e1 + 1e-3 * np.exp(2.0 * t)
    frame = pd.DataFrame(
        {
            "time": t,
            "x": 0.5 * t,
            "y": yd - e1,
            "theta": thd - e2,
            "v1": yd - e1,
            "v2": thd - e2,
            "nu1": 0.25 * np.cos(0.5 * t) - np.gradient(e1, t),
            "nu2": -0.15 * np.sin(0.5 * t) - np.gradient(e2, t),
            "vd1": yd,
            "vd2": thd,
            "vd_dot1": 0.25 * np.cos(0.5 * t),
            "vd_dot2": -0.15 * np.sin(0.5 * t),
            "eta1": e1,
            "eta2": e2,
            "eta_dot1": np.gradient(e1, t),
            "eta_dot2": np.gradient(e2, t),
            "tau_right": 2 * np.exp(-t) + 0.1 * np.sin(5 * t),
            "tau_left": -2 * np.exp(-t) + 0.1,
        }
    )
    if diverge:
        frame.loc[frame.index[-1], "eta1"] = np.inf  # a non-finite tail must not break the figures
    return frame
