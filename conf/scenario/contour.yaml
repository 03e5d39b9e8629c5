# Contour following (Kitts, McDonald and Neumann 2018, beyond the paper): a three-robot
# triangle moves along the level set z = level of exp 3's field, correcting across it.
name: contour
field_preset: 3          # exp 3's wide ridge: smooth level sets that cross the mat
formation: triad
primitive: contour
direction: 1             # +1: the higher side on the right (here: down the mat); -1: the other way
level: 0.9               # z_des [scalar units]: crosses the centerline at (0.64, 1.0) m
level_tol: 0.02          # on the contour within 0.02 units; a success keeps its RMS below
cluster_size: 0.5
duration_s: 30.0         # 3 m at v_x = 0.1 m/s: the level set stays on the mat that far
start_v: 0.8             # the centerline point (0.64, 1.0) m, on the level set
start_along_m: 0.2
start_lateral_m: 0.25
start_heading_rad: 3.14
formation_jitter_m: 0.02
heading_jitter_rad: 0.1
goal: none               # no goal: the trial runs its whole duration
goal_inset_m: 1.2
goal_radius_m: 0.15
hold_s: 0.0
