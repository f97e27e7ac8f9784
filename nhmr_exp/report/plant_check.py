"""Report of the plant check (``experiment=plant_check``, docs/plants.md): do the rankings survive
a second, independent plant?

The sweep runs Table 1's variants on the paper scenario (``experiment=paper_table1``) and the
Cartesian study's controllers on the figure-eight (``experiment=cartesian``) on the
Euler-Lagrange plant and on MuJoCo at several floor frictions (``param.plant``; the friction is
the run's ``plant.friction`` metric).  Written here:

* ``plant_check.md|.csv``: one row per scenario, controller and plant: runs, L² η1, L² η2
  (eq. 29), L² of the position error (figure-eight), RMS lateral slip and wheel slip, peak
  torque, energy; and, per plant, whether each ranking survives -- Table 1's order
  (proposed < Δ = 0 < stand-in for [32] on both L² components) and the Cartesian order (the
  controllers sorted by L² pos on the Euler-Lagrange plant) -- with the numbers;
* ``plant_check_xy.<fmt>``: the figure-eight paths, one panel per plant;
* ``plant_check_friction.<fmt>``: L² against friction per controller (the Euler-Lagrange plant,
  whose constraint never slips, drawn at the right as "exact").

:func:`report_section` writes them for a sweep whose frame varies ``param.plant`` and returns
its section of ``report.md`` (an empty one otherwise).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from nhmr_exp.report.common import atomic_write, controller_label, controller_sort_key, write_text
from nhmr_exp.report.common import short_number as _fmt
from nhmr_exp.report.quantities import QUANTITIES
from nhmr_exp.report.section import Section, Sweep

__all__ = ["is_plant_check", "plant_check_table", "rankings", "report_section"]

#: Table 1's order, best first (the paper's claim)
TABLE1_ORDER = ("fosmc_rbf", "fosmc_rbf_nochi", "smc_rbf")
PAPER, EIGHT = "paper", "figure-eight"
SCENARIO_LABELS = {PAPER: "paper scenario (Table 1)", EIGHT: "figure-eight (Cartesian study)"}
#: table columns: key -> header (means over the completed runs)
COLUMNS = {
    "l2.eta1": "L² η1",
    "l2.eta2": "L² η2",
    "l2.pos": "L² pos [m]",
    "slip.lat_rms": "RMS lat. slip [m/s]",
    "slip.wheel_rms": "RMS wheel slip [m/s]",
    "peak_tau": QUANTITIES["peak_tau"].heading(capital=False),
    "energy": QUANTITIES["energy"].heading(capital=False),
}


def is_plant_check(frame: pd.DataFrame | None) -> bool:
    return frame is not None and "param.plant" in frame.columns and frame["param.plant"].astype(str).nunique() > 1


def _num(frame: pd.DataFrame, key: str) -> pd.Series:
    if key not in frame.columns:
        return pd.Series(np.nan, index=frame.index)
    return pd.to_numeric(frame[key], errors="coerce")


def _plant_key(plant: str, friction: float) -> tuple:
    """Display order: the exact constraint first, then MuJoCo from high to low friction."""
    return (0, 0.0, plant) if not math.isfinite(friction) else (1, -friction, plant)


def plant_label(plant: str, friction: float) -> str:
    return f"{plant} (constraint exact)" if not math.isfinite(friction) else f"{plant}, μ = {friction:g}"


def plant_check_table(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per (scenario, plant, controller): ``scenario`` (``paper`` or ``figure-eight``, by
    whether the runs have planar metrics), ``plant`` (the option), ``friction`` (NaN for a plant
    without one), ``n``/``n_runs`` (completed / all) and the means of :data:`COLUMNS` over the
    completed runs (``slip.wheel_rms``: the mean of both wheels' RMS slip)."""
    f = frame.assign(
        scenario=np.where(_num(frame, "l2.pos").notna(), EIGHT, PAPER),
        plant=frame["param.plant"].astype(str),
        friction=_num(frame, "plant.friction"),
        **{"slip.wheel_rms": 0.5 * (_num(frame, "slip.right_rms") + _num(frame, "slip.left_rms"))},
    )
    rows = []
    for (scen, plant, ctrl), g in f.groupby(["scenario", "plant", "controller"], sort=False):
        ok = g[g["status"] == "completed"]
        fr = pd.to_numeric(g["friction"], errors="coerce").dropna()
        row: dict[str, Any] = {
            "scenario": scen,
            "plant": plant,
            "friction": float(fr.iloc[0]) if len(fr) else math.nan,
            "controller": ctrl,
            "n": len(ok),
            "n_runs": len(g),
        }
        for key in COLUMNS:
            vals = _num(ok, key)
            row[key] = float(vals.mean()) if vals.notna().any() else math.nan
        rows.append(row)
    out = pd.DataFrame(rows, columns=["scenario", "plant", "friction", "controller", "n", "n_runs", *COLUMNS])
    if len(out):
        keys = [
            ((0 if s == PAPER else 1), _plant_key(p, fr), controller_sort_key(c))
            for s, p, fr, c in zip(out["scenario"], out["plant"], out["friction"], out["controller"])
        ]
        out = out.assign(_k=keys).sort_values("_k").drop(columns="_k").reset_index(drop=True)
    return out


