"""Baseline (ours): integer-order sliding mode control without the network.

``S = eta_dot + lam eta`` and ``tau_bar = K1 S + K2 sw(S)`` -- eq. (17) with
``W_hat^T xi = 0`` and ``chi = 0``.  Same shared gains (lam, K1, K2,
switching) as the RBF variants; it shows what the network adds.
"""

from __future__ import annotations

from nhmr_exp.model.controllers.base import NeuralSlidingModeController


class SMC(NeuralSlidingModeController):
    """Sliding mode controller ``K1 S + K2 sw(S)`` on the integer surface (no network, no chi).

    Parameters
    ----------
    lam, k1, k2, switching, boundary_layer
        As in :class:`~nhmr_exp.model.controllers.base.NeuralSlidingModeController`.
    """

    compensator = False
    network = False
    n_in = 4

    def __init__(
        self, *, lam=(2.0, 2.0), k1=(20.0, 20.0), k2=(0.5, 0.5), switching: str = "sign", boundary_layer: float = 0.05
    ) -> None:
        super().__init__(lam=lam, k1=k1, k2=k2, switching=switching, boundary_layer=boundary_layer)
