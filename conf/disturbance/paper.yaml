# Bounded external disturbance T_d = [F_x, F_y, tau_theta] (Assumption 2): sinusoid + step + band-limited noise (ours).
_target_: nhmr_exp.model.disturbances.Sum
scale: 1.0                 # multiplies the whole disturbance (amplitude sweeps)
parts:
  - _target_: nhmr_exp.model.disturbances.Sinusoid
    amplitude: [10.0, 10.0, 4.0]   # [N, N, N m]
    frequency: 1.0                 # [Hz]
    phase: 0.0                     # [rad]
  - _target_: nhmr_exp.model.disturbances.Step
    value: [4.0, 4.0, 2.0]         # [N, N, N m]
    start: 5.0                     # [s]
    stop: .inf                     # [s]
  - _target_: nhmr_exp.model.disturbances.BandLimitedNoise
    std: [3.0, 3.0, 1.5]           # [N, N, N m] standard deviation
    cutoff_hz: 5.0                 # [Hz] 4th-order Butterworth low-pass
    clip: 3.0                      # clipped at +-clip*std (bounded)
