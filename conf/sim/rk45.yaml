# As default, but the plant is integrated by scipy's RK45 over each hold interval (slow; a cross-check of RK4).
defaults:
  - default
  - _self_
integrator: rk45
