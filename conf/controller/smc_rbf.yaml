# Stand-in for the paper's existing controller [32] (ours): RBF SMC on the integer-order surface S = eta_dot + lam eta, no chi.
_target_: nhmr_exp.model.controllers.smc_rbf.SMCRBF
lam: ${gains.lam}
k1: ${gains.k1}
k2: ${gains.k2}
switching: ${gains.switching}
boundary_layer: ${gains.boundary_layer}
rbf: ${gains.rbf}
