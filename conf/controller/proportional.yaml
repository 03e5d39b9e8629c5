# Saturated proportional eqs. 3-5: full speed beyond two banding sigmas of differential.
defaults:
  - paper
  - _self_
band: 0.1
