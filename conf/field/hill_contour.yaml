# @package _global_
# The field of hill_top.yaml; the triangle circles the hill on its level set z = 0.5 (contour
# following), a closed loop of radius about 0.71 m.
defaults:
  - hill_top
  - _self_
scenario:
  name: hill_contour
  primitive: contour
  direction: 1                 # the higher side (the hill) on the right: clockwise
  level: 0.5                   # z_des [scalar units]
  level_tol: 0.05              # on the contour within 0.05 units (5% of the hill); a success
                               # keeps its RMS below
  duration_s: 40.0             # 4 m at v_x = 0.1 m/s: most of one loop (4.45 m)
  start_v: 1.083               # (-1.53, 0.77) m: on the level set, on the far side from the pit
  start_along_m: 0.2
  start_lateral_m: 0.2
  goal: none                   # no goal: the trial runs its whole duration
