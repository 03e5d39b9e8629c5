# The testbed's effects as the paper reports them (Sections III, IV-E).
sensor_sigma: 0.003              # "on the order of thousandths of a scalar unit"
banding_sigma: 0.05              # "on the order of tenths of a scalar unit": excursions (2-3 sigma) of 0.1-0.15
banding_wavelength_min_m: 0.02   # ours: printer bands a few cm apart (paper gives no period)
banding_wavelength_max_m: 0.2
quantize: true                   # Table 10 grey resolution
tracking_sigma_x_m: 0.00726      # OptiTrack, worst region: 7.26 mm in x
tracking_sigma_y_m: 0.00366      # ... and 3.66 mm in y
tracking_sigma_theta_rad: 0.002  # ours: the paper gives no heading figure
dropout_prob: 0.15               # ours: "packet loss was frequently high"
latency_s: 0.1                   # ours: one servo period of network delay ...
latency_jitter_s: 0.4            # ... plus up to 0.4 s; with dropouts, gaps reach 1 s
# Effects the testbed has but the paper gives no figure for: off here (noise=calibrated fits them).
footprint_m: 0.0                 # sensor spot std [m]
tracking_delay_s: 0.0            # age of the tracked poses [s]
wheel_radius_sigma: 0.0          # robot-to-robot wheel radius differences (relative std)
motor_gain_sigma: 0.0            # ... and motor gain differences (relative std)
slip_sigma: 0.0                  # wheel slip on the body velocity, per servo period (relative std)
sensor_gain_sigma: 0.0           # robot-to-robot sensor gain differences (relative std)
sensor_offset_sigma: 0.0         # ... and sensor offsets [grey, of the 0-1 range]
