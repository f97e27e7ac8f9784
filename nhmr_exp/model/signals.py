"""The signals of a simulation, one table: name, unit and description (:data:`SIGNALS`), which
signals come from the controller's logs (:data:`LOG_SIGNALS`), the result object that holds them
(:class:`SimulationResult`) and its frame with units (:func:`signals_frame`).

Everything else derives from it: the result arrays (:func:`allocate_signals`), the MCAP messages'
fields and units (:mod:`nhmr_exp.recording.layout`), ``SimulationResult.to_pandas()``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

#: every signal of a result, in order: name -> (unit, description)
SIGNALS: dict[str, tuple[str, str]] = {
    "time": ("s", "simulation time"),
    "x": ("m", "axle midpoint x"),
    "y": ("m", "axle midpoint y"),
    "theta": ("rad", "heading"),
    "arc": ("m", "signed travelled arc length"),
    "v1": ("m", "reduced position v1 (y or s)"),
    "v2": ("rad", "reduced position v2 (theta)"),
    "nu1": ("m/s", "reduced velocity nu1 = dv1/dt"),
    "nu2": ("rad/s", "reduced velocity nu2 = dv2/dt"),
    "vd1": ("m", "reference v_d1"),
    "vd2": ("rad", "reference v_d2"),
    "vd_dot1": ("m/s", "reference velocity"),
    "vd_dot2": ("rad/s", "reference velocity"),
    "vd_ddot1": ("m/s^2", "reference acceleration"),
    "vd_ddot2": ("rad/s^2", "reference acceleration"),
    "eta1": ("m", "true position tracking error eta = v_d - v (the controller sees it plus sensor noise)"),
    "eta2": ("rad", "position tracking error"),
    "eta_dot1": ("m/s", "velocity tracking error"),
    "eta_dot2": ("rad/s", "velocity tracking error"),
    "s1": ("-", "sliding variable S"),
    "s2": ("-", "sliding variable S"),
    "frac1_1": ("-", "D^{alpha+1} eta_1 (paper surface) or D^{alpha-1} eta_1 (integral surface)"),
    "frac1_2": ("-", "D^{alpha+1} eta_2 (paper surface) or D^{alpha-1} eta_2 (integral surface)"),
    "frac2_1": ("-", "D^{alpha+2} eta_1 (paper surface) or D^{alpha} eta_1 (integral surface)"),
    "frac2_2": ("-", "D^{alpha+2} eta_2 (paper surface) or D^{alpha} eta_2 (integral surface)"),
    "tau_bar1": ("N", "reduced generalised force P^T B tau"),
    "tau_bar2": ("N m", "reduced generalised force"),
    "tau_right": ("N m", "right wheel torque"),
    "tau_left": ("N m", "left wheel torque"),
    "chi1": ("N", "adaptive compensator chi"),
    "chi2": ("N m", "adaptive compensator chi"),
    "w_hat_norm": ("-", "Frobenius norm of W_hat"),
    "mu_hat": ("-", "adaptive bound mu_hat"),
    "delta": ("-", "compensator delta"),
    "dist_x": ("N", "disturbance F_x"),
    "dist_y": ("N", "disturbance F_y"),
    "dist_theta": ("N m", "disturbance torque"),
    "x_ref": ("m", "planar reference x_d (0 for a reference in reduced coordinates)"),
    "y_ref": ("m", "planar reference y_d"),
    "theta_ref": ("rad", "planar reference heading theta_d"),
    "saturated": ("-", "1 while the applied torque is the saturated one (robot.tau_limit), else 0"),
    "slip_lat": ("m/s", "lateral slip: body-frame v_y of the axle midpoint (constraint 2; 0 on the lagrange plant)"),
    "slip_right": ("m/s", "right wheel slip speed u + b theta_dot - r phi_dot_R (0 on the lagrange plant)"),
    "slip_left": ("m/s", "left wheel slip speed u - b theta_dot - r phi_dot_L (0 on the lagrange plant)"),
}


#: the signals only a plant that declares them writes (its ``signals``; zero on another plant, whose
#: log and frame leave them out)
PLANT_SIGNALS: tuple[str, ...] = ("slip_lat", "slip_right", "slip_left")


@dataclass
class SimulationResult:
    """Named arrays of a closed-loop run.

    ``signals`` maps each name of :data:`SIGNALS` to an array of length
    ``n`` (number of recorded control instants).  ``status`` is
    ``"completed"``, ``"diverged"`` or ``"interrupted"``; ``reason`` says why
    a run stopped early and ``t_end`` [s] is the last recorded time.
    """

    signals: dict[str, np.ndarray]
    status: str
    reason: str
    t_end: float
    dt: float
    duration: float
    reduction: str
    controller: str
    info: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def time(self) -> np.ndarray:
        return self.signals["time"]

    def pair(self, stem: str) -> np.ndarray:
        """Stack ``stem1, stem2`` into shape (n, 2), e.g. ``pair("eta")``."""
        return np.stack([self.signals[stem + "1"], self.signals[stem + "2"]], axis=-1)

    @property
    def eta(self) -> np.ndarray:
        return self.pair("eta")

    @property
    def tau(self) -> np.ndarray:
        return np.stack([self.signals["tau_right"], self.signals["tau_left"]], axis=-1)

    def to_pandas(self):
        """The signals as a :class:`pandas.DataFrame` (see :func:`signals_frame`).

        Returns
        -------
        pandas.DataFrame
            Shape (n, number of signals - 1): indexed by ``time`` [s], one float64 column per
            other signal of :data:`SIGNALS` (less the :data:`PLANT_SIGNALS` its plant does not
            write), in its order; ``df.attrs["units"]`` maps every
            column (and ``time``) to its SI unit, e.g. ``"eta1": "m"``.
        """
        declared = set(self.info.get("plant_signals", ()))
        return signals_frame({k: v for k, v in self.signals.items() if k not in PLANT_SIGNALS or k in declared})


def signals_frame(signals: Mapping[str, np.ndarray]):
    """Named signal arrays as a :class:`pandas.DataFrame` indexed by ``time`` [s].

    The one place that gives a result its frame: :meth:`SimulationResult.to_pandas` and
    :func:`nhmr_exp.read_run` (a run read back from its MCAP log) both call it, so a simulation
    and its log give the same columns, index and units.

    Parameters
    ----------
    signals : mapping of str to numpy.ndarray
        ``"time"`` [s] (shape (n,)) and further arrays of shape (n,), e.g.
        :attr:`SimulationResult.signals` or :meth:`nhmr_exp.recording.RunLog.signals`.

    Returns
    -------
    pandas.DataFrame
        Index ``time`` [s]; columns in the order of :data:`SIGNALS`, then any other names in
        the order of ``signals``; ``df.attrs["units"]`` maps
        ``time`` and every column to its unit from :data:`SIGNALS` (``"-"`` for dimensionless,
        ``""`` for a name that table does not define, e.g. a field of a foreign log).
    """
    import pandas as pd

    if "time" not in signals:
        raise ValueError(f"signals: no 'time' array among {', '.join(signals) or 'no signals'}")
    names = [n for n in SIGNALS if n in signals and n != "time"] + [n for n in signals if n not in SIGNALS]
    columns = {name: np.asarray(signals[name]) for name in names}
    frame = pd.DataFrame(columns, index=pd.Index(np.asarray(signals["time"], dtype=float), name="time"))
    frame.attrs["units"] = {name: SIGNALS[name][0] if name in SIGNALS else "" for name in ["time", *columns]}
    return frame


#: signal -> (controller log key, column or None)
LOG_SIGNALS = {
    "s1": ("s", 0),
    "s2": ("s", 1),
    "frac1_1": ("frac1", 0),
    "frac1_2": ("frac1", 1),
    "frac2_1": ("frac2", 0),
    "frac2_2": ("frac2", 1),
    "chi1": ("chi", 0),
    "chi2": ("chi", 1),
    "w_hat_norm": ("w_hat_norm", None),
    "mu_hat": ("mu_hat", None),
    "delta": ("delta", None),
}


#: controller log key -> the field of the compiled law's record (controllers/law.py ``Law``) that writes it
LAW_LOG_FIELDS = {
    "s": "S",
    "frac1": "F1",
    "frac2": "F2",
    "chi": "CHI",
    "w_hat_norm": "WN",
    "mu_hat": "MU",
    "delta": "DEL",
}


def allocate_log(n: int) -> dict[str, np.ndarray]:
    """A controller's per-step logs for ``n`` control instants, one array per log key of
    :data:`LOG_SIGNALS`: (n, 2) for a key with columns, (n,) otherwise (the law writes row k)."""
    widths: dict[str, int] = {}
    for key, col in LOG_SIGNALS.values():
        widths[key] = max(widths.get(key, 0), 0 if col is None else col + 1)
    return {key: np.zeros((n, w)) if w else np.zeros(n) for key, w in widths.items()}


def allocate_signals(controller, t, vd, vdd, vddd, td, *, ratio: int = 1, pr=None) -> dict[str, np.ndarray]:
    """The result arrays of :data:`SIGNALS` for a run on grid ``t``: open-loop signals filled
    in, the controller's own logs (allocated by its ``reset``) shared as views when the
    controller runs every step (``ratio == 1``; else :func:`expand_logs` copies them), the rest
    zero.  ``pr``: the planar reference ((n, 7)) for ``x_ref, y_ref, theta_ref``."""
    n_rec = t.size
    sig = {name: np.zeros(n_rec) for name in SIGNALS}
    sig["time"][:] = t
    sig["vd1"][:], sig["vd2"][:] = vd[:, 0], vd[:, 1]
    sig["vd_dot1"][:], sig["vd_dot2"][:] = vdd[:, 0], vdd[:, 1]
    sig["vd_ddot1"][:], sig["vd_ddot2"][:] = vddd[:, 0], vddd[:, 1]
    sig["dist_x"][:], sig["dist_y"][:], sig["dist_theta"][:] = td[:, 0], td[:, 1], td[:, 2]
    if pr is not None:
        sig["x_ref"][:], sig["y_ref"][:], sig["theta_ref"][:] = pr[:, 0], pr[:, 1], pr[:, 2]
    if ratio == 1:
        log = controller.log
        for name, (key, col) in LOG_SIGNALS.items():
            sig[name] = log[key] if col is None else log[key][:, col]
    return sig


def expand_logs(sig: dict, log: dict, k0: int, k1: int, ratio: int) -> None:
    """Samples ``k0:k1`` of the controller's signals from its logs (one row per control
    instant ``j = k // ratio``: held between instants).  No-op for ``ratio == 1`` (views)."""
    if ratio == 1 or k1 <= k0:
        return
    j = np.arange(k0, k1) // ratio
    for name, (key, col) in LOG_SIGNALS.items():
        src = log[key] if col is None else log[key][:, col]
        sig[name][k0:k1] = src[j]
