# @package _global_
# A mission on two_bumps.yaml (issue 8, item 3): the five-robot cluster finds the left hill's
# top (extremum finding on the plane through its five readings), then descends the crest to
# the saddle between the hills and holds there (the paper's ridge descent, eqs. 3-7).
defaults:
  - two_bumps
  - _self_
scenario:
  name: two_bumps_mission
  primitive: extremum          # leg 1: climb to the maximum the gradient flow leads to
  goal: extremum
  then:                        # leg 2: descend the ridge towards +x to the saddle (0, 0) m
    - {primitive: feature, direction: 1, goal: saddle, travel: 1}
  start_v: 1.2                 # (-1.3, 0) m on the crest, 0.31 m short of the left top: the
                               # cluster heads down the crest (-x) from there, so at the top
                               # its front pair is the higher and eq. 3 backs it towards +x
  start_lateral_m: 0.5         # up to 0.5 m off the crest, on the hill's flank
  duration_s: 120.0
