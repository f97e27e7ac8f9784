# @package _global_
# The three controller variants under each start-up handling of the GL derivatives: ramped (ours, default),
# caputo, gl (the paper's plain GL). The report writes definitions.md|.csv and one sentence on the ordering.
defaults:
  - override /controller: fosmc_rbf
hydra:
  sweeper:
    params:
      controller: smc_rbf,fosmc_rbf_nochi,fosmc_rbf
      gains.definition: ramped,caputo,gl
