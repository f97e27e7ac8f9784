"""Radial-basis-function network, eq. (11)-(12) and update law (19).

``xi_i(y) = exp(-||y - c_i||^2 / sigma_i^2)`` for ``i = 1..N``; the output is
``W_hat^T xi(y)`` with ``W_hat`` of shape (N, 2).  The update law (19),
``W_hat_dot = Lambda_w xi(y) S^T`` with ``Lambda_w = gamma_w I``, is
integrated by forward Euler at the control rate.

Centres (shape (N, n_in)) come from one of:

``line``
    N points spaced evenly from ``low`` to ``high`` on the diagonal of the
    input space (``c_i = c_i 1``), the usual choice in the RBF-SMC
    literature; default.
``grid``
    The Cartesian product of per-input level lists (``levels``), N = prod.
``explicit``
    An (N, n_in) list.

Inputs may be divided by ``input_scale`` (scalar or one value per input)
before the Gaussian, so that signals of different size share one width.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np


def make_centres(
    *,
    n_in: int,
    kind: str = "line",
    n_nodes: int = 7,
    low: float = -1.0,
    high: float = 1.0,
    levels: Sequence[Sequence[float]] | None = None,
    explicit: Sequence[Sequence[float]] | None = None,
) -> np.ndarray:
    """Build the (N, n_in) centre matrix (see module docstring)."""
    if kind == "line":
        if int(n_nodes) < 1:
            raise ValueError(f"controller.rbf.n_nodes={n_nodes!r}: must be >= 1")
        if not (math.isfinite(low) and math.isfinite(high) and high >= low):
            raise ValueError(f"controller.rbf.low/high=({low!r}, {high!r}): need finite low <= high")
        c = np.linspace(low, high, int(n_nodes)) if n_nodes > 1 else np.array([(low + high) / 2])
        return np.repeat(c[:, None], n_in, axis=1)
    if kind == "grid":
        if levels is None or len(levels) != n_in or any(len(lv) < 1 for lv in levels):
            raise ValueError(f"controller.rbf.levels: 'grid' centres need {n_in} non-empty level lists, got {levels!r}")
        return np.array(list(itertools.product(*[list(map(float, lv)) for lv in levels])))
    if kind == "explicit":
        arr = np.asarray(explicit, dtype=float) if explicit is not None else np.zeros((0, 0))
        if arr.ndim != 2 or arr.shape[1] != n_in or arr.shape[0] < 1:
            raise ValueError(f"controller.rbf.explicit: need an (N, {n_in}) list with N >= 1, got shape {arr.shape}")
        return arr
    raise ValueError(f"controller.rbf.kind={kind!r}: must be one of line, grid, explicit")


class RBFNetwork:
    """Gaussian RBF layer with adaptive output weights.

    Parameters
    ----------
    centres : ndarray, shape (N, n_in)
    widths : float or ndarray, shape (N,)
        ``sigma_i`` > 0.
    n_out : int
        Output size (2 for the reduced robot model).
    gain : float
        ``gamma_w`` of ``Lambda_w = gamma_w I`` in eq. (19), >= 0.
    input_scale : float or ndarray (n_in,)
        Inputs are divided by it before the Gaussian.
    allow_empty : bool
        Accept N = 0 nodes (a switched-off network, output 0: the ``smc`` baseline).
    """

    def __init__(
        self,
        *,
        centres: np.ndarray,
        widths,
        n_out: int = 2,
        gain: float = 1.0,
        input_scale=1.0,
        allow_empty: bool = False,
    ) -> None:
        self.centres = np.asarray(centres, dtype=float)
        if self.centres.ndim != 2 or self.centres.shape[0] < (0 if allow_empty else 1):
            raise ValueError(f"controller.rbf: need at least one centre, got shape {self.centres.shape}")
        n, n_in = self.centres.shape
        w = np.broadcast_to(np.asarray(widths, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"controller.rbf.width={widths!r}: every width must be > 0")
        if not (math.isfinite(gain) and gain >= 0):
            raise ValueError(f"controller.rbf.gain={gain!r}: must be >= 0")
        sc = np.broadcast_to(np.asarray(input_scale, dtype=float), (n_in,)).copy()
        if not np.all(np.isfinite(sc)) or np.any(sc <= 0):
            raise ValueError(f"controller.rbf.input_scale={input_scale!r}: every scale must be > 0")
        self.inv_sigma2 = 1.0 / w**2
        self.input_scale = sc
        self.gain = float(gain)
        self.n_out = int(n_out)
        self.w_hat = np.zeros((n, self.n_out))

    @property
    def n_nodes(self) -> int:
        return self.centres.shape[0]

    @property
    def n_in(self) -> int:
        return self.centres.shape[1]

    def reset(self) -> None:
        self.w_hat[:] = 0.0

    def features(self, y: np.ndarray) -> np.ndarray:
        """xi(y) of eq. (12), shape (N,), each in (0, 1]."""
        d = y / self.input_scale - self.centres
        return np.exp(-np.einsum("ij,ij->i", d, d) * self.inv_sigma2)

    def output(self, xi: np.ndarray) -> np.ndarray:
        """W_hat^T xi, shape (n_out,)."""
        return xi @ self.w_hat

    def update(self, xi: np.ndarray, s: np.ndarray, dt: float) -> None:
        """One forward-Euler step of eq. (19): ``W_hat += dt gamma_w xi S^T``."""
        self.w_hat += (dt * self.gain) * np.outer(xi, s)
