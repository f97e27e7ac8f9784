"""Grünwald–Letnikov (GL) fractional derivatives (Sec. 5 of the paper).

For an order ``gamma > 0`` and a uniform grid ``t_k = k dt`` starting at
``t_0 = 0``, the GL derivative is

    D^gamma f(t_k) ~= dt^{-gamma} sum_{j=0}^{k} w_j f(t_{k-j}),
    w_0 = 1,  w_j = w_{j-1} (1 - (gamma + 1) / j)                     (GL)

i.e. ``w_j = (-1)^j binom(gamma, j)``.  It is first-order accurate and equals
the Riemann–Liouville derivative in the limit.  Applied to a signal with
``f(0) != 0`` (or ``f'(0) != 0``) it contains the start-up terms
``f^{(i)}(0) t^{i-gamma} / Gamma(i + 1 - gamma)``, which are huge near
``t = 0`` for ``gamma = alpha + 1`` and ``alpha + 2``.

Three start-up treatments (``definition``):

``"gl"``
    The paper's plain GL (= Riemann–Liouville): singular start-up terms.
``"caputo"``
    GL applied to ``f(t) - sum_{i<n} f^{(i)}(0) t^i / i!`` with
    ``n = ceil(gamma)`` (or fewer terms if fewer initial derivatives are
    known): the Caputo derivative.  No start-up singularity, but the removed
    polynomial is remembered for ever: on the sliding surface (7) the error
    then decays only like ``eta_dot(0) t^{-alpha} / (lambda Gamma(1 - alpha))``
    (Laplace: ``eta(s) ~ s^{alpha-1} eta_dot(0) / lambda`` as ``s -> 0``).
``"ramped"`` (default of the controllers)
    GL of ``rho(t) f(t)`` where ``rho`` is a quintic fade-in from 0 to 1 over
    ``ramp_s`` seconds (``rho, rho', rho''`` vanish at 0).  No start-up
    singularity, and from ``ramp_s`` on the derivative is that of ``f``
    itself up to a memory term that decays like ``t^{-gamma-1}``.  This is
    our choice; see docs/paper-notes.md for the measured comparison.

Memory: "full" memory keeps every sample (O(k) work at step k).  A
short-memory window of ``memory_s`` seconds keeps the last ``L + 1``
samples, ``L = round(memory_s / dt)``; its truncation error is bounded by
:func:`short_memory_bound`.

Numerical warning: the weights sum to ``sum_j |w_j| <= 2^gamma``-ish and the
prefactor is ``dt^{-gamma}``, so an error ``e`` in one sample moves the
derivative by up to ``|e| sum_j |w_j| dt^{-gamma}`` (about 1.8e8 |e| for
``gamma = 2.5`` at ``dt = 1 ms``): the derivative of order ``alpha + 2`` of a
noisy signal is meaningless.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

DEFINITIONS = ("caputo", "gl", "ramped")


def smooth_ramp(t, ramp_s: float):
    """Quintic fade-in rho(t) = 6x^5 - 15x^4 + 10x^3, x = clip(t / ramp_s, 0, 1):
    rho, rho' and rho'' vanish at t = 0 and rho = 1 from ramp_s on."""
    x = np.clip(np.asarray(t, dtype=float) / ramp_s, 0.0, 1.0)
    return x**3 * (10.0 + x * (-15.0 + 6.0 * x))


def gl_weights(order: float, n: int) -> np.ndarray:
    """First ``n`` GL weights ``w_j = (-1)^j binom(order, j)`` by the recursion
    ``w_0 = 1, w_j = w_{j-1} (1 - (order + 1) / j)``.

    Parameters
    ----------
    order : float
        Derivative order gamma (any real; 0 gives [1, 0, 0, ...]).
    n : int
        Number of weights (>= 1).

    Returns
    -------
    ndarray, shape (n,)
    """
    if n < 1:
        raise ValueError(f"n={n!r}: must be >= 1")
    j = np.arange(1, n, dtype=float)
    w = np.empty(n)
    w[0] = 1.0
    if n > 1:
        w[1:] = np.cumprod(1.0 - (order + 1.0) / j)
    return w


