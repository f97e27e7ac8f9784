# Human-readable payloads: JSON-schema channels, one per signal family (/state, /reference, /error,
# /sliding, /control, /adaptation, /disturbance), messages {"t": 0.001, "x": 0.25, ...} (null where NaN/inf).
# ~13x dearer to write than the default (a 20 s full-rate run: ~2.7 s instead of ~0.2 s, docs/performance.md):
# decimate (log=json log.decimation=10) for long runs. Foxglove plots both.
mcap: true
decimation: 1              # keep every n-th control sample (>= 1)
block_s: 1.0               # [s of simulated time] one chunk per block, on disk at once
encoding: json             # JSON schema + JSON messages
layout: families           # one channel per signal family
compression: zstd          # zstd | none: JSON text shrinks ~3x with zstd
viz_rate_hz: 50.0           # [Hz] Foxglove 3D channels (/tf, /pose, /reference_pose); 0 = none
