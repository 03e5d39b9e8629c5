# Extremum finding (Kitts, McDonald and Neumann 2018, beyond the paper): a three-robot
# triangle climbs the gradient of the plane through its readings to the top of exp 4's ridge.
name: extremum
field_preset: 4          # exp 4's field: its one maximum on the mat, (0.031, -0.344) m
formation: triad         # three robots in an equilateral triangle of side cluster_size
primitive: extremum
direction: 1             # +1: climb to a maximum; -1: descend to a minimum
level: 0.0               # (contour only)
level_tol: 0.05          # (contour only)
cluster_size: 0.5        # as the paper's cluster on this field (Section IV-D)
duration_s: 60.0
start_v: -0.6            # y = -0.75 m, x = -0.27 m on the ridge, 0.5 m below its top; the
                         # saddle at (-0.99, -1.17) m is the far side of the basin
start_along_m: 0.2
start_lateral_m: 0.2
start_heading_rad: 3.14  # any heading: the plane fit needs none
formation_jitter_m: 0.02
heading_jitter_rad: 0.1
goal: extremum           # the maximum the gradient flow from the start leads to
goal_inset_m: 1.2        # (finish lines only)
goal_radius_m: 0.15      # centroid within 0.15 m of the maximum ...
hold_s: 5.0              # ... for 5 s, as a saddle is held
