# @package _global_
# The field of hill_top.yaml; the triangle descends into the pit (extremum finding, d = -1).
defaults:
  - hill_top
  - _self_
scenario:
  name: pit_bottom
  direction: -1                # descend to a minimum
  start_v: 3.001               # (0.18, -0.09) m: 0.8 m from the bottom, towards the hill
