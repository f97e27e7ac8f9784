# Seeded band-limited Gaussian noise only (bounded by clipping).
_target_: nhmr_exp.model.disturbances.Sum
scale: 1.0
parts:
  - _target_: nhmr_exp.model.disturbances.BandLimitedNoise
    std: [3.0, 3.0, 1.5]           # [N, N, N m]
    cutoff_hz: 5.0                 # [Hz]
    clip: 3.0
