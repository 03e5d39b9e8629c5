# Global sensitivity of exp 3 (wide cubic ridge) to the paper's effects
# and the cluster size: Saltelli's design for Sobol' indices, N = 1024 base samples
# (N (2D + 2) = 20,480 points for D = 9) x 4 trials. Ranges run from none of the effect to
# about the `harsh` preset, around the paper's figures (conf/noise/paper.yaml); tracking
# noise in y and heading stays at the paper's. python -m jaxnav.sensitivity sweep=sensitivity_exp3
overrides:
  - scenario=exp3
  - noise=paper
  - design=saltelli
  - points=1024
  - trials=4
  - noise.sensor_sigma=interval(0,0.01)                    # paper 0.003
  - noise.banding_sigma=interval(0,0.15)                   # paper 0.05
  - noise.banding_wavelength_max_m=log_interval(0.05,0.5)  # paper 0.2 (min 0.02)
  - noise.quantize=false,true                              # paper true
  - noise.tracking_sigma_x_m=interval(0,0.015)             # paper 0.00726
  - noise.latency_s=interval(0,0.3)                        # paper 0.1
  - noise.latency_jitter_s=interval(0,0.6)                 # paper 0.4
  - noise.dropout_prob=interval(0,0.4)                     # paper 0.15
  - cluster_size=interval(0.6,1.0)                         # paper 0.8
