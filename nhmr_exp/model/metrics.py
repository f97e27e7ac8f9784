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
from collections.abc import Mapping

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
        second [N m / s]), ``rms.frac1, rms.frac2`` (RMS of the fractional signals the
        network reads: ||D^{alpha+1} eta||, ||D^{alpha+2} eta|| on the paper surface, ||D^{alpha-1} eta||,
        ||D^{alpha} eta|| on the integral one; 0 for integer surfaces), ``sat_frac`` (fraction of control instants whose wheel torque was
        saturated, ``robot.tau_limit``), on a planar reference the
        :func:`planar_metrics`, and on a plant that slips the :func:`slip_metrics`.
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
    for fam in ("frac1", "frac2"):  # D^{alpha+1} eta, D^{alpha+2} eta: what measurement error becomes
        if f"{fam}_1" in s:
            out[f"rms.{fam}"] = rms(np.hypot(s[f"{fam}_1"], s[f"{fam}_2"]))
    ratio = int(result.info.get("control_ratio", 1)) if hasattr(result, "info") else 1
    if "saturated" in s:
        sat = np.asarray(s["saturated"])[::ratio]  # one sample per control instant
        out["sat_frac"] = float(sat.mean()) if sat.size else float("nan")
    if getattr(result, "info", {}).get("planar"):
        out.update(planar_metrics(result))
    out.update(slip_metrics(result))
    return out


#: slip signal -> metric stem (only for a plant that declares the signal, ``info["plant_signals"]``)
SLIP_METRICS = {"slip_lat": "slip.lat", "slip_right": "slip.right", "slip_left": "slip.left"}


def slip_metrics(result) -> dict[str, float]:
    """``slip.lat_rms, slip.lat_peak`` (body-frame lateral velocity of the axle midpoint, the
    violation of constraint 2) and ``slip.right_rms, slip.left_rms`` (longitudinal slip speed
    of each wheel) [m/s], for a plant that writes them (MuJoCo); and the plant's settings
    (:meth:`~nhmr_exp.model.plants.Plant.settings`) as ``plant.<key>`` (e.g. ``plant.friction``)."""
    s = result.signals
    declared = getattr(result, "info", {}).get("plant_signals", ())
    out: dict[str, float] = {}
    for name, stem in SLIP_METRICS.items():
        if name in declared and name in s:
            out[f"{stem}_rms"] = rms(s[name])
            if name == "slip_lat":
                out[f"{stem}_peak"] = float(np.max(np.abs(s[name]))) if s[name].size else float("nan")
    for key, value in getattr(result, "info", {}).get("plant_settings", {}).items():
        out[f"plant.{key}"] = float(value)  # the plant's settings, so that a report groups by them
    return out


def planar_errors(result) -> dict[str, np.ndarray]:
    """Position and heading errors of a run on a planar reference, in the frame of the
    reference (tangent, left normal)::

        e_lon = cos(theta_d) (x_d - x) + sin(theta_d) (y_d - y)      [m]
        e_lat = -sin(theta_d) (x_d - x) + cos(theta_d) (y_d - y)     [m]
        e_pos = |p_d - p| = sqrt(e_lon^2 + e_lat^2)                  [m]
        e_head = theta_d - theta wrapped to (-pi, pi]                [rad]
    """
    s = result.signals
    dx, dy = s["x_ref"] - s["x"], s["y_ref"] - s["y"]
    c, sn = np.cos(s["theta_ref"]), np.sin(s["theta_ref"])
    dth = s["theta_ref"] - s["theta"]
    return {
        "pos": np.hypot(dx, dy),
        "longitudinal": c * dx + sn * dy,
        "lateral": -sn * dx + c * dy,
        "heading": np.arctan2(np.sin(dth), np.cos(dth)),
    }


def planar_metrics(result) -> dict[str, float]:
    """``l2.pos, l2.lateral, l2.longitudinal, l2.heading`` (eq. 29 applied to the errors of
    :func:`planar_errors`; ``l2.pos^2 = l2.lateral^2 + l2.longitudinal^2``), ``peak.pos`` [m]
    (max |p_d - p|), ``final.pos`` [m] (|p_d - p| at the end)."""
    t = result.signals["time"]
    e = planar_errors(result)
    out = {f"l2.{k}": l2_norm(t, v) for k, v in e.items()}
    out["peak.pos"] = float(np.max(e["pos"])) if t.size else float("nan")
    out["final.pos"] = float(e["pos"][-1]) if t.size else float("nan")
    return out


def planar_path(result, n_max: int = 400) -> dict[str, list[float]]:
    """The robot's and the reference's x-y path, decimated to at most ``n_max + 1`` points
    (the last one kept): ``{"t", "x", "y", "x_ref", "y_ref"}`` as lists [s, m] (for the report's
    x-y figure without a recording)."""
    s = result.signals
    n = s["time"].size
    step = max(1, -(-n // n_max))
    idx = np.unique(np.append(np.arange(0, n, step), n - 1)) if n else np.arange(0)
    return {
        k: [float(v) for v in s[name][idx]]
        for k, name in (("t", "time"), ("x", "x"), ("y", "y"), ("x_ref", "x_ref"), ("y_ref", "y_ref"))
    }


def objective(record: Mapping, *, energy_weight: float | None = None) -> float:
    """Scalar returned to Hydra sweepers (minimised).

    For one simulation with status ``completed``::

        J = L2[eta1] + L2[eta2] + w * E,   E = int_0^tf ||tau(t)||^2 dt

    with the L2 norms of eq. (29) [m, rad] and the control energy ``metrics.energy``
    [N^2 m^2 s] (``model.metrics.compute_metrics``); ``inf`` unless the run completed. For a
    batch: the mean of ``J`` over its simulations (``inf`` unless every one completed).

    Parameters
    ----------
    record : Mapping
        A job's metrics record (the content of its ``metrics.json``).
    energy_weight : float, optional
        ``w`` >= 0 [cost per N^2 m^2 s]. ``None`` (default): the job's own
        ``objective.energy_weight=<w>`` override, as kept in ``record["overrides"]``, else 0, so
        the default objective is ``L2[eta1] + L2[eta2]`` and a report recomputes the cost a
        sweeper was given from the job folder alone.

    Returns
    -------
    float
        ``J`` (``inf`` for a run or batch that did not complete).
    """
    key = "objective.energy_weight"
    if energy_weight is None:  # the last `objective.energy_weight=<w>` the job was given, else 0
        energy_weight = 0.0
        for o in record.get("overrides") or ():
            k, sep, val = str(o).partition("=")
            if sep and k.lstrip("+") == key:
                energy_weight = float(val)
    w = float(energy_weight)
    if not (math.isfinite(w) and w >= 0.0):
        raise ValueError(f"{key}={w!r}: must be a finite number >= 0")
    if record.get("status") == "completed" and record.get("runs"):
        vals = [objective(r, energy_weight=w) for r in record["runs"]]
        return float(sum(vals) / len(vals))
    m = record.get("metrics") or {}
    if record.get("status") != "completed" or "l2.eta1" not in m:
        return float("inf")
    cost = float(m["l2.eta1"] + m["l2.eta2"])
    if w > 0.0:
        cost += w * float(m.get("energy", float("nan")))
    return cost if not math.isnan(cost) else float("inf")
