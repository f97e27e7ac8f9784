"""Performance metrics of a run.

``l2.*`` is the L2 norm of eq. (29), one value per component::

    L2[eta_j] = sqrt( 1/(t_f - t_0) int_{t_0}^{t_f} eta_j(t)^2 dt )

(the trapezoidal rule on the control grid).  The other metrics put the L2
values in context: a small L2 bought with an impossible torque is no
result, so the peak wheel torque and the control energy sit beside it.
Keys are stable (they are the column names of the reports).
"""

from __future__ import annotations

import math

import numpy as np


def l2_norm(t: np.ndarray, x: np.ndarray) -> float:
    """L2 norm of eq. (29) of one signal sampled at times ``t``."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.size < 2:
        return float("nan")
    span = t[-1] - t[0]
    return float(math.sqrt(np.trapezoid(x * x, t) / span))


def rms(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(math.sqrt(np.mean(x * x))) if x.size else float("nan")


def total_variation_rate(t: np.ndarray, x: np.ndarray) -> float:
    """Chattering index: total variation of ``x`` per second, sum |dx| / (t_f - t_0)."""
    if np.size(t) < 2:
        return float("nan")
    return float(np.abs(np.diff(x)).sum() / (t[-1] - t[0]))


def compute_metrics(result, *, steady_state_from: float = 10.0) -> dict[str, float]:
    """All metrics of a :class:`~nhmr_exp.model.simulate.SimulationResult`.

    Parameters
    ----------
    result : SimulationResult
    steady_state_from : float
        Start [s] of the window ``[steady_state_from, t_f]`` for the
        ``rms_ss.*`` values (NaN if the run ended before it).

    Returns
    -------
    dict
        ``l2.eta1, l2.eta2, l2.eta_dot1, l2.eta_dot2`` (eq. 29),
        ``rms_ss.eta1, rms_ss.eta2`` (RMS over the steady-state window),
        ``peak.eta1, peak.eta2`` (max |eta_j|),
        ``peak_tau.right, peak_tau.left`` [N m], ``peak_tau`` (max of both),
        ``energy`` (int ||tau||^2 dt [N^2 m^2 s]),
        ``chattering.right, chattering.left`` (total variation of tau per
        second [N m / s]).
    """
    s = result.signals
    t = s["time"]
    out: dict[str, float] = {}
    for name in ("eta1", "eta2", "eta_dot1", "eta_dot2"):
        out[f"l2.{name}"] = l2_norm(t, s[name])
    ss = t >= steady_state_from - 1e-12
    for name in ("eta1", "eta2"):
        out[f"rms_ss.{name}"] = rms(s[name][ss]) if ss.sum() >= 2 else float("nan")
    for name in ("eta1", "eta2"):
        out[f"peak.{name}"] = float(np.max(np.abs(s[name]))) if t.size else float("nan")
    for side in ("right", "left"):
        out[f"peak_tau.{side}"] = float(np.max(np.abs(s[f"tau_{side}"]))) if t.size else float("nan")
    out["peak_tau"] = max(out["peak_tau.right"], out["peak_tau.left"])
    tau2 = s["tau_right"] ** 2 + s["tau_left"] ** 2
    out["energy"] = float(np.trapezoid(tau2, t)) if t.size > 1 else float("nan")
    for side in ("right", "left"):
        out[f"chattering.{side}"] = total_variation_rate(t, s[f"tau_{side}"])
    return out
