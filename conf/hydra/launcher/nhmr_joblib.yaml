# Parallel jobs on this machine: Hydra's joblib launcher (joblib.Parallel on loky worker processes, the
# same options) whose workers restore Hydra's global state once per sweep instead of before every job
# (hydra_plugins/nhmr_exp, nhmr_exp/sweeping.py). hydra/launcher=joblib
# is Hydra's own.
_target_: hydra_plugins.nhmr_exp.NhmrJoblibLauncher
n_jobs: -1                 # concurrent jobs; -1: one per CPU
backend: null              # always loky (processes), as with Hydra's joblib launcher
prefer: processes
require: null
verbose: 0
timeout: null
pre_dispatch: 2*n_jobs
batch_size: auto
temp_folder: null
max_nbytes: null
mmap_mode: r
