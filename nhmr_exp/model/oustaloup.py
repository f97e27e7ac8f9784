"""A band-limited fractional operator: Oustaloup's recursive approximation of ``s^gamma``.

Oustaloup, Levron, Mathieu & Nanot, "Frequency-band complex noninteger differentiator:
characterization and synthesis", IEEE Trans. Circuits Syst. I 47(1):25-39, 2000, eq. (10)-(13);
the form of FOMCON's ``oustapp`` (Tepljakov, Petlenkov & Belikov 2011).  On the band
``[w_b, w_h]`` [rad/s], with order N (2N + 1 zeros and poles)::

    G(s) = K prod_{k=-N}^{N} (s + w'_k) / (s + w_k),   K = w_h^gamma
    w'_k = w_b (w_h / w_b)^{(k + N + (1 - gamma) / 2) / (2N + 1)}     (zeros)
    w_k  = w_b (w_h / w_b)^{(k + N + (1 + gamma) / 2) / (2N + 1)}     (poles)

so that ``G(j w) ~ (j w)^gamma`` for ``w_b << w << w_h``: gain ``20 gamma log10(w)`` dB and phase
``gamma 90`` degrees.  Outside the band its gain is flat: ``G(0) = w_b^gamma`` and
``G(inf) = w_h^gamma``.  Unlike a Grünwald-Letnikov sum it therefore does not amplify noise at
the sampling rate by ``h^{-gamma}``, and its state is 2N + 1 numbers instead of a growing history.

Discretised by the bilinear (Tustin) transform at the control period ``T_s``
(``scipy.signal.bilinear_zpk``), then cascaded as second-order sections
(``scipy.signal.zpk2sos``).  The upper edge must stay below the Tustin map's useful range:
``w_h > 2 / T_s`` is clamped to ``2 / T_s`` with a WARNING, as FOMCON does.

:func:`design` builds an :class:`OustaloupFilter`; :func:`sos_step` is the per-step update as a
compiled scalar function (direct form II transposed per section), defined beside the compiled
law that calls it (``gains.definition=oustaloup``); :meth:`OustaloupFilter.lfilter` runs a whole series.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from nhmr_exp.model.controllers.law import njit, sos_step  # the law steps the same sections

log = logging.getLogger(__name__)

__all__ = ["OustaloupFilter", "design", "sos_step", "zpk"]


def _check(gamma: float, wb: float, wh: float, n: int) -> None:
    def num(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    if not (num(gamma) and -1.0 < gamma < 1.0):
        raise ValueError(
            f"gains.oustaloup.gamma={gamma!r}: must lie in (-1, 1) (Oustaloup approximates s^gamma; "
            "integer parts are ordinary derivatives)"
        )
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"gains.oustaloup.order={n!r}: must be an integer >= 1 (2N + 1 poles and zeros)")
    if not (num(wb) and wb > 0):
        raise ValueError(f"gains.oustaloup.w_b={wb!r}: must be > 0 [rad/s]")
    if not (num(wh) and wh > wb):
        raise ValueError(f"gains.oustaloup.w_h={wh!r}: must be > gains.oustaloup.w_b={wb!r} [rad/s]")


def zpk(gamma: float, wb: float, wh: float, n: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The continuous approximation's zeros, poles [rad/s] and gain (module docstring)."""
    _check(gamma, wb, wh, n)
    k = np.arange(-n, n + 1)
    ratio = wh / wb
    zeros = wb * ratio ** ((k + n + 0.5 * (1.0 - gamma)) / (2 * n + 1))
    poles = wb * ratio ** ((k + n + 0.5 * (1.0 + gamma)) / (2 * n + 1))
    return -zeros, -poles, float(wh**gamma)


@dataclass(frozen=True)
class OustaloupFilter:
    """A designed operator: ``gamma``, the band actually used ``[w_b, w_h]`` [rad/s] (``w_h``
    after the clamp), ``order`` N, the period ``dt`` [s], the continuous ``(z, p, k)`` and the
    discrete second-order sections ``sos`` ((n_sections, 6), scipy's layout ``b0 b1 b2 a0 a1
    a2`` with ``a0 = 1``)."""

    gamma: float
    w_b: float
    w_h: float
    order: int
    dt: float
    z: np.ndarray
    p: np.ndarray
    k: float
    sos: np.ndarray

    def state(self) -> np.ndarray:
        """A zero state for :func:`sos_step`, shape (n_sections, 2)."""
        return np.zeros((self.sos.shape[0], 2))

    def lfilter(self, x: np.ndarray) -> np.ndarray:
        """The filter's output for a series ``x`` sampled every ``dt`` from a zero state
        (the same compiled step, run in a loop)."""
        return _run(self.sos, self.state(), np.ascontiguousarray(x, dtype=float))

    def frequency_response(self, w: np.ndarray) -> np.ndarray:
        """The discrete filter's response ``G(e^{j w dt})`` at ``w`` [rad/s]."""
        from scipy.signal import sosfreqz

        return sosfreqz(self.sos, worN=np.asarray(w, dtype=float) * self.dt)[1]


def design(*, gamma: float, w_b: float, w_h: float, order: int, dt: float) -> OustaloupFilter:
    """Oustaloup's approximation of ``s^gamma`` on ``[w_b, w_h]`` [rad/s] with order N =
    ``order``, discretised by Tustin at ``dt`` [s].  ``w_h > 2 / dt`` is clamped to ``2 / dt``
    (WARNING); ``gamma`` in (-1, 1), ``order >= 1``, ``0 < w_b < w_h``, else a one-line
    ``ValueError`` naming the key."""
    from scipy.signal import bilinear_zpk, zpk2sos

    _check(gamma, w_b, w_h, order)
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"sim.control_dt={dt!r}: must be > 0 [s]")
    w_max = 2.0 / dt
    if w_h > w_max:
        log.warning(
            "gains.oustaloup.w_h=%g rad/s is above 2 / T_s = %g rad/s at T_s = %g s: clamped to %g rad/s",
            w_h,
            w_max,
            dt,
            w_max,
        )
        w_h = w_max
        if w_h <= w_b:
            raise ValueError(
                f"gains.oustaloup.w_b={w_b!r}: must be < 2 / T_s = {w_max:g} rad/s (the clamped upper edge)"
            )
    z, p, k = zpk(gamma, w_b, w_h, order)
    zd, pd, kd = bilinear_zpk(z, p, k, fs=1.0 / dt)
    sos = np.ascontiguousarray(zpk2sos(zd, pd, kd, pairing="nearest"))
    return OustaloupFilter(gamma=float(gamma), w_b=float(w_b), w_h=float(w_h), order=int(order), dt=float(dt),
                           z=z, p=p, k=k, sos=sos)  # fmt: skip


@njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def _run(sos, st, x):
    out = np.empty(x.size)
    for j in range(x.size):
        out[j] = sos_step(sos, st, x[j])
    return out
