# The paper's reported errors (McDonald, Kitts & Neumann, IEEE Access 2019, Section IV),
# typed in once; the only source of the paper's numbers for jaxnav.analysis.paper and
# jaxnav.analysis.compare. Checked against the paper's Tables 1-8 value by value.
#
# Tracking: RMS distance of robot 1 to the centerline after the controller first enters
# s = 1, one value per trial, five trials per experiment [mm] (Tables 2, 4, 6, 8).
# Formation: RMS error of each cluster shape variable (beta_i [rad], d_i [m]) in the one
# trial the table names (Tables 1, 3, 5, 7), in the paper's order (beta3-5, then d2-5).
exp1:
  section: IV-A
  feature: linear trench
  tracking_table: 2        # trials of Fig. 9
  tracking_rms_mm: [82.14, 84.82, 89.80, 83.18, 108.48]
  formation_table: 1       # the trial of Fig. 5
  formation: {beta3_rad: 0.0715, beta4_rad: 0.0691, beta5_rad: 0.0446,
              d2_m: 0.0327, d3_m: 0.0199, d4_m: 0.0299, d5_m: 0.0339}
exp2:
  section: IV-B
  feature: parabolic trench
  tracking_table: 4        # trials of Fig. 11
  tracking_rms_mm: [163.95, 80.93, 119.27, 128.12, 103.95]
  formation_table: 3       # the trial of Fig. 10
  formation: {beta3_rad: 0.1803, beta4_rad: 0.0864, beta5_rad: 0.1385,
              d2_m: 0.0304, d3_m: 0.0617, d4_m: 0.0357, d5_m: 0.0585}
exp3:
  section: IV-C
  feature: wide cubic ridge
  tracking_table: 6        # trials of Fig. 13
  tracking_rms_mm: [120.78, 225.58, 256.40, 121.80, 325.13]
  formation_table: 5       # the trial of Fig. 12
  formation: {beta3_rad: 0.0572, beta4_rad: 0.0515, beta5_rad: 0.3675,
              d2_m: 0.0478, d3_m: 0.0319, d4_m: 0.0517, d5_m: 0.0596}
exp4:
  section: IV-D
  feature: narrow cubic ridge ending in a saddle
  tracking_table: 8        # trials of Fig. 15; the text: "average ... 70.85 mm"
  tracking_rms_mm: [62.75, 56.87, 99.19, 57.82, 77.64]
  formation_table: 7       # the trial of Fig. 14
  formation: {beta3_rad: 0.2298, beta4_rad: 0.0981, beta5_rad: 0.1689,
              d2_m: 0.0217, d3_m: 0.0394, d4_m: 0.0311, d5_m: 0.0696}
  # The text of IV-D on Fig. 16 (the trial of Fig. 14): "... until we reach the saddle point,
  # which occurs at around 70 s into the trial".
  saddle_reached_s: 70
