"""The proposed controller with the adaptive compensator switched off.

The paper's "Delta = 0" row of Table 1: chi = 0 and no phi_hat adaptation;
everything else (surface, network, K1, K2) as in :class:`FOSMCRBF`.
"""

from __future__ import annotations

from nhmr_exp.model.controllers.fosmc_rbf import FOSMCRBF


class FOSMCRBFNoChi(FOSMCRBF):
    """RBF FO-SMC without the adaptive compensator (chi = 0)."""

    compensator = False
