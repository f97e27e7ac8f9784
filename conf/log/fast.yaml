# The cheapest full-rate log: the default layout (CDR, one /step message a step) with uncompressed chunks.
mcap: true                 # write run.mcap
decimation: 1              # keep every n-th control sample (>= 1)
block_s: 1.0               # [s of simulated time] one chunk per block, on disk at once
encoding: cdr              # ROS 2 messages (ros2msg schema, CDR payloads: float64 values bit for bit)
layout: step               # one channel /step (type nhmr_exp/msg/Step) carrying all 36 signals; plot /step.x, /step.tau_right, ...
compression: none          # chunks as they are: ~25 % bigger than zstd, ~20 % less writing time (docs/performance.md)
viz_rate_hz: 50.0           # [Hz] Foxglove 3D channels (/tf, /pose, /reference_pose); 0 = none
