# python -m jaxnav.calibrate: fit the model to a testbed's per-trial errors (calibrate.KEY=VALUE
# on the command line; params=[...], targets=..., holdout=... without the prefix).
params:                 # what is fitted: one value each for the whole testbed
  - noise.banding_sigma
  - noise.latency_jitter_s
  - noise.dropout_prob
  - noise.tracking_delay_s
  - noise.wheel_radius_sigma
  - noise.slip_sigma
  - robot.v_max_m_s
  - controller.k_d
  - controller.k_beta
targets: paper          # paper: Tables 1-8 (jaxnav/analysis/paper_values.yaml); or a CSV of trials
holdout: null           # a scenario left out of the fit (leave one experiment out), or null
base: [noise=paper]     # the model the fit starts from (its values are the start)
trials: 32              # trials per scenario and candidate, every generation (the same keys)
generations: 16
popsize: null           # candidates per generation (null: 4 + 3 ln D)
sigma0: 0.25            # first step size, as a fraction of each range
seed: 0                 # the fit's trial keys (common random numbers across candidates)
validation_trials: 200  # held-out trials per scenario for the before/after ranks
method: cmaes           # cmaes: the best point (CMA-ES); abc: a posterior (rejection ABC on the
                        # same loss, jaxnav.calibrate.posterior), its best set the point
abc_samples: 256        # abc: parameter sets drawn from the prior (uniform on the ranges)
abc_accept: 0.1         # abc: the fraction of them with the smallest loss accepted
w_fail: 1.0             # weight of the fraction of trials that diverged, left the mat or never
                        # acquired the feature (the paper's trials all did)
chunk_size: 2048
figures: true
# The physically plausible range of each parameter a fit may name; a fit never leaves it.
ranges:
  noise:
    sensor_sigma: [0.001, 0.01]         # "thousandths of a scalar unit" (IV-E)
    banding_sigma: [0.02, 0.1]          # "tenths of a scalar unit": excursions of 2-3 sigma
    banding_wavelength_max_m: [0.05, 0.5]
    footprint_m: [0.0, 0.01]            # a reflectivity sensor's spot: millimetres
    tracking_sigma_x_m: [0.0, 0.00726]  # between OptiTrack's best and worst region (III)
    tracking_sigma_y_m: [0.0, 0.00366]
    tracking_delay_s: [0.0, 0.2]        # camera exposure, processing, one network hop
    latency_s: [0.0, 0.3]               # WiFi; "latencies up to 1 s" with the jitter (IV-E)
    latency_jitter_s: [0.0, 0.7]
    dropout_prob: [0.0, 0.5]            # "packet loss was frequently high" (III)
    wheel_radius_sigma: [0.0, 0.05]     # hand-built robots, worn omni-wheel rollers
    motor_gain_sigma: [0.0, 0.2]        # gear motors of one batch
    slip_sigma: [0.0, 0.3]              # omni-wheels on paper sheets and their seams
    sensor_gain_sigma: [0.0, 0.15]      # IR reflectance sensors after a lab's calibration:
    sensor_offset_sigma: [0.0, 0.05]    # LED brightness with battery, mounting height, ambient light
  robot:
    v_max_m_s: [0.2, 0.6]               # a later robot of the lab: about 0.3 m/s
    motor_tau_s: [0.02, 0.2]
  scenario:                             # the hand-placed starts, as one testbed's habit
    start_lateral_m: [0.0, 0.8]         # robot 1 off the feature: "off the feature" (IV)
    start_heading_rad: [0.0, 1.57]      # "aligned and misaligned with ... travel" (IV)
    formation_jitter_m: [0.0, 0.1]      # each robot placed off its slot by hand
    heading_jitter_rad: [0.0, 0.5]
    start_off_prob: [0.0, 1.0]          # mixed starts: the share "off the feature" (IV)
    start_off_min_m: [0.1, 0.5]         # its band across the feature
    start_off_max_m: [0.3, 0.8]
    start_misaligned_prob: [0.0, 1.0]   # the share "misaligned with ... travel" (IV)
    start_misaligned_min_rad: [0.3, 1.2]
    start_misaligned_max_rad: [0.8, 1.57]
  controller:
    k_d: [0.3, 3.0]                     # resolved-rate gains: the paper gives none
    k_beta: [0.3, 3.0]
    k_phi: [0.3, 3.0]