def taylor_degree(order: float, n_known: int | None = None) -> int:
    """Number of Taylor terms removed by the Caputo-type correction:
    ``ceil(order)`` capped by the number of known initial derivatives."""
    n = max(int(math.ceil(order - 1e-12)), 0)
    return n if n_known is None else min(n, n_known)


def _initial_derivatives(values: np.ndarray, dt: float, n: int) -> list[np.ndarray]:
    """One-sided finite-difference estimates of f(0), f'(0), f''(0) (second order)."""
    v = values
    out = [v[0]]
    if n > 1:
        out.append((-3.0 * v[0] + 4.0 * v[1] - v[2]) / (2.0 * dt))
    if n > 2:
        out.append((2.0 * v[0] - 5.0 * v[1] + 4.0 * v[2] - v[3]) / dt**2)
    if n > 3:
        raise ValueError("initial derivatives beyond the second are not estimated; pass `initial`")
    return out


def _taylor(initial: Sequence, t: np.ndarray, n: int, shape_tail: tuple) -> np.ndarray:
    poly = np.zeros((t.size,) + shape_tail)
    for i in range(n):
        c = np.asarray(initial[i], dtype=float)
        poly += np.multiply.outer(t**i / math.factorial(i), c) if shape_tail else t**i / math.factorial(i) * c
    return poly


def gl_derivative(
    values: np.ndarray,
    order: float,
    dt: float,
    *,
    definition: str = "gl",
    initial: Sequence | None = None,
    method: str = "direct",
    ramp_s: float = 0.5,
) -> np.ndarray:
    """Offline GL derivative of uniformly sampled data (causal, zero-padded).

    Parameters
    ----------
    values : ndarray, shape (n,) or (n, m)
        Samples ``f(t_k)``, ``t_k = k dt`` (columns are independent signals).
    order : float
        Derivative order gamma > 0.
    dt : float
        Sample period [s].
    definition : {"gl", "caputo", "ramped"}
        Plain GL, GL of the signal minus its Taylor polynomial at t0, or GL
        of the signal faded in over ``ramp_s``.
    initial : sequence, optional
        ``[f(0), f'(0), ...]`` for ``definition="caputo"``; by default
        estimated from the first samples (exact for polynomials of degree
        <= 2 only).  Fewer terms than ``ceil(order)`` remove fewer start-up
        terms.
    method : {"direct", "fft"}
        Direct causal convolution (exact to round-off, O(n^2)) or FFT
        convolution (O(n log n), zero-padded so it is *not* circular).

    Returns
    -------
    ndarray, same shape as ``values``
    """
    f = np.asarray(values, dtype=float)
    if definition not in DEFINITIONS:
        raise ValueError(f"definition={definition!r}: must be one of {', '.join(DEFINITIONS)}")
    if not (dt > 0):
        raise ValueError(f"dt={dt!r}: must be > 0")
    n = f.shape[0]
    t = np.arange(n) * dt
    if definition == "caputo":
        if initial is None:
            nd = taylor_degree(order)
            initial = _initial_derivatives(f, dt, nd)
        nd = taylor_degree(order, len(initial))
        f = f - _taylor(initial, t, nd, f.shape[1:])
    elif definition == "ramped":
        rho = smooth_ramp(t, ramp_s)
        f = f * (rho if f.ndim == 1 else rho[:, None])
    w = gl_weights(order, n)
    scale = dt ** (-order)
    if f.ndim == 1:
        cols = [f]
    else:
        cols = [f[:, i] for i in range(f.shape[1])]
    out = []
    for col in cols:
        if method == "direct":
            out.append(np.convolve(w, col)[:n])
        elif method == "fft":
            from scipy.signal import fftconvolve

            out.append(fftconvolve(w, col)[:n])
        else:
            raise ValueError(f"method={method!r}: must be 'direct' or 'fft'")
    res = np.stack(out, axis=-1) if f.ndim > 1 else out[0]
    return scale * res


