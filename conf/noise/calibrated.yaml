# @package _global_
# python -m jaxnav.calibrate params=[noise.sensor_sigma,noise.banding_sigma,noise.footprint_m,noise.latency_s,noise.latency_jitter_s,noise.dropout_prob,noise.tracking_delay_s,noise.wheel_radius_sigma,noise.motor_gain_sigma,noise.slip_sigma,robot.v_max_m_s,controller.k_d,controller.k_beta,controller.k_phi,scenario.start_lateral_m,scenario.start_heading_rad,scenario.formation_jitter_m,scenario.heading_jitter_rad] calibrate.generations=48
# fitted: noise.sensor_sigma=0.00976, noise.banding_sigma=0.02049, noise.footprint_m=0.009217, noise.latency_s=0.2413, noise.latency_jitter_s=0.2325, noise.dropout_prob=0.209, noise.tracking_delay_s=0.05252, noise.wheel_radius_sigma=0.008767, noise.motor_gain_sigma=0.01967, noise.slip_sigma=0.09063, robot.v_max_m_s=0.4673, controller.k_d=2.516, controller.k_beta=0.7144, controller.k_phi=1.248, scenario.start_lateral_m=0.5903, scenario.start_heading_rad=0.3355, scenario.formation_jitter_m=0.008954, scenario.heading_jitter_rad=0.2347
# 48 generations x 12 candidates x 4 scenarios x 32 trials; fit 345 s, 9.04e+07 cluster-steps in all
# start: tracking values inside the simulated 5-95% range 10/20; formation values 7/28; measured/simulated tracking median ratios 1.13, 1.50, 1.68, 1.05
# calibrated: tracking values inside the simulated 5-95% range 12/20; formation values 10/28; measured/simulated tracking median ratios 1.18, 1.53, 1.70, 1.12
# start: exp4 median time to goal 27.0 s (paper: about 70 s), goal reached in 99% of trials
# calibrated: exp4 median time to goal 31.3 s (paper: about 70 s), goal reached in 92% of trials
noise:
  sensor_sigma: 0.00976
  banding_sigma: 0.02049
  banding_wavelength_min_m: 0.02
  banding_wavelength_max_m: 0.2
  quantize: true
  tracking_sigma_x_m: 0.00726
  tracking_sigma_y_m: 0.00366
  tracking_sigma_theta_rad: 0.002
  dropout_prob: 0.209
  latency_s: 0.2413
  latency_jitter_s: 0.2325
  footprint_m: 0.009217
  tracking_delay_s: 0.05252
  wheel_radius_sigma: 0.008767
  motor_gain_sigma: 0.01967
  slip_sigma: 0.09063
robot:
  v_max_m_s: 0.4673
controller:
  k_d: 2.516
  k_beta: 0.7144
  k_phi: 1.248
scenario:
  start_lateral_m: 0.5903
  start_heading_rad: 0.3355
  formation_jitter_m: 0.008954
  heading_jitter_rad: 0.2347
