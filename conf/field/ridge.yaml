# @package _global_
# A straight Gaussian ridge across the mat's diagonal on a plane that rises along it: the
# crest is the ridge's axis (the plane's slope is parallel to it), highest at (1.16, 1.16) m.
# The cluster descends it from (0.78, 0.78) m to where it leaves the inset mat.
field:
  kind: gaussians
  components:                  # a ridge: amp [scalar units], centre [m], sigmas [m], axis [deg]
    - {amp: 1.0, x: 0.5, y: 0.5, sigma_along: 3.0, sigma_across: 0.4, angle_deg: 45.0}
  offset: 0.0
  slope: [0.07, 0.07]          # dz/dx, dz/dy [scalar units / m]
  centerline_axis: 0           # the centerline: component 0's axis, clipped to the mat
scenario:
  name: ridge
  direction: 1                 # ridge descent
  cluster_size: 0.5
  start_v: 4.6426              # arc length [m] from (-2.5, -2.5) m: (0.78, 0.78) m
  goal: end
  goal_inset_m: 1.2