def _plants(table: pd.DataFrame) -> list[tuple[str, float]]:
    pairs = {(str(p), None if math.isnan(float(fr)) else float(fr)) for p, fr in zip(table["plant"], table["friction"])}
    return sorted(((p, math.nan if fr is None else fr) for p, fr in pairs), key=lambda pf: _plant_key(*pf))


def _value(sub: pd.DataFrame, ctrl: str, key: str) -> float:
    """The mean ``key`` of ``ctrl`` in ``sub``; +inf when it did not complete every run."""
    row = sub[sub["controller"] == ctrl]
    if not len(row) or int(row["n"].iloc[0]) < int(row["n_runs"].iloc[0]):
        return math.inf
    v = float(row[key].iloc[0])
    return v if math.isfinite(v) else math.inf


def rankings(table: pd.DataFrame) -> list[dict[str, Any]]:
    """Per scenario and plant, the ranking question and its answer.

    Paper scenario: does Table 1's order hold on L² η1 and on L² η2?  Figure-eight: is the
    order of the controllers by L² pos the one on the first plant of the display order (the
    Euler-Lagrange plant)?  Each entry: ``scenario``, ``plant``, ``friction``, ``holds`` (bool
    or None when a controller is missing), ``text`` (the answer with the numbers)."""
    out: list[dict[str, Any]] = []
    for scen in (PAPER, EIGHT):
        sub_s = table[table["scenario"] == scen]
        if not len(sub_s):
            continue
        plants = _plants(sub_s)
        reference: list[str] | None = None
        for plant, fr in plants:
            same_friction = (sub_s["friction"] == fr) | (sub_s["friction"].isna() & math.isnan(fr))
            sub = sub_s[(sub_s["plant"] == plant) & same_friction]
            if scen == PAPER:
                if not set(TABLE1_ORDER) <= set(sub["controller"]):
                    out.append(dict(scenario=scen, plant=plant, friction=fr, holds=None, text="a variant is missing"))
                    continue
                parts, ok_all = [], True
                for key, sym in (("l2.eta1", "η1"), ("l2.eta2", "η2")):
                    v = [_value(sub, c, key) for c in TABLE1_ORDER]
                    ok = all(math.isfinite(x) for x in v) and v[0] < v[1] < v[2]
                    ok_all &= ok
                    parts.append(f"{sym}: " + " < ".join(_fmt(x) for x in v) + (" holds" if ok else " fails"))
                out.append(dict(scenario=scen, plant=plant, friction=fr, holds=ok_all, text="; ".join(parts)))
            else:
                ctrls = sorted(sub["controller"], key=lambda c: (_value(sub, c, "l2.pos"), controller_sort_key(c)))
                vals = ", ".join(f"{controller_label(c)} {_fmt(_value(sub, c, 'l2.pos'))}" for c in ctrls)
                if reference is None:
                    reference = ctrls
                    out.append(
                        dict(scenario=scen, plant=plant, friction=fr, holds=True, text=f"reference order: {vals}")
                    )
                    continue
                same = [c for c in ctrls if c in reference] == [c for c in reference if c in ctrls]
                out.append(dict(scenario=scen, plant=plant, friction=fr, holds=same, text=vals))
    return out


