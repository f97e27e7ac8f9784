# Lemniscate of Gerono x = a sin(w t), y = (a/2) sin(2 w t) for the v_omega reduction (needs robot=vomega).
_target_: nhmr_exp.model.trajectories.FigureEight
a: 1.5                     # [m]
omega: 0.3                 # [rad/s]
