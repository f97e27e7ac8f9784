# Log every 10th control sample (100 Hz at dt = 1 ms), in the default layout (CDR, one /step message a sample).
mcap: true
decimation: 10             # keep every n-th control sample (>= 1)
block_s: 1.0               # [s of simulated time] one chunk per block, on disk at once
encoding: cdr              # cdr | json
layout: step               # step | families
compression: zstd          # zstd | none
viz_rate_hz: 50.0           # [Hz] Foxglove 3D channels (/tf, /pose, /reference_pose); 0 = none
