# @package _global_
# Opt-in example (needs the `tune` extra): Optuna (TPE) tunes the shared gains lambda, K1, K2 of the proposed controller.
# Objective (returned by the task, minimised): L2[eta1] + L2[eta2] of the run [m + rad]; inf if the run did not complete.
# The tuned gains are shared: applying them to all variants afterwards favours the variant they were tuned on.
defaults:
  - override /hydra/sweeper: optuna
  - override /controller: fosmc_rbf
  - override /log: "off"
hydra:
  sweeper:
    direction: minimize
    study_name: tune_gains
    storage: null                  # in memory; sqlite:///tune.db keeps the study (needs sqlalchemy<2, see docs)
    n_trials: 12                   # total runs
    n_jobs: 2                      # trials per batch (one launcher call); use with hydra/launcher=joblib to run them in parallel
    sampler:
      seed: 0                      # reproducible suggestions
      n_startup_trials: 6          # random trials before TPE
    params:
      gains.lam.0: interval(0.5, 6.0)          # lambda_1 [1/s]
      gains.lam.1: interval(0.5, 6.0)          # lambda_2 [1/s]
      gains.k1.0: tag(log, interval(5.0, 200.0))   # K1_1 [N per unit S]
      gains.k1.1: tag(log, interval(5.0, 200.0))   # K1_2 [N m per unit S]
      gains.k2.0: interval(0.0, 2.0)           # K2_1 switching gain [N]
      gains.k2.1: interval(0.0, 2.0)           # K2_2 switching gain [N m]
