# A proportional-integral ridge law of your own (docs/own-controller.md).
law: mylaws:pi_ridge  # MODULE:NAME, imported from the working directory or PYTHONPATH
params:               # the law's own parameters: params["k_lat"] in the law
  v_long_m_s: 0.1     # eq. 3's speed, as the paper's
  omega_rad_s: 0.3    # eq. 5's turn rate, as the paper's
  k_lat: 1.0          # eq. 4, proportional [m/s per scalar unit]
  k_int: 0.2          # eq. 4, integral [m/s per scalar unit and s]
  i_max: 0.5          # the integral's bound [scalar units x s]
  v_lat_max_m_s: 0.1  # eq. 4's largest command, the paper's v_y
ranges:               # where sweeps, designs and the tuner may take them
  k_lat: [0.0, 4.0]
  k_int: [0.0, 2.0]
