# Planar circle (for guidance=kinematic; robot=vomega): centre (cx, cy), radius R, rate omega; starts at the origin heading +x.
_target_: nhmr_exp.model.trajectories.CircleXY
radius: 1.0                # [m]
omega: 0.5                 # [rad/s] (> 0 counter-clockwise): speed R |omega| = 0.5 m/s
cx: 0.0                    # [m]
cy: 1.0                    # [m]
phase: -1.5707963267948966 # [rad] polar angle of the start about the centre