def markdown(table: pd.DataFrame, ranks: Sequence[Mapping[str, Any]]) -> str:
    head = ["Scenario", "Plant", "Controller", "Runs", *COLUMNS.values()]
    lines = [
        "| " + " | ".join(head) + " |",
        "| " + " | ".join([":--", ":--", ":--", "--:"] + ["--:"] * len(COLUMNS)) + " |",
    ]
    for r in table.to_dict("records"):
        lines.append(
            "| "
            + " | ".join(
                [
                    SCENARIO_LABELS.get(r["scenario"], r["scenario"]),
                    plant_label(r["plant"], r["friction"]),
                    controller_label(r["controller"]),
                    f"{r['n']}/{r['n_runs']}",
                    *(_fmt(r[k]) for k in COLUMNS),
                ]
            )
            + " |"
        )
    lines += ["", "Do the rankings survive the plant?", ""]
    for scen in (PAPER, EIGHT):
        entries = [e for e in ranks if e["scenario"] == scen]
        if not entries:
            continue
        what = (
            "Table 1's order (proposed < Δ = 0 < stand-in for [32], L² η1 and η2)"
            if scen == PAPER
            else "the Cartesian order (controllers by L² pos, best first; reference: the first plant)"
        )
        lines.append(f"- {SCENARIO_LABELS[scen]}, {what}: {survival_sentence(entries)}")
        yes, no = ("holds", "fails") if scen == PAPER else ("same order", "order changes")
        for e in entries:
            verdict = "—" if e["holds"] is None else (f"**{yes}**" if e["holds"] else f"**{no}**")
            if scen == EIGHT and e is entries[0]:
                verdict = "reference"
            lines.append(f"  - {plant_label(e['plant'], e['friction'])}: {verdict} ({e['text']})")
    return "\n".join(lines) + "\n"


def survival_sentence(entries: Sequence[Mapping[str, Any]]) -> str:
    """Whether a ranking survives: it must hold on the first plant (the Euler-Lagrange one) and
    then on the others; names the plants where it holds and where it does not."""
    if not entries or entries[0]["holds"] is None:
        return "cannot be judged (a controller is missing on the first plant)."
    if not entries[0]["holds"]:
        return f"does not hold on {plant_label(entries[0]['plant'], entries[0]['friction'])} to begin with."
    rest = entries[1:]
    keep = [plant_label(e["plant"], e["friction"]) for e in rest if e["holds"]]
    lose = [plant_label(e["plant"], e["friction"]) for e in rest if e["holds"] is False]
    if not rest:
        return "holds (no second plant in the sweep)."
    if not lose:
        return "**survives** on every plant (" + ", ".join(keep) + ")."
    return (
        ("survives on " + ", ".join(keep) + "; " if keep else "") + "**does not survive** on " + ", ".join(lose) + "."
    )


def _paths(jobs: Iterable[Any]) -> dict[tuple[str, float | None], dict[str, Mapping]]:
    """(plant, friction or None) -> controller -> the first completed figure-eight run's ``path``."""
    out: dict[tuple[str, float | None], dict[str, Mapping]] = {}
    for job in jobs:
        m = job.metrics
        params = m.get("sweep_params") if isinstance(m.get("sweep_params"), Mapping) else {}
        for run in job.runs or [m]:
            if not isinstance(run, Mapping) or run.get("status") != "completed":
                continue
            path, met = run.get("path"), run.get("metrics")
            if not (
                isinstance(path, Mapping) and all(isinstance(path.get(k), list) for k in ("x", "y", "x_ref", "y_ref"))
            ):
                continue
            try:
                fr = float(met.get("plant.friction", math.nan)) if isinstance(met, Mapping) else math.nan
            except (TypeError, ValueError):
                fr = math.nan
            key = (str(params.get("plant", "")), fr if math.isfinite(fr) else None)
            out.setdefault(key, {}).setdefault(job.controller, path)
    return out


def _colours(controllers: Iterable[str]) -> dict[str, str]:
    """One colour per controller, the same in every panel (display order)."""
    return {c: f"C{i % 10}" for i, c in enumerate(sorted(set(controllers), key=controller_sort_key))}


def _save(fig, out: Path, stem: str, formats: Sequence[str]) -> list[Path]:
    files = []
    for fmt in formats:
        path = out / f"{stem}.{fmt}"
        atomic_write(path, functools.partial(fig.savefig, format=fmt, dpi=130), binary=True)
        files.append(path)
    return files


