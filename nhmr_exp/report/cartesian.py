"""Report of the Cartesian and implementation studies (``experiment=cartesian``,
``experiment=implementation``).

* ``cartesian.md|.csv``: per planar reference and controller, the planar metrics of
  :func:`nhmr_exp.model.metrics.planar_metrics` (``l2.pos``, lateral, longitudinal, heading,
  ``peak.pos``) and the control energy (mean over seeds);
* ``cartesian_xy.<fmt>``: one row per reference, the x-y paths (reference dashed, start
  marked) beside the position error |p_d - p|(t) on a log scale (from the decimated ``path`` in
  ``metrics.json``, so no recording is needed), in the paper figures' style;
* ``implementation.md|.csv``: per controller, control period, encoder resolution, torque
  limit and delay: status (and the time of a divergence), ``l2.pos``, ``peak.pos``, ``sat_frac``,
  RMS of each fractional signal the network reads (``rms.frac1``, ``rms.frac2``: D^{alpha+1} eta,
  D^{alpha+2} eta on the paper surface, D^{alpha-1} eta, D^{alpha} eta on the integral one), peak
  torque, and where each controller breaks (diverged, or ``l2.pos`` above :data:`BREAK_POS`); then
  the verdict of :mod:`nhmr_exp.report.implementation` (against the integer-order baselines).

:func:`report_section` writes them for a sweep whose metrics frame has planar metrics and
returns its section of ``report.md`` (an empty one otherwise).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from nhmr_exp.report.common import controller_label, controller_sort_key, write_text
from nhmr_exp.report.common import short_number as _fmt
from nhmr_exp.report.implementation import (  # the implementation study (its own module; named here for callers)
    implementation_markdown,
    implementation_table,
    is_implementation,
    verdict_section,
)
from nhmr_exp.report.jobs import param_column
from nhmr_exp.report.quantities import QUANTITIES
from nhmr_exp.report.section import Section, Sweep

#: columns of the Cartesian table: metric key -> header
CARTESIAN_COLUMNS = {
    "l2.pos": "L² pos [m]",
    "l2.lateral": "L² lateral [m]",
    "l2.longitudinal": "L² longitudinal [m]",
    "l2.heading": "L² heading [rad]",
    "peak.pos": "peak pos [m]",
    "peak_tau": QUANTITIES["peak_tau"].heading(capital=True),
    "energy": QUANTITIES["energy"].heading(capital=False),
}


def is_planar(frame: pd.DataFrame) -> bool:
    return "l2.pos" in frame.columns and bool(pd.to_numeric(frame["l2.pos"], errors="coerce").notna().any())


def cartesian_table(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per (trajectory, controller): runs completed / all and the means of
    :data:`CARTESIAN_COLUMNS` over the completed runs."""
    f = frame.assign(trajectory=param_column(frame, "trajectory"))
    rows = []
    for (traj, ctrl), g in f.groupby(["trajectory", "controller"], sort=False):
        ok = g[g["status"] == "completed"]
        row = {"trajectory": traj, "controller": ctrl, "n": len(ok), "n_runs": len(g)}
        for key in CARTESIAN_COLUMNS:
            vals = pd.to_numeric(ok.get(key, pd.Series(dtype=float)), errors="coerce")
            row[key] = float(vals.mean()) if vals.notna().any() else math.nan
        rows.append(row)
    out = pd.DataFrame(rows, columns=["trajectory", "controller", "n", "n_runs", *CARTESIAN_COLUMNS])
    if len(out):
        out = out.sort_values(
            ["trajectory", "controller"], key=lambda c: c.map(controller_sort_key) if c.name == "controller" else c
        ).reset_index(drop=True)
    return out


