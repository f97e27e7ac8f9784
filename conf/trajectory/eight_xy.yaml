# Planar figure-eight, lemniscate of Gerono x = a sin(w t), y = (a/2) sin(2 w t) (for guidance=kinematic; robot=vomega).
_target_: nhmr_exp.model.trajectories.LemniscateXY
a: 1.5                     # [m] half width
omega: 0.3                 # [rad/s] one lap every 2 pi / omega = 20.9 s