def xy_figure(
    paths: Mapping[tuple[str, float | None], Mapping[str, Mapping]], out: Path, formats: Sequence[str]
) -> list[Path]:
    """``plant_check_xy.<fmt>``: the figure-eight paths of every controller, one panel per plant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def nan(fr: float | None) -> float:
        return math.nan if fr is None else fr

    keys = sorted(paths, key=lambda pf: _plant_key(pf[0], nan(pf[1])))
    if not keys:
        return []
    colour = _colours(c for k in keys for c in paths[k])
    fig, axes = plt.subplots(1, len(keys), figsize=(4.0 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys):
        ref = None
        for ctrl in sorted(paths[key], key=controller_sort_key):
            p = paths[key][ctrl]
            ax.plot(p["x"], p["y"], lw=0.9, color=colour[ctrl], label=controller_label(ctrl))
            ref = ref or (p["x_ref"], p["y_ref"])
        if ref is not None:
            ax.plot(ref[0], ref[1], "k--", lw=0.8, label="reference")
        ax.set_title(plant_label(key[0], nan(key[1])), fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0, 0].set_ylabel("y [m]")
    axes[0, 0].legend(fontsize=6, loc="best")
    fig.tight_layout()
    files = _save(fig, out, "plant_check_xy", formats)
    plt.close(fig)
    return files


def friction_figure(table: pd.DataFrame, out: Path, formats: Sequence[str]) -> list[Path]:
    """``plant_check_friction.<fmt>``: L² against friction per controller (L² η1 on the paper
    scenario, L² pos on the figure-eight); the exact constraint is drawn at the right."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(s, k, lab) for s, k, lab in ((PAPER, "l2.eta1", "L² η1 [m]"), (EIGHT, "l2.pos", "L² pos [m]"))]
    panels = [p for p in panels if (table["scenario"] == p[0]).any()]
    if not panels:
        return []
    fr = table["friction"].to_numpy(dtype=float)
    finite = fr[np.isfinite(fr)]
    x_exact = 3.0 * float(finite.max()) if finite.size else 1.0
    colour = _colours(table["controller"])
    fig, axes = plt.subplots(1, len(panels), figsize=(5.0 * len(panels), 3.6), squeeze=False)
    for ax, (scen, key, ylabel) in zip(axes[0], panels):
        sub = table[table["scenario"] == scen]
        for ctrl in sorted(sub["controller"].unique(), key=controller_sort_key):
            g = sub[sub["controller"] == ctrl]
            x = np.where(np.isfinite(g["friction"].to_numpy(dtype=float)), g["friction"].to_numpy(dtype=float), x_exact)
            y = g[key].to_numpy(dtype=float)
            order = np.argsort(x)
            ax.plot(x[order], y[order], "o-", lw=1.0, ms=4, color=colour[ctrl], label=controller_label(ctrl))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ticks = sorted({*finite.tolist(), x_exact})
        ax.set_xticks(ticks)
        ax.set_xticklabels([f"{t:g}" if t != x_exact else "exact" for t in ticks])
        ax.minorticks_off()
        ax.set_xlabel("floor friction μ (MuJoCo); exact = Euler-Lagrange")
        ax.set_ylabel(ylabel)
        ax.set_title(SCENARIO_LABELS[scen], fontsize=9)
        ax.grid(True, which="both", lw=0.3)
    axes[0, 0].legend(fontsize=6, loc="best")
    fig.tight_layout()
    files = _save(fig, out, "plant_check_friction", formats)
    plt.close(fig)
    return files


def report_section(sweep: Sweep) -> Section:
    """Write the plant check's table and figures into ``sweep.out`` and return its section of
    report.md (nothing unless the sweep varies the plant)."""
    frame, jobs, out, formats = sweep.frame, sweep.jobs, Path(sweep.out), sweep.formats
    if not is_plant_check(frame):
        return Section()
    table = plant_check_table(frame)
    ranks = rankings(table)
    md = markdown(table, ranks)
    write_text(out / "plant_check.csv", table.to_csv(index=False, lineterminator="\n"))
    write_text(out / "plant_check.md", "# Plant check: the rankings on a second plant\n\n" + md)
    text = ["", "## Plant check (Euler-Lagrange and MuJoCo)", "", "[plant_check.md](plant_check.md):", "", md]
    fmts = [f for f in formats if f in ("png", "pdf", "svg")] or ["png"]
    for files, alt in (
        (xy_figure(_paths(jobs), out, fmts), "figure-eight paths per plant"),
        (friction_figure(table, out, fmts), "L² against friction per controller"),
    ):
        if files:
            text += ["", f"![{alt}]({files[0].name})", ""]
    return Section(markdown="\n".join(text) + "\n")
