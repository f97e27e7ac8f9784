# The reference reaches the controller as it is, in reduced coordinates (a planar reference: [s_d, theta_d], position errors never corrected).
_target_: nhmr_exp.model.guidance.NoGuidance
