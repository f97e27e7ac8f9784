"""Window figures of a long run, from its recording: the targets of the bounded adaptation laws.

For each ``run.mcap`` / ``run-<i>.mcap`` under the folders given (a run folder or a sweep), reads
``eta1, eta2, tau_right, tau_left, w_hat_norm, mu_hat`` through :func:`nhmr_exp.recording.read_run`
and prints, beside each target:

* RMS eta1 over 3300-3600 s / RMS over 100-400 s          (target <= 1.25)
* max ||W_hat|| over 2700-3600 s / max over 900-2700 s     (target <= 1.10), the same for mu_hat
* peak |tau| over 3300-3600 s / peak over 100-400 s        (target <= 1.5)
* ``--short``: max mu_hat and ||W_hat|| over 100-120 s / max over 40-100 s (target <= 1.1)

and the per-300-s windows (:func:`nhmr_exp.report.studies.window_stats`).  Nothing here passes or
fails.  Usage::

    .venv/bin/python benchmarks/adaptation_windows.py RUN_DIR [RUN_DIR ...] [--short] [--windows]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pandas as pd

from nhmr_exp.recording import read_run
from nhmr_exp.report.studies import settling_ratios, still_adapting, window_max, window_stats


def _frame(path: Path) -> pd.DataFrame:
    sig = read_run(path).signals()
    n = sig["time"].size
    return pd.DataFrame({k: v for k, v in sig.items() if getattr(v, "ndim", 0) == 1 and v.size == n})


def _label(path: Path) -> str:
    meta = path.parent / "metrics.json"
    name = str(path.parent)
    if meta.is_file():
        m = json.loads(meta.read_text())
        params = dict(m.get("sweep_params") or {})
        for run in m.get("runs") or ():  # a batch: this simulation's own parameters
            if isinstance(run, dict) and run.get("mcap") == path.name:
                params.update(run.get("params") or {})
        name += f" {m.get('controller', '')} {params}"
    return name + ("" if path.name == "run.mcap" else f" {path.name}")


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else math.nan


def ratios(frame: pd.DataFrame, short: bool = False) -> dict[str, float]:
    """The target ratios of one recorded run (NaN where a window is not covered)."""

    def r(col: str, a: tuple[float, float], b: tuple[float, float], how: str = "max") -> float:
        return _ratio(window_max(frame, col, a[0], a[1], how), window_max(frame, col, b[0], b[1], how))

    if short:
        return {
            "mu_hat 100-120/40-100": r("mu_hat", (100, 120.001), (40, 100)),
            "w_hat 100-120/40-100": r("w_hat_norm", (100, 120.001), (40, 100)),
        }
    # the report's own ratios (long_horizon_settling.md): one definition of the windows
    return settling_ratios(frame, float(frame["time"].iloc[-1]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--short", action="store_true", help="the 120-s Cartesian windows instead of the hour's")
    ap.add_argument("--windows", action="store_true", help="also print the per-300-s windows")
    args = ap.parse_args(argv)
    for folder in args.folders:
        for path in sorted(folder.rglob("run*.mcap")):
            frame = _frame(path)
            print(_label(path))
            for k, v in ratios(frame, args.short).items():
                print(f"  {k:32s} {v:8.4f}")
            win = window_stats(frame)
            print(f"  still adapting: {still_adapting(win)}   t_end = {frame['time'].iloc[-1]:.1f} s")
            if args.windows:
                print(win.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
