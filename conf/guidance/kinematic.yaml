# Kanayama et al. 1990 kinematic tracking law on the pose error in the robot frame (needs a planar trajectory and robot=vomega):
# v_c = v_r cos e3 + kx e1,  omega_c = omega_r + v_r (ky e2 + ktheta sin e3); nu_d = [v_c, omega_c] feeds the dynamic controller.
# The values are ours (tuned once for all controllers on the figure-eight, docs/cartesian.md); ktheta = 2 sqrt(ky) (critical damping).
_target_: nhmr_exp.model.guidance.Kanayama
kx: 2.0                    # [1/s] longitudinal gain
ky: 20.0                   # [1/m^2] lateral gain
ktheta: 9.0                # [1/m] heading gain
