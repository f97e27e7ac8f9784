# Baseline (ours): integer-order sliding mode law without the network, tau_bar = K1 S + K2 sw(S), S = eta_dot + lam eta.
_target_: nhmr_exp.model.controllers.smc.SMC
lam: ${gains.lam}
k1: ${gains.k1}
k2: ${gains.k2}
switching: ${gains.switching}
boundary_layer: ${gains.boundary_layer}
