# A single sinusoidal disturbance T_d = amplitude sin(2 pi f t + phase).
_target_: nhmr_exp.model.disturbances.Sum
scale: 1.0
parts:
  - _target_: nhmr_exp.model.disturbances.Sinusoid
    amplitude: [10.0, 10.0, 4.0]   # [N, N, N m]
    frequency: 1.0                 # [Hz]
    phase: 0.0                     # [rad]
