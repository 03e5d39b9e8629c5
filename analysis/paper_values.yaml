# The paper's reported errors (McDonald, Kitts & Neumann, IEEE Access 2019, Section IV),
# typed in once. Tracking: RMS distance of robot 1 to the centerline after first s = 1, five
# trials per experiment [mm]. Formation: RMS error of each cluster shape variable in one trial.
exp1:
  tracking_table: 2
  tracking_rms_mm: [82.14, 84.82, 89.80, 83.18, 108.48]
  formation_table: 1
  formation: {beta3_rad: 0.0715, beta4_rad: 0.0691, beta5_rad: 0.0446,
              d2_m: 0.0327, d3_m: 0.0199, d4_m: 0.0299, d5_m: 0.0339}
exp2:
  tracking_table: 4
  tracking_rms_mm: [163.95, 80.93, 119.27, 128.12, 103.95]
  formation_table: 3
  formation: {beta3_rad: 0.1803, beta4_rad: 0.0864, beta5_rad: 0.1385,
              d2_m: 0.0304, d3_m: 0.0617, d4_m: 0.0357, d5_m: 0.0585}
exp3:
  tracking_table: 6
  tracking_rms_mm: [120.78, 225.58, 256.40, 121.80, 325.13]
  formation_table: 5
  formation: {beta3_rad: 0.0572, beta4_rad: 0.0515, beta5_rad: 0.3675,
              d2_m: 0.0478, d3_m: 0.0319, d4_m: 0.0517, d5_m: 0.0596}
exp4:
  tracking_table: 8
  tracking_rms_mm: [62.75, 56.87, 99.19, 57.82, 77.64]
  formation_table: 7
  formation: {beta3_rad: 0.2298, beta4_rad: 0.0981, beta5_rad: 0.1689,
              d2_m: 0.0217, d3_m: 0.0394, d4_m: 0.0311, d5_m: 0.0696}
