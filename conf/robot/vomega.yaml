# The same robot in the never-singular reduced coordinates v = [s, theta] (s = travelled arc length).
defaults:
  - paper
  - _self_
reduction: v_omega
