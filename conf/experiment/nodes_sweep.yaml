# @package _global_
# Sensitivity to the number N of RBF nodes (centres on the diagonal from low to high) of all three variants.
# Full size: 3 variants x 8 node counts x 3 seeds = 72 runs. The report adds sensitivity_nodes.png|.pdf.
defaults:
  - override /controller: fosmc_rbf
  - override /log: "off"
hydra:
  sweeper:
    params:
      controller: smc_rbf,fosmc_rbf_nochi,fosmc_rbf
      gains.rbf.n_nodes: 1,2,3,5,7,11,15,25
      seed: range(0,3)
