# No time-series log (metrics.json only): for large sweeps.
mcap: false
decimation: 1
block_s: 1.0
encoding: cdr
layout: step
compression: zstd
viz_rate_hz: 50.0           # [Hz] Foxglove 3D channels (/tf, /pose, /reference_pose); 0 = none
