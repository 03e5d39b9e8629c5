# Every real-world effect off: an ideal print, sensors, tracking and network.
sensor_sigma: 0.0
banding_sigma: 0.0
banding_wavelength_min_m: 0.02
banding_wavelength_max_m: 0.2
quantize: false
tracking_sigma_x_m: 0.0
tracking_sigma_y_m: 0.0
tracking_sigma_theta_rad: 0.0
dropout_prob: 0.0
latency_s: 0.0
latency_jitter_s: 0.0
footprint_m: 0.0
tracking_delay_s: 0.0
wheel_radius_sigma: 0.0
motor_gain_sigma: 0.0
slip_sigma: 0.0
