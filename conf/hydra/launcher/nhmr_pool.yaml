# Parallel jobs on this machine, fastest: worker processes forked from the launching process after it has
# checked the sweep and loaded the compiled code, so each worker starts warm (hydra_plugins/nhmr_exp,
# nhmr_exp/sweeping.py). Linux (fork); elsewhere it runs the jobs through the nhmr_joblib path.
# `nhmr-exp paper -j N` uses it.
_target_: hydra_plugins.nhmr_exp.NhmrPoolLauncher
n_jobs: -1                 # worker processes; -1: one per CPU; 1: in the launching process
