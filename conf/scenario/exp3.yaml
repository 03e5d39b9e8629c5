# Experiment 3 (Section IV-C): wide cubic ridge x = y^3, descended.
name: exp3
field_preset: 3
direction: 1             # ridge descent
cluster_size: 0.8        # Section IV-C: d_i = 0.8 m
duration_s: 120.0
start_v: -0.8             # y = -1.0 m: room on the mat for the 0.8 m cluster
start_along_m: 0.2
start_lateral_m: 0.5
start_heading_rad: 0.785
formation_jitter_m: 0.02
heading_jitter_rad: 0.1
# Mixed starts (Section IV: "on the feature, off the feature, aligned and misaligned"): the
# share of trials off the feature, robot 1's |offset| across it in [min, max]; the share
# misaligned, the heading offset's |.| in [min, max]. Both 0: the uniform region above only.
start_off_prob: 0.0
start_off_min_m: 0.3
start_off_max_m: 0.6
start_misaligned_prob: 0.0
start_misaligned_min_rad: 0.785
start_misaligned_max_rad: 1.571
formation: five          # the paper's five-robot cluster (triad: three robots, Kitts et al. 2018)
primitive: feature       # the paper's ridge/trench/saddle laws, eqs. 3-7 (or extremum, contour)
level: 0.0               # contour level z_des [scalar units] (primitive=contour)
level_tol: 0.05          # contour: level error that counts as on the contour [scalar units]
then: []               # a mission's later legs (see jaxnav/model/scenario.py); none: one leg
goal: end
goal_inset_m: 1.2
goal_radius_m: 0.15
hold_s: 0.0
stop_at_goal: true       # ends at its goal (false: on past a saddle, as the paper's runs did)
