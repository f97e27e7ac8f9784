# @package _global_
# Monte-Carlo robustness of Table 1: seeds (noise realisation, initial offset) x disturbance amplitude x plant mismatch, three variants.
# Full size: 3 variants x 10 seeds x 3 amplitudes x 3^3 mismatch corners = 2430 simulations, as 27 Hydra jobs
# (controller x disturbance.scale x robot.mass_scale) of 90 simulations each (batch: seed x inertia_scale x h_scale),
# so that the two workers of `nhmr-exp sweep -j 2` stay balanced. Reduced size: override the lists, e.g.
# batch.axes.seed=[0,1] hydra.sweeper.params.robot.mass_scale=1.0 (see docs/experiments.md).
# The report adds robustness.md|.csv, ranking.md|.csv and the box / amplitude figures.
defaults:
  - override /controller: fosmc_rbf
  - override /log: "off"         # metrics.json only; log=decimated writes one run-<index>.mcap per simulation
initial:
  offset_std: [0.02, 0.02]       # [m, rad] seeded random addition to eta(0) = [0.05, 0.05]
robot:                           # plant/nominal mismatch: true m, I, h = configured value x scale (payload change too)
  mass_scale: 1.0
  inertia_scale: 1.0
  h_scale: 1.0
batch:                           # in-process, one job: 10 x 3 x 3 = 90 simulations
  axes:
    seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]   # noise realisation of T_d and the random initial offset
    robot.inertia_scale: [0.8, 1.0, 1.2]   # +-20 % inertia about the axle midpoint
    robot.h_scale: [0.8, 1.0, 1.2]         # +-20 % CoM offset h
hydra:
  sweeper:
    params:
      controller: smc_rbf,fosmc_rbf_nochi,fosmc_rbf
      disturbance.scale: 0.5,1.0,2.0      # multiplies the whole disturbance T_d
      robot.mass_scale: 0.8,1.0,1.2       # +-20 % mass
