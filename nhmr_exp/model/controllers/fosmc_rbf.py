"""The proposed controller: RBF-network fractional-order sliding mode control.

Sliding surface (7), network input ``y = [eta, eta_dot, D^{alpha+1} eta,
D^{alpha+2} eta]`` (Sec. 3.1), adaptive bound (15), compensator (16),
control law (17), update laws (19)-(20); or, with ``surface="integral"``, the
fractional-integral surface ``S = eta_dot + lam eta + lam2 D^{alpha-1} eta`` and the
input ``[eta, eta_dot, D^{alpha-1} eta, D^{alpha} eta]`` (docs/controllers.md).
"""

from __future__ import annotations

from nhmr_exp.model.controllers.base import FractionalSurfaceMixin, NeuralSlidingModeController


class FOSMCRBF(FractionalSurfaceMixin, NeuralSlidingModeController):
    """Proposed RBF FO-SMC with the adaptive compensator chi (16) on.

    Parameters
    ----------
    alpha : float
        Fractional order, in (0, 1): the surface uses D^{alpha+1}.
    definition : {"ramped", "caputo", "gl", "oustaloup"}
        Start-up handling of the GL derivatives (see
        :mod:`nhmr_exp.model.fractional`; default ``ramped``), or Oustaloup's band-limited
        operator (integral surface only).
    ramp_s : float
        Fade-in time [s] of ``ramped``.
    memory_s : float or None
        Short-memory window [s]; ``None`` = full memory.
    surface : {"paper", "integral"}
        The sliding surface: (7) as printed (default), or the fractional-integral surface.
    lam2 : float or 2 floats
        lambda2 = diag > 0 of the integral surface [1/s^{2-alpha}] (unused by ``paper``).
    oustaloup : mapping
        ``w_b, w_h`` [rad/s] (0 < w_b < w_h; w_h above 2 / control period is clamped with a
        WARNING) and ``order`` N >= 1 of ``definition="oustaloup"``.
    **gains
        See :class:`~nhmr_exp.model.controllers.base.NeuralSlidingModeController`.
    """

    compensator = True

    def __init__(
        self,
        *,
        alpha: float = 0.5,
        definition: str = "ramped",
        memory_s: float | None = None,
        ramp_s: float = 0.5,
        surface: str = "paper",
        lam2=(1.0, 1.0),
        oustaloup=None,
        **gains,
    ) -> None:
        self._init_fractional(alpha, definition, memory_s, ramp_s, surface=surface, lam2=lam2, oustaloup=oustaloup)
        super().__init__(**gains)
