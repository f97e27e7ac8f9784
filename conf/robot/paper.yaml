# Differential-drive robot of eq. (1) in the paper's reduced coordinates v = [y, theta]; parameters after Fierro & Lewis (ours).
_target_: nhmr_exp.model.robot.make_robot
reduction: y_theta         # y_theta (paper: v = [y, theta], singular at sin(theta) = 0) | v_omega (v = [s, theta])
m: 10.0                    # [kg] total mass
inertia: 5.0               # [kg m^2] moment of inertia about the axle midpoint (the I of M(q) in eq. 1)
r: 0.05                    # [m] wheel radius
b: 0.5                     # [m] half the distance between the wheels
h: 0.1                     # [m] CoM behind the axle midpoint (0 removes the Coriolis coupling)
friction_viscous: 0.01     # [N m s/rad] viscous friction per wheel
friction_coulomb: 0.05     # [N m] Coulomb friction per wheel (tanh-smoothed)
friction_eps: 0.1          # [rad/s] tanh smoothing speed
mass_scale: 1.0            # plant/nominal mismatch: the true m (and every payload change's m) is scaled by this (> 0)
inertia_scale: 1.0         # idem for I
h_scale: 1.0               # idem for h
tau_limit: null            # [N m] wheel torque saturation, applied (> 0); null = none
changes:                   # parameter uncertainty: a payload picked up at t = 10 s (the controllers do not know)
  - {time: 10.0, m: 12.0, inertia: 6.0}
