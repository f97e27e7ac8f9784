"""Controllers, one module per control law (chosen by ``_target_`` alone)."""

from nhmr_exp.model.controllers.base import CompiledController, NeuralSlidingModeController
from nhmr_exp.model.controllers.ctc_pd import CTCPD
from nhmr_exp.model.controllers.fosmc_rbf import FOSMCRBF
from nhmr_exp.model.controllers.fosmc_rbf_nochi import FOSMCRBFNoChi
from nhmr_exp.model.controllers.smc import SMC
from nhmr_exp.model.controllers.smc_rbf import SMCRBF

__all__ = ["CompiledController", "NeuralSlidingModeController", "CTCPD", "FOSMCRBF", "FOSMCRBFNoChi", "SMC", "SMCRBF"]
