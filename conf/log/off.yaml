# No time-series log (metrics.json only): for large sweeps.
mcap: false
decimation: 1
block_s: 1.0
encoding: cdr
layout: step
compression: zstd
