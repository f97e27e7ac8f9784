# nhmr-exp: one closed-loop run = robot + trajectory + disturbance + controller (+ shared gains) + sim + log.
defaults:
  - schema                 # typed root schema (nhmr_exp/schema.py): a typo in sim/log/initial fails at compose time
  - robot: paper
  - trajectory: sinusoid
  - disturbance: paper
  - gains: paper
  - controller: fosmc_rbf
  - sim: default
  - log: default
  - _self_
  - experiment: null       # override bundles (conf/experiment/*.yaml), applied last

seed: 0                    # seeds the run's only numpy Generator (noise disturbance, measurement noise, random offsets)

initial:
  offset: [0.05, 0.05]     # eta(0) = v_d(0) - v(0)  [m, rad]
  nu0: [0.0, 0.0]          # reduced velocity at t = 0 [m/s, rad/s]: the robot starts at rest
  offset_std: [0.0, 0.0]   # std of a seeded random addition to the offset [m, rad]
  x0: 0.0                  # [m] initial x (not a reduced coordinate)
  y0: 0.0                  # [m] initial y (v_omega only)

measurement:
  std_v: [0.0, 0.0]        # std of noise on the measured v [m, rad]; off by default
  std_nu: [0.0, 0.0]       # std of noise on the measured nu [m/s, rad/s]

hydra:
  run:
    dir: runs/single/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: runs/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