def short_memory_bound(order: float, dt: float, memory_s: float, f_max: float, t: float) -> float:
    """Rigorous bound of the short-memory truncation error at time ``t``.

    ``|error| <= f_max dt^{-gamma} sum_{j=L+1}^{k} |w_j|`` with
    ``L = round(memory_s / dt)``, ``k = round(t / dt)`` and ``f_max`` a bound
    of ``|f|`` (of the Taylor-corrected signal for ``caputo``) on
    ``[0, t - memory_s]``.  For large L this tends to Podlubny's
    ``f_max memory_s^{-gamma} / |Gamma(1 - gamma)|``.
    """
    L = int(round(memory_s / dt))
    k = int(round(t / dt))
    if k <= L:
        return 0.0
    w = gl_weights(order, k + 1)
    return float(f_max * dt ** (-order) * np.abs(w[L + 1 :]).sum())


class GLDerivative:
    """Online GL derivative of a vector signal, one sample per control period.

    Parameters
    ----------
    order : float
        Derivative order gamma > 0.
    dt : float
        Sample period [s].
    n_max : int
        Maximum number of samples that will be pushed (preallocation).
    width : int
        Number of signal components.
    definition : {"caputo", "gl", "ramped"}
    initial : sequence of array_like, optional
        ``[f(0), f'(0), ...]`` for ``caputo``; required there.
    ramp_s : float
        Fade-in time [s] of ``ramped``.
    memory_s : float, optional
        Short-memory window [s]; ``None`` keeps the full history.

    Notes
    -----
    ``push(f_k)`` returns ``D^gamma f(t_k)`` using samples ``f_0 .. f_k``.
    The history is stored once; the weights are stored reversed so that the
    sum is one contiguous dot product.
    """

    def __init__(
        self,
        *,
        order: float,
        dt: float,
        n_max: int,
        width: int = 2,
        definition: str = "caputo",
        initial: Sequence | None = None,
        memory_s: float | None = None,
        ramp_s: float = 0.5,
        method: str = "direct",
        block: int = 128,
    ) -> None:
        if method not in ("direct", "fft"):
            raise ValueError(f"method={method!r}: must be 'direct' or 'fft'")
        if definition not in DEFINITIONS:
            raise ValueError(f"definition={definition!r}: must be one of {', '.join(DEFINITIONS)}")
        if not (order > 0):
            raise ValueError(f"order={order!r}: must be > 0")
        self.order = float(order)
        self.dt = float(dt)
        self.n_max = int(n_max)
        self.definition = definition
        if memory_s is None:
            self.L = self.n_max
        else:
            self.L = int(round(memory_s / dt))
            if self.L < 1:
                raise ValueError(f"memory_s={memory_s!r}: shorter than one step dt={dt}")
        self.window = min(self.L + 1, self.n_max)
        w = gl_weights(self.order, self.window)
        self._w_rev = w[::-1].copy()
        self._scale = self.dt ** (-self.order)
        self.method = method
        self._far = None
        if method == "fft":
            self._far = FarField(w[None, :], n_max=self.n_max, width=width, block=block)
            self._B = self._far.block
            self._w_near_rev = w[: self._B][::-1].copy()
        self._hist = np.zeros((self.n_max, width))
        self._k = 0
        self._poly: list[np.ndarray] = []
        self._ramp = None
        if definition == "ramped":
            if not (ramp_s > 0):
                raise ValueError(f"ramp_s={ramp_s!r}: must be > 0")
            self._ramp = smooth_ramp(np.arange(self.n_max) * self.dt, ramp_s)
        if definition == "caputo":
            if initial is None:
                raise ValueError("definition='caputo' needs the initial derivatives `initial`")
            nd = taylor_degree(self.order, len(initial))
            self._poly = [np.asarray(initial[i], dtype=float) / math.factorial(i) for i in range(nd)]

    def push(self, f: np.ndarray) -> np.ndarray:
        """Append sample ``f(t_k)`` and return ``D^gamma f(t_k)``, shape (width,)."""
        k = self._k
        if k >= self.n_max:
            raise IndexError(f"GLDerivative: more than n_max={self.n_max} samples pushed")
        row = self._hist[k]
        row[:] = f
        if self._ramp is not None:
            row *= self._ramp[k]
        if self._poly:
            t = k * self.dt
            tp = 1.0
            for c in self._poly:
                row -= c * tp
                tp *= t
        self._k = k + 1
        if self._far is not None:
            if k and k % self._B == 0:
                self._far.block_done(self._hist, k)
            m = min(k + 1, self._B, self.window)
            near = self._w_near_rev[self._w_near_rev.size - m :] @ self._hist[k + 1 - m : k + 1]
            return self._scale * (near + self._far.acc[0, k])
        m = min(k + 1, self.window)
        return self._scale * (self._w_rev[self.window - m :] @ self._hist[k + 1 - m : k + 1])


