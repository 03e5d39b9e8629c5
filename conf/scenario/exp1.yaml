# Experiment 1 (Section IV-A): linear trench x = -y, ascended from its dark end.
name: exp1
field_preset: 1          # Appendix B, Tables 9-10
direction: -1            # trench ascent
cluster_size: 0.7        # Section IV-A: d_i = 0.7 m
duration_s: 120.0
start_v: -1.0            # start on the centerline at y = -1.25 m (the dark end)
start_along_m: 0.2
start_lateral_m: 0.6     # up to 0.6 m off the trench: many starts violate eq. 7 (Fig. 7)
start_heading_rad: 0.785 # +-45 deg misalignment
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
goal_inset_m: 1.2        # finish line where the trench leaves the mat inset by 1.2 m
goal_radius_m: 0.15
hold_s: 0.0
stop_at_goal: true       # ends at its goal (false: on past a saddle, as the paper's runs did)
