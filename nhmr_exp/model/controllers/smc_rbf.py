"""Stand-in for the paper's "existing controller" [32].

Reference [32] of the paper is not available to us.  As a stand-in we use
the same neural sliding mode controller on the classical integer-order
surface ``S = eta_dot + lam eta`` with network input ``y = [eta, eta_dot]``
and without the adaptive compensator: the RBF sliding mode controller that
the paper's introduction describes as the prior art.  Gains are the shared
ones.  This is our choice, not the paper's.
"""

from __future__ import annotations

from nhmr_exp.model.controllers.base import NeuralSlidingModeController


class SMCRBF(NeuralSlidingModeController):
    """Integer-order RBF sliding mode controller (stand-in for [32]); the law is
    :func:`~nhmr_exp.model.controllers.law.law_step` with the integer surface."""

    compensator = False
    n_in = 4
