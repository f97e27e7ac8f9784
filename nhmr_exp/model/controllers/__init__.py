"""Controllers, one module per control law (chosen by ``_target_`` alone)."""

from nhmr_exp.model.controllers.base import NeuralSlidingModeController
from nhmr_exp.model.controllers.fosmc_rbf import FOSMCRBF
from nhmr_exp.model.controllers.fosmc_rbf_nochi import FOSMCRBFNoChi
from nhmr_exp.model.controllers.smc_rbf import SMCRBF

__all__ = ["NeuralSlidingModeController", "FOSMCRBF", "FOSMCRBFNoChi", "SMCRBF"]
