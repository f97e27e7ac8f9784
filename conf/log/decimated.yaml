# Log every 10th control sample (100 Hz at dt = 1 ms).
mcap: true
decimation: 10
block_s: 1.0
encoding: json
layout: families
compression: zstd
