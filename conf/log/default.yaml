# Log every run to run.mcap at full rate: one ROS 2 (CDR) message per control step on /step carrying
# every signal (nhmr_exp/msg/Step: one named float64 field per signal, units in the msg comments), plus
# the Foxglove 3D channels /tf, /pose, /reference_pose (50 Hz) and /reference_path (once).
# Why this default: through mcap's public Writer the cost is per message (~7 us), so one message a step
# is the layout that fits the budget: a 20 s run at 1 kHz (20,001 steps, 36 signals) writes in ~0.2 s;
# the same steps as JSON families (7 channels) take ~2.7 s (docs/performance.md).
mcap: true                 # write run.mcap
decimation: 1              # keep every n-th control sample (>= 1)
block_s: 1.0               # [s of simulated time] one chunk per block, on disk at once: a killed run loses at most this much
encoding: cdr              # cdr: ROS 2 (ros2msg + CDR, values bit for bit) | json: JSON-schema channels, human-readable (log=json)
layout: step               # step: one channel /step, every signal in one message | families: /state, /control, ... (7 messages a step)
compression: zstd          # zstd (mcap's default level) | none (~25 % bigger files, ~20 % less writing time)
viz_rate_hz: 50.0           # [Hz] Foxglove 3D channels (/tf, /pose, /reference_pose); 0 = none
