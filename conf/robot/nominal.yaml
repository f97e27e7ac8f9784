# The paper robot without the payload change (no parameter uncertainty during the run).
defaults:
  - paper
  - _self_
changes: []
