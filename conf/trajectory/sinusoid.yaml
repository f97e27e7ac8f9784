# Paper-style reference in v = [y, theta]: y_d = y0 + a_y sin(w_y t), theta_d = theta0 + a_theta sin(w_theta t) (ours).
_target_: nhmr_exp.model.trajectories.SinusoidYTheta
y0: 0.0                    # [m]
a_y: 1.0                   # [m]
w_y: 0.2                   # [rad/s]
phi_y: 0.0                 # [rad]
theta0: 1.5707963267948966 # [rad] pi/2: heading along +y, far from the y_theta singularity
a_theta: 0.4               # [rad] keeps |sin theta_d| >= cos(0.4) = 0.92
w_theta: 0.2               # [rad/s]
phi_theta: 0.0             # [rad]
