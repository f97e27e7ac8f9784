"""The proposed controller: RBF-network fractional-order sliding mode control.

Sliding surface (7), network input ``y = [eta, eta_dot, D^{alpha+1} eta,
D^{alpha+2} eta]`` (Sec. 3.1), adaptive bound (15), compensator (16),
control law (17), update laws (19)-(20).
"""

from __future__ import annotations

from nhmr_exp.model.controllers.base import FractionalSurfaceMixin, NeuralSlidingModeController


class FOSMCRBF(FractionalSurfaceMixin, NeuralSlidingModeController):
    """Proposed RBF FO-SMC with the adaptive compensator chi (16) on.

    Parameters
    ----------
    alpha : float
        Fractional order, in (0, 1): the surface uses D^{alpha+1}.
    definition : {"ramped", "caputo", "gl"}
        Start-up handling of the GL derivatives (see
        :mod:`nhmr_exp.model.fractional`; default ``ramped``).
    ramp_s : float
        Fade-in time [s] of ``ramped``.
    memory_s : float or None
        Short-memory window [s]; ``None`` = full memory.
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
        **gains,
    ) -> None:
        self._init_fractional(alpha, definition, memory_s, ramp_s)
        super().__init__(**gains)
