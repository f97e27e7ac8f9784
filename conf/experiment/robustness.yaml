# @package _global_
# Monte-Carlo robustness of Table 1: seeds (noise realisation, initial offset) x disturbance amplitude x plant mismatch, three variants.
# Full size: 3 variants x 10 seeds x 3 amplitudes x 3^3 mismatch corners = 2430 runs (see docs/experiments.md for
# the reduced size used on a laptop). The report adds robustness.md|.csv, ranking.md|.csv and the box / amplitude figures.
defaults:
  - override /controller: fosmc_rbf
  - override /log: "off"         # metrics.json only; add log=decimated to keep (decimated) MCAP logs
initial:
  offset_std: [0.02, 0.02]       # [m, rad] seeded random addition to eta(0) = [0.05, 0.05]
robot:                           # plant/nominal mismatch: true m, I, h = configured value x scale (payload change too)
  mass_scale: 1.0
  inertia_scale: 1.0
  h_scale: 1.0
hydra:
  sweeper:
    params:
      controller: smc_rbf,fosmc_rbf_nochi,fosmc_rbf
      seed: range(0,10)                   # noise realisation of T_d and the random initial offset
      disturbance.scale: 0.5,1.0,2.0      # multiplies the whole disturbance T_d
      robot.mass_scale: 0.8,1.0,1.2       # +-20 % mass
      robot.inertia_scale: 0.8,1.0,1.2    # +-20 % inertia about the axle midpoint
      robot.h_scale: 0.8,1.0,1.2          # +-20 % CoM offset h
