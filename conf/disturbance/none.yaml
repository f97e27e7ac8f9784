# No external disturbance (T_d = 0).
_target_: nhmr_exp.model.disturbances.NoDisturbance
