# Harsher than the paper's testbed, for robustness studies.
sensor_sigma: 0.01
banding_sigma: 0.15
banding_wavelength_min_m: 0.02
banding_wavelength_max_m: 0.3
quantize: true
tracking_sigma_x_m: 0.015
tracking_sigma_y_m: 0.01
tracking_sigma_theta_rad: 0.005
dropout_prob: 0.3
latency_s: 0.2
latency_jitter_s: 0.8
