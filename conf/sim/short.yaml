# A 2-second horizon for smoke tests and quick looks.
defaults:
  - default
  - _self_
duration: 2.0              # [s]
