# @package _global_
# Implementation limits: control rate x encoder quantization x torque saturation x computation delay for every
# controller, on the figure-eight with the kinematic guidance. 7 controllers x 3 control periods = 21 jobs,
# each a batch of 3 encoders x 2 limits x 3 delays = 18 simulations (378 in all). The report adds
# implementation.md|.csv.
defaults:
  - override /robot: vomega
  - override /guidance: kinematic
  - override /trajectory: eight_xy
  - override /controller: fosmc_rbf
  - override /log: "off"
gains:
  adaptation: sigma              # the law recommended for long runs (docs/controllers.md): bounds W_hat, phi_hat, chi
sim:
  duration: 30.0                 # [s]
  dt: 1.0e-3                     # [s] plant step (the control period is a multiple of it)
initial:
  y0: 0.05                       # [m]
batch:
  axes:
    measurement.encoder_cpr: [0, 4096, 1024]   # ideal sensors, 4096 and 1024 counts per wheel revolution
    robot.tau_limit: [null, 1.0]               # no saturation, |tau| <= 1 N m per wheel
    sim.control_delay: [0, 1, 2]               # computation delay [control periods]
hydra:
  sweeper:
    params:
      controller: smc_rbf,fosmc_rbf_nochi,fosmc_rbf,fosmc_rbf_hw,smc,ctc_pd,fierro_lewis
      sim.control_dt: 1.0e-3,5.0e-3,2.0e-2     # 1 kHz, 200 Hz, 50 Hz
