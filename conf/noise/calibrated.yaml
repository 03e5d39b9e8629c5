# @package _global_
# python -m jaxnav.calibrate params=[noise.sensor_sigma,noise.banding_sigma,noise.footprint_m,noise.latency_s,noise.latency_jitter_s,noise.dropout_prob,noise.tracking_delay_s,noise.wheel_radius_sigma,noise.motor_gain_sigma,noise.slip_sigma,noise.sensor_gain_sigma,noise.sensor_offset_sigma,robot.v_max_m_s,controller.k_d,controller.k_beta,controller.k_phi,scenario.start_lateral_m,scenario.start_heading_rad,scenario.formation_jitter_m,scenario.heading_jitter_rad] calibrate.generations=48
# fitted: noise.sensor_sigma=0.006385, noise.banding_sigma=0.02172, noise.footprint_m=0.003706, noise.latency_s=0.14, noise.latency_jitter_s=0.5638, noise.dropout_prob=0.004946, noise.tracking_delay_s=0.001976, noise.wheel_radius_sigma=0.006884, noise.motor_gain_sigma=0.04008, noise.slip_sigma=0.09381, noise.sensor_gain_sigma=0.01394, noise.sensor_offset_sigma=0.004323, robot.v_max_m_s=0.2143, controller.k_d=2.652, controller.k_beta=1.625, controller.k_phi=2.087, scenario.start_lateral_m=0.6567, scenario.start_heading_rad=0.1601, scenario.formation_jitter_m=0.001176, scenario.heading_jitter_rad=0.1309
# 48 generations x 12 candidates x 4 scenarios x 32 trials; fit 296 s, 9.04e+07 cluster-steps in all
# start: tracking values inside the simulated 5-95% range 12/20; formation values 7/28; measured/simulated tracking median ratios 1.14, 1.50, 1.71, 1.05
# calibrated: tracking values inside the simulated 5-95% range 13/20; formation values 10/28; measured/simulated tracking median ratios 1.03, 1.39, 1.55, 0.94
# start: exp4 median time to goal 25.5 s (paper: about 70 s), goal reached in 98% of trials
# calibrated: exp4 median time to goal 31.9 s (paper: about 70 s), goal reached in 90% of trials
noise:
  sensor_sigma: 0.006384783339361986
  banding_sigma: 0.021723391502950856
  banding_wavelength_min_m: 0.02
  banding_wavelength_max_m: 0.2
  quantize: true
  tracking_sigma_x_m: 0.00726
  tracking_sigma_y_m: 0.00366
  tracking_sigma_theta_rad: 0.002
  dropout_prob: 0.004946138318437154
  latency_s: 0.139994867206336
  latency_jitter_s: 0.5638473230411489
  footprint_m: 0.003706256751721575
  tracking_delay_s: 0.0019763836809142846
  wheel_radius_sigma: 0.006884363192891963
  motor_gain_sigma: 0.040077328212803215
  slip_sigma: 0.0938055804752042
  sensor_gain_sigma: 0.013937398534660316
  sensor_offset_sigma: 0.004323160260054526
robot:
  v_max_m_s: 0.21432564435809673
controller:
  k_d: 2.6523992598546653
  k_beta: 1.6250012746842764
  k_phi: 2.0871604662043253
scenario:
  start_lateral_m: 0.656724241027649
  start_heading_rad: 0.16007383234851874
  formation_jitter_m: 0.001175673250966547
  heading_jitter_rad: 0.13087915585886523