class FarField:
    """Exact far-history part of online GL sums by blocked FFT convolution.

    The online sum ``y_k = sum_{j=0}^{k} w_j f_{k-j}`` is split by lag: lags
    ``j < B`` are summed directly by the caller at every step; lags
    ``B 2^{s-1} <= j < B 2^s`` (segment ``s = 1, 2, ...``) are handled in
    input blocks of ``P_s = B 2^{s-1}`` samples.  When a block of segment
    ``s`` is complete (at a multiple of ``P_s``), its convolution with the
    segment's weights is computed by one zero-padded FFT of length
    ``2 P_s`` and added to the accumulator ``acc`` for every future output it
    touches; because the segment's first lag equals its block size, those
    outputs all lie in the future.  Every (sample, lag) pair is counted
    exactly once, so nothing is truncated: the result equals the direct sum
    up to FFT round-off (~1e-15 of the sum of |terms|).

    Cost: each segment does O(n log P_s) work over a run of n samples and
    there are log2(n / B) segments, i.e. O(n log^2 n) in all, against
    O(n^2) for the direct sum.

    Parameters
    ----------
    weights : ndarray, shape (n_orders, n_w)
        GL weights of each order (unscaled: the caller multiplies the sum by
        dt^-gamma); lags beyond ``n_w`` are zero (short memory).
    n_max : int
        Number of samples of the run.
    width : int
        Signal components.
    block : int
        B, the number of lags summed directly (a power of two is best).
    """

    def __init__(self, weights: np.ndarray, *, n_max: int, width: int = 2, block: int = 128) -> None:
        w = np.atleast_2d(np.asarray(weights, dtype=float))
        self.n_orders, n_w = w.shape
        self.block = int(block)
        if self.block < 1:
            raise ValueError(f"block={block!r}: must be >= 1")
        self.n_max = int(n_max)
        self.acc = np.zeros((self.n_orders, self.n_max, width))
        self.segments: list[tuple[int, int, int, np.ndarray]] = []  # (P, L, nfft, W_f)
        P = self.block
        while P < min(n_w, self.n_max):
            L = P
            seg = w[:, L : min(L + P, n_w)]
            nfft = 2 * P
            self.segments.append((P, L, nfft, np.fft.rfft(seg, nfft, axis=1)))
            P *= 2

    def block_done(self, hist: np.ndarray, k_end: int) -> None:
        """Samples ``hist[:k_end]`` are final (``k_end`` a multiple of the block):
        add the contributions of every segment block that ends at ``k_end``."""
        for P, L, nfft, Wf in self.segments:
            if k_end % P:
                break  # P doubles: later segments cannot end here either
            m0 = k_end - P
            start = m0 + L
            if start >= self.n_max:
                break  # later segments start even later
            X = np.fft.rfft(hist[m0:k_end], nfft, axis=0)  # (nfft/2+1, width)
            y = np.fft.irfft(Wf[:, :, None] * X[None], nfft, axis=1)  # (n_orders, nfft, width)
            stop = min(start + 2 * P - 1, self.n_max)
            self.acc[:, start:stop] += y[:, : stop - start]
