# @package _global_
# The proposed controller with each start-up handling of the GL derivatives: ramped (ours, default), caputo, gl (paper).
defaults:
  - override /controller: fosmc_rbf
hydra:
  sweeper:
    params:
      gains.definition: ramped,caputo,gl
