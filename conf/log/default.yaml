# Log every run to run.mcap (JSON-schema channels, Foxglove-readable) at full rate.
mcap: true                 # write run.mcap
decimation: 1              # keep every n-th control sample (>= 1)
block_s: 1.0               # [s of simulated time] flushed to disk per block: a killed run loses at most this much
encoding: json             # json: JSON-schema channels | cdr: ROS 2 (ros2msg + CDR) channels, ~5x cheaper to write; both open in Foxglove
layout: families           # families: one channel per signal family (/state, /control, ...) | step: one channel /step, every signal of a step in one message
compression: zstd          # zstd | none (chunks as they are: with cdr + step 12 % bigger, and ~40-50 % of the writing time saved)
