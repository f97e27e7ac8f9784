# Circle for the v_omega reduction: s_d = R |w| t, theta_d = theta0 + w t (needs robot=vomega).
_target_: nhmr_exp.model.trajectories.Circle
radius: 1.0                # [m]
omega: 0.5                 # [rad/s]
theta0: 0.0                # [rad]
