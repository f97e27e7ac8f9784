# Hydra's own BasicSweeper, unchanged (every job composed from scratch, twice): for comparisons.
_target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
max_batch_size: null
params: null
