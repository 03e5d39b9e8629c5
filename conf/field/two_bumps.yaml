# @package _global_
# Two equal Gaussian hills with a saddle between them (at the origin, by symmetry): the
# cluster descends the crest from the left hill and holds at the saddle.
field:
  kind: gaussians
  components:                  # amp [scalar units], centre x, y [m], sigma [m]: bumps
    - {amp: 1.0, x: -1.0, y: 0.0, sigma: 0.6}
    - {amp: 1.0, x: 1.0, y: 0.0, sigma: 0.6}
  centerline: [[-2.5, 0.0], [2.5, 0.0]]   # the crest through both tops [m]
scenario:
  name: two_bumps
  direction: 1                 # ridge descent
  cluster_size: 0.5
  start_v: 1.7                 # arc length [m]: x = -0.8 m, just past the left top (x = -0.99 m)
  start_lateral_m: 0.2
  goal: saddle                 # the saddle from the critical-point finder
