# Planar straight line along `heading` at `speed` whose lateral position jumps by `offset` at `t_step` (robot=vomega).
_target_: nhmr_exp.model.trajectories.LineStep
speed: 0.5                 # [m/s]
offset: 0.2                # [m] step to the left of the heading
t_step: 5.0                # [s]
heading: 0.0               # [rad]