def cartesian_markdown(table: pd.DataFrame) -> str:
    head = ["Trajectory", "Controller", "Runs", *CARTESIAN_COLUMNS.values()]
    lines = [
        "| " + " | ".join(head) + " |",
        "| " + " | ".join([":--", ":--", "--:"] + ["--:"] * len(CARTESIAN_COLUMNS)) + " |",
    ]
    for r in table.to_dict("records"):
        lines.append(
            "| "
            + " | ".join(
                [
                    f"`{r['trajectory']}`",
                    controller_label(r["controller"]),
                    f"{r['n']}/{r['n_runs']}",
                    *(_fmt(r[k]) for k in CARTESIAN_COLUMNS),
                ]
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


def _paths(jobs: Iterable[Any]) -> dict[str, dict[str, Mapping]]:
    """trajectory -> controller -> the first completed run's ``path`` (from metrics.json)."""
    out: dict[str, dict[str, Mapping]] = {}
    for job in jobs:
        m = job.metrics
        params = m.get("sweep_params") if isinstance(m.get("sweep_params"), Mapping) else {}
        runs = job.runs or [m]
        for run in runs:
            if not isinstance(run, Mapping) or run.get("status") != "completed":
                continue
            path = run.get("path")
            if isinstance(path, Mapping) and all(
                isinstance(path.get(k), list) for k in ("t", "x", "y", "x_ref", "y_ref")
            ):
                out.setdefault(str(params.get("trajectory", "")), {}).setdefault(job.controller, path)
    return out


#: How the figures name the planar references (trajectory option -> words); any other option is
#: shown with its underscores as blanks
TRAJECTORY_LABELS = {
    "circle_xy": "circle",
    "eight_xy": "figure-eight",
    "lane_change": "lane change",
    "line_step": "straight line with a lateral step",
}


def trajectory_label(name: str) -> str:
    """The words a figure names planar reference ``name`` by."""
    return TRAJECTORY_LABELS.get(name, name.removesuffix("_xy").replace("_", " ") or "reference")


def xy_figure(paths: Mapping[str, Mapping[str, Mapping]], out: Path, formats: Sequence[str]) -> list[Path]:
    """``cartesian_xy.<fmt>``: one row per planar reference, the x-y paths (reference dashed, o =
    start) beside the position error |p_d - p|(t) on a log scale; one column wide, each
    controller in its colour, line style and marker (:func:`nhmr_exp.report.plots.controller_styles`)."""
    import matplotlib
    import numpy as np

    from nhmr_exp.report import plots

    trajs = sorted(paths)
    if not trajs:
        return []
    ctrls = sorted({c for traj in trajs for c in paths[traj]}, key=controller_sort_key)
    styles = plots.controller_styles(ctrls)
    with matplotlib.rc_context(plots._RC):
        fig = plots._new_figure(len(trajs), len(ctrls) + 2)
        w, h = plots.PANEL_SIZE
        fig.set_size_inches(w, 0.75 * h * len(trajs) + plots._LEGEND_ROW * (len(ctrls) + 2) + 0.1)
        axes = fig.subplots(len(trajs), 2, squeeze=False)
        for row, traj in enumerate(trajs):
            ax, ax_e = axes[row]
            ref = None
            for ctrl in sorted(paths[traj], key=controller_sort_key):
                p = paths[traj][ctrl]
                x, y = np.asarray(p["x"], dtype=float), np.asarray(p["y"], dtype=float)
                xr, yr = np.asarray(p["x_ref"], dtype=float), np.asarray(p["y_ref"], dtype=float)
                t = np.asarray(p["t"], dtype=float)
                ref = ref or (xr, yr)
                plots._plot(ax, x, y, t=t, label=controller_label(ctrl), **styles[ctrl])
                error = np.maximum(np.hypot(xr - x, yr - y), 1e-6)
                plots._plot(ax_e, t, error, label="_", **styles[ctrl])
            if ref is not None:
                ax.plot(ref[0], ref[1], label="reference path", zorder=3, **plots._REF_STYLE)
                ax.plot(ref[0][0], ref[1][0], "ko", ms=4, mfc="none", label="start", linestyle="none")
                span_x, span_y = np.ptp(ref[0]), np.ptp(ref[1])
                if span_y > 0.2 * span_x and span_x > 0.2 * span_y:  # true shape where it fits the panel
                    ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(trajectory_label(traj), loc="left", fontsize=plots.FONT_SIZE)
            ax.set_xlabel("$x$ [m]")
            ax.set_ylabel("$y$ [m]")
            ax_e.set_yscale("log")
            ax_e.set_xlabel("time $t$ [s]")
            ax_e.set_ylabel(r"$\|p_d - p\|$ [m]")
        plots._legend(fig)
        try:
            return plots._save(fig, out, "cartesian_xy", plots.check_formats(formats))
        finally:
            fig.clear()


def report_section(sweep: Sweep) -> Section:
    """Write the tables (and the x-y figure) of a planar sweep into ``sweep.out`` and return its
    section of report.md (nothing if no run has planar metrics)."""
    frame, jobs, out, formats = sweep.frame, sweep.jobs, Path(sweep.out), sweep.formats
    if frame is None or not len(frame) or not is_planar(frame):
        return Section()
    text = ["", "## Cartesian tracking (planar references)", ""]
    if is_implementation(frame):
        table = implementation_table(frame)
        md = implementation_markdown(table)
        write_text(out / "implementation.csv", table.to_csv(index=False, lineterminator="\n"))
        write_text(out / "implementation.md", "# Implementation limits\n\n" + md)
        text += [
            "Implementation limits (control rate × encoder quantization × torque saturation), "
            "[implementation.md](implementation.md):",
            "",
            md,
        ]
        text.append(verdict_section(table, out, formats))
        return Section(markdown="\n".join(text) + "\n")
    table = cartesian_table(frame)
    md = cartesian_markdown(table)
    write_text(out / "cartesian.csv", table.to_csv(index=False, lineterminator="\n"))
    write_text(out / "cartesian.md", "# Cartesian tracking\n\n" + md)
    text += ["[cartesian.md](cartesian.md):", "", md]
    files = xy_figure(_paths(jobs), out, [f for f in formats if f in ("png", "pdf", "svg")] or ["png"])
    if files:
        text += ["", f"![x-y paths and position error]({files[0].name})", ""]
    return Section(markdown="\n".join(text) + "\n")
