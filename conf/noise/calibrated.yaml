# @package _global_
# python -m jaxnav.calibrate params=[noise.sensor_sigma,noise.banding_sigma,noise.footprint_m,noise.latency_s,noise.latency_jitter_s,noise.dropout_prob,noise.tracking_delay_s,noise.wheel_radius_sigma,noise.motor_gain_sigma,noise.slip_sigma,robot.v_max_m_s,controller.k_d,controller.k_beta,controller.k_phi,scenario.start_lateral_m,scenario.start_heading_rad,scenario.formation_jitter_m,scenario.heading_jitter_rad] calibrate.generations=48
# fitted: noise.sensor_sigma=0.00444, noise.banding_sigma=0.02176, noise.footprint_m=0.00713, noise.latency_s=0.1803, noise.latency_jitter_s=0.2892, noise.dropout_prob=0.126, noise.tracking_delay_s=0.05467, noise.wheel_radius_sigma=0.02759, noise.motor_gain_sigma=0.08652, noise.slip_sigma=0.06327, robot.v_max_m_s=0.457, controller.k_d=2.488, controller.k_beta=0.7995, controller.k_phi=1.561, scenario.start_lateral_m=0.6361, scenario.start_heading_rad=0.06704, scenario.formation_jitter_m=0.003104, scenario.heading_jitter_rad=0.4502
# 48 generations x 12 candidates x 4 scenarios x 32 trials; fit 185 s, 9.04e+07 cluster-steps in all
# start: tracking values inside the simulated 5-95% range 12/20; formation values 7/28; measured/simulated tracking median ratios 1.15, 1.47, 1.69, 1.06
# calibrated: tracking values inside the simulated 5-95% range 12/20; formation values 9/28; measured/simulated tracking median ratios 1.19, 1.54, 1.70, 1.10
# start: exp4 median time to goal 25.4 s (paper: about 70 s), goal reached in 98% of trials
# calibrated: exp4 median time to goal 29.2 s (paper: about 70 s), goal reached in 93% of trials
noise:
  sensor_sigma: 0.00444
  banding_sigma: 0.02176
  banding_wavelength_min_m: 0.02
  banding_wavelength_max_m: 0.2
  quantize: true
  tracking_sigma_x_m: 0.00726
  tracking_sigma_y_m: 0.00366
  tracking_sigma_theta_rad: 0.002
  dropout_prob: 0.126
  latency_s: 0.1803
  latency_jitter_s: 0.2892
  footprint_m: 0.00713
  tracking_delay_s: 0.05467
  wheel_radius_sigma: 0.02759
  motor_gain_sigma: 0.08652
  slip_sigma: 0.06327
robot:
  v_max_m_s: 0.457
controller:
  k_d: 2.488
  k_beta: 0.7995
  k_phi: 1.561
scenario:
  start_lateral_m: 0.6361
  start_heading_rad: 0.06704
  formation_jitter_m: 0.003104
  heading_jitter_rad: 0.4502
