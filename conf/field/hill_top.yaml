# @package _global_
# A hill and a pit (Gaussians) for the primitives of Kitts, McDonald and Neumann (2018), with
# the three-robot triangle: this file climbs to the hill's top (extremum finding);
# field=pit_bottom descends into the pit, field=hill_contour circles the hill on a level set.
# The centerline, through both, only places the starts: arc length [m] from (-2.5, 1.25) m;
# the hill's top is at 1.789 m, the pit's bottom at 3.801 m.
field:
  kind: gaussians
  components:                  # amp [scalar units], centre x, y [m], sigma [m]
    - {amp: 1.0, x: -0.9, y: 0.45, sigma: 0.6}
    - {amp: -1.0, x: 0.9, y: -0.45, sigma: 0.6}
  centerline: [[-2.5, 1.25], [2.5, -1.25]]
scenario:
  name: hill_top
  formation: triad             # three robots, an equilateral triangle of side cluster_size
  primitive: extremum
  direction: 1                 # climb to a maximum
  cluster_size: 0.5
  duration_s: 60.0
  start_v: 2.589               # (-0.18, 0.09) m: 0.8 m from the top, towards the pit
  start_along_m: 0.3
  start_lateral_m: 0.4
  start_heading_rad: 3.14      # any heading: the plane fit needs none
  goal: extremum               # the maximum the gradient flow from the start leads to
  goal_radius_m: 0.1           # centroid within 0.1 m of the top ...
  hold_s: 5.0                  # ... for 5 s
