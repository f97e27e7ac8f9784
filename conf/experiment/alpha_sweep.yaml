# @package _global_
# Sensitivity to the fractional order alpha in (0, 1) of the two fractional variants, beside the integer-order stand-in smc_rbf.
# smc_rbf does not use alpha: its runs repeat the integer-order reference at every alpha (a flat line in the figure).
# Full size: 3 variants x 11 alphas x 3 seeds = 99 runs. The report adds sensitivity_alpha.png|.pdf.
defaults:
  - override /controller: fosmc_rbf
  - override /log: "off"
hydra:
  sweeper:
    params:
      controller: smc_rbf,fosmc_rbf_nochi,fosmc_rbf
      gains.alpha: 0.05,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,0.95
      seed: range(0,3)
