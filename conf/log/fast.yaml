# Log every run at full rate at the lowest cost: one ROS 2 (CDR) message per control step, uncompressed chunks.
mcap: true                 # write run.mcap
decimation: 1              # keep every n-th control sample (>= 1)
block_s: 1.0               # [s of simulated time] flushed to disk per block
encoding: cdr              # ROS 2 messages (ros2msg schema, CDR payloads: float64 values bit for bit)
layout: step               # one channel /step (type nhmr_exp/msg/Step) carrying all 36 signals; plot /step.x, /step.tau_right, ...
compression: none          # float64 payloads shrink 12 % with zstd, which would take ~40-50 % of the writing time
