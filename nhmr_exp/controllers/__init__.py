"""Controllers, one module per control law (chosen by ``_target_`` alone)."""

from nhmr_exp.controllers.base import NeuralSlidingModeController
from nhmr_exp.controllers.fosmc_rbf import FOSMCRBF
from nhmr_exp.controllers.fosmc_rbf_nochi import FOSMCRBFNoChi
from nhmr_exp.controllers.smc_rbf import SMCRBF

__all__ = ["NeuralSlidingModeController", "FOSMCRBF", "FOSMCRBFNoChi", "SMCRBF"]
