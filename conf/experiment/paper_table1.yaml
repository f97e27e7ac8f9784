# @package _global_
# Table 1 and Figures 1-6 of the paper: the three controller variants on the paper scenario, shared gains.
defaults:
  - override /controller: fosmc_rbf
hydra:
  sweeper:
    params:
      controller: smc_rbf,fosmc_rbf_nochi,fosmc_rbf
