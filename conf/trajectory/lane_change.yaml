# Planar lane change: along +x at `speed`, a quintic lateral step of `width` over `duration` from `t_start` (robot=vomega).
_target_: nhmr_exp.model.trajectories.LaneChange
speed: 0.5                 # [m/s]
width: 1.0                 # [m] lateral displacement (to the left)
t_start: 4.0               # [s]
duration: 4.0              # [s] of the manoeuvre
