# @package _global_
# python -m jaxnav.calibrate params=[noise.sensor_sigma,noise.banding_sigma,noise.footprint_m,noise.latency_s,noise.latency_jitter_s,noise.dropout_prob,noise.tracking_delay_s,noise.wheel_radius_sigma,noise.motor_gain_sigma,noise.slip_sigma,noise.sensor_gain_sigma,noise.sensor_offset_sigma,robot.v_max_m_s,controller.k_d,controller.k_beta,controller.k_phi,scenario.start_lateral_m,scenario.start_heading_rad,scenario.formation_jitter_m,scenario.heading_jitter_rad] calibrate.generations=48
# fitted: noise.sensor_sigma=0.004072, noise.banding_sigma=0.02088, noise.footprint_m=0.00273, noise.latency_s=0.06668, noise.latency_jitter_s=0.2796, noise.dropout_prob=0.08576, noise.tracking_delay_s=0.05773, noise.wheel_radius_sigma=0.03226, noise.motor_gain_sigma=0.05375, noise.slip_sigma=0.02027, noise.sensor_gain_sigma=0.01657, noise.sensor_offset_sigma=0.002639, robot.v_max_m_s=0.3307, controller.k_d=2.39, controller.k_beta=1.471, controller.k_phi=2.518, scenario.start_lateral_m=0.4807, scenario.start_heading_rad=0.6098, scenario.formation_jitter_m=0.02687, scenario.heading_jitter_rad=0.3579
# 48 generations x 12 candidates x 4 scenarios x 32 trials; fit 322 s, 9.04e+07 cluster-steps in all
# start: tracking values inside the simulated 5-95% range 12/20; formation values 7/28; measured/simulated tracking median ratios 1.15, 1.47, 1.69, 1.06
# calibrated: tracking values inside the simulated 5-95% range 12/20; formation values 7/28; measured/simulated tracking median ratios 1.28, 1.58, 1.77, 1.19
# start: exp4 median time to goal 25.4 s (paper: about 70 s), goal reached in 98% of trials
# calibrated: exp4 median time to goal 22.9 s (paper: about 70 s), goal reached in 85% of trials
noise:
  sensor_sigma: 0.004072
  banding_sigma: 0.02088
  banding_wavelength_min_m: 0.02
  banding_wavelength_max_m: 0.2
  quantize: true
  tracking_sigma_x_m: 0.00726
  tracking_sigma_y_m: 0.00366
  tracking_sigma_theta_rad: 0.002
  dropout_prob: 0.08576
  latency_s: 0.06668
  latency_jitter_s: 0.2796
  footprint_m: 0.00273
  tracking_delay_s: 0.05773
  wheel_radius_sigma: 0.03226
  motor_gain_sigma: 0.05375
  slip_sigma: 0.02027
  sensor_gain_sigma: 0.01657
  sensor_offset_sigma: 0.002639
robot:
  v_max_m_s: 0.3307
controller:
  k_d: 2.39
  k_beta: 1.471
  k_phi: 2.518
scenario:
  start_lateral_m: 0.4807
  start_heading_rad: 0.6098
  formation_jitter_m: 0.02687
  heading_jitter_rad: 0.3579
