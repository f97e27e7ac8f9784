"""Digital Butterworth low-pass filter (design and filtering) without :mod:`scipy.signal`.

The band-limited noise disturbance needs one 4th-order Butterworth low-pass per run.
``scipy.signal`` costs ~0.6 s to import on the reference machine -- more than the whole
20 s simulation on the compiled loop -- and every run process and every sweep worker paid
it. This module designs the same filter in closed form and runs it with a compiled biquad
cascade; ``tests/test_filters.py`` checks both against ``scipy.signal.butter`` and
``scipy.signal.sosfilt``.

Design (the textbook bilinear-transform route, the one ``scipy.signal.butter`` takes):

* analog prototype poles ``p_m = -exp(i pi m / (2N))``, ``m = -N+1, -N+3, ..., N-1``
  (unit cut-off, no zeros);
* pre-warped cut-off ``W = 2 fs tan(pi f_c / fs)`` so the digital filter has its -3 dB point
  exactly at ``f_c``; the analog poles become ``W p_m`` and the gain ``W^N``;
* bilinear transform ``z = (2 fs + s) / (2 fs - s)``: poles ``(2fs + W p)/(2fs - W p)``,
  N zeros at ``z = -1``, gain ``W^N / prod(2 fs - W p)`` (real);
* second-order sections: one per conjugate pole pair, numerator ``[1, 2, 1]``, the gain in
  the first section; sections ordered with the poles closest to the unit circle last (as
  ``scipy.signal.zpk2sos`` orders them), an odd order gets a first-order section first.
  For even orders the sections equal scipy's to round-off; for odd orders scipy arranges
  the real pole differently, the filter (and its output) is the same.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["butter_lowpass_sos", "sosfilt"]


def butter_lowpass_sos(order: int, cutoff_hz: float, fs: float) -> np.ndarray:
    """Second-order sections ``(n_sections, 6)`` ``[b0, b1, b2, 1, a1, a2]`` of a digital
    Butterworth low-pass of ``order`` with -3 dB cut-off ``cutoff_hz`` at sampling rate ``fs``.

    Raises
    ------
    ValueError
        If ``order < 1`` or the cut-off is not in ``(0, fs/2)``.
    """
    order = int(order)
    if order < 1:
        raise ValueError(f"order={order!r}: must be >= 1")
    if not (0.0 < cutoff_hz < 0.5 * fs):
        raise ValueError(f"cutoff_hz={cutoff_hz!r}: must be in (0, fs/2 = {0.5 * fs:g}) Hz")
    m = np.arange(-order + 1, order, 2)
    proto = -np.exp(1j * np.pi * m / (2 * order))
    fs2 = 2.0 * fs
    warped = fs2 * math.tan(math.pi * cutoff_hz / fs)
    p = warped * proto
    z_poles = (fs2 + p) / (fs2 - p)
    gain = float(np.real(warped**order / np.prod(fs2 - p)))
    # one representative per conjugate pair (imag > 0), and the real pole of an odd order
    pairs = sorted((zp for zp in z_poles if zp.imag > 1e-14 * abs(zp)), key=abs)
    real = [zp.real for zp in z_poles if abs(zp.imag) <= 1e-14 * abs(zp)]
    sections = []
    for r in real:
        sections.append([1.0, 1.0, 0.0, 1.0, -r, 0.0])
    for zp in pairs:
        sections.append([1.0, 2.0, 1.0, 1.0, -2.0 * zp.real, abs(zp) ** 2])
    sos = np.array(sections, dtype=np.float64)
    sos[0, :3] *= gain
    return sos


def _sosfilt_py(sos, x, out):  # compiled by numba on first use (see sosfilt)
    n_sec = sos.shape[0]
    n, n_col = x.shape
    for c in range(n_col):
        z = np.zeros((n_sec, 2))
        for i in range(n):
            v = x[i, c]
            for s in range(n_sec):
                b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
                y = b0 * v + z[s, 0]  # transposed direct form II, like scipy.signal.sosfilt
                z[s, 0] = b1 * v - a1 * y + z[s, 1]
                z[s, 1] = b2 * v - a2 * y
                v = y
            out[i, c] = v
    return out


_compiled = None


def sosfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Filter ``x`` (1-D, or 2-D along axis 0) through the sections ``sos`` from rest.

    Same recursion as ``scipy.signal.sosfilt`` (transposed direct form II per section).
    """
    global _compiled
    sos = np.ascontiguousarray(sos, dtype=np.float64)
    if sos.ndim != 2 or sos.shape[1] != 6:
        raise ValueError(f"sos must have shape (n_sections, 6), got {sos.shape}")
    if np.any(sos[:, 3] != 1.0):
        raise ValueError("sos sections must be normalised (a0 = 1)")
    x = np.asarray(x, dtype=np.float64)
    one_d = x.ndim == 1
    x2 = np.ascontiguousarray(x[:, None] if one_d else x)
    if x2.ndim != 2:
        raise ValueError(f"x must be 1-D or 2-D, got shape {x.shape}")
    if _compiled is None:
        try:
            from numba import njit
        except ImportError:  # pragma: no cover - numba is a dependency
            _compiled = _sosfilt_py
        else:
            _compiled = njit(cache=True)(_sosfilt_py)
    out = _compiled(sos, x2, np.empty_like(x2))
    return out[:, 0] if one_d else out
