# @package _global_
# Long horizon (issue 15 item 3): 200 s, the three variants x the update law of phi_hat / chi (gains.adaptation:
# paper = eq. 20 as printed, deadzone, projection, sigma). Under `paper` the bound mu_hat grows without limit
# and the run is expected to diverge (|sin theta| < sim.sin_min) near t = 169 s: a result, shown as such.
# The report adds long_horizon.md|.csv (status, time of divergence, L2, energy, chattering) and the figures
# long_mu_hat (mu_hat(t)) and long_peak_tau (peak |tau| per 10 s window), from the decimated logs.
defaults:
  - override /controller: fosmc_rbf
  - override /log: decimated       # 100 Hz logs: mu_hat(t) and the torque windows need no more
sim:
  duration: 200.0                  # [s]
  steady_state_from: 100.0         # [s] rms_ss.* over the second half
hydra:
  sweeper:
    params:
      controller: smc_rbf,fosmc_rbf_nochi,fosmc_rbf
      gains.adaptation: paper,deadzone,projection,sigma
