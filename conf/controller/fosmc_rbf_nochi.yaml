# The proposed controller with the adaptive compensator off (chi = 0, no phi_hat): the paper's "Delta = 0" row.
_target_: nhmr_exp.model.controllers.fosmc_rbf_nochi.FOSMCRBFNoChi
alpha: ${gains.alpha}
definition: ${gains.definition}
ramp_s: ${gains.ramp_s}
memory_s: ${gains.memory_s}
lam: ${gains.lam}
k1: ${gains.k1}
k2: ${gains.k2}
switching: ${gains.switching}
boundary_layer: ${gains.boundary_layer}
rbf: ${gains.rbf}
