# jaxnav: one trial's configuration (Hydra's primary config). Groups select presets; every
# value can be overridden. The files compose in this order, and where two set the same key the
# later wins (docs/configuration.md, "Which value wins"): the robot and the control law; the
# scenario; the noise preset, a model of the testbed that may also set robot, controller and
# scenario keys (noise=calibrated does); the field, which may set the scenario keys its field
# needs; this file; then the command line.
defaults:
  - robot: omnidrive
  - controller: paper
  - scenario: exp4
  - noise: paper
  - field: paper
  - tracker: none
  - _self_

seed: 0             # trial k's key is fold_in(key(seed), k) at every grid point
trials: 1000        # trials (initial conditions) per grid point
chunk_size: 2048    # trials per compiled batch (rounded up to whole multiples of 32 per device)
record: 5           # trials per grid point whose trajectories are kept
record_every: 1     # keep every n-th servo step of recorded trials
figures: true       # write figures/ (python -m analysis.figures) when the sweep ends
sweep: null         # a named sweep from sweeps/
resume: null        # a sweep's output directory: finish it (runs only the missing chunks)
shards: 1           # jobs to split the batch into (>1: launched by hydra/launcher=..., then merged)
shard: null         # run only this shard (0-based) of `shards`, and do not merge (launchers set it)
# d_i setpoint [m]; null takes the scenario's (the paper's) cluster size.
cluster_size: null
# trial length [s]; null takes the scenario's duration.
duration_s: null

sim:
  servo_hz: 10.0        # Section II-D / III: "approximately 10 Hz" servo rate
  robot_hz: 100.0       # robot-level PID and motor integration rate (ours; above the servo rate)
  max_latency_s: 1.0    # longest command delay the link can hold (Section IV-E: "up to 1 sec")
  max_tracking_delay_s: 0.5  # longest tracking delay the pose history holds (ours)
  n_band_modes: 8       # cosines in the print banding
  # The paper's field: each step's centerline search over the whole curve (full), or from
  # the robots' last nearest points with the full search where that is not proved (warm):
  # the same distances to float32 rounding, faster; trajectories differ in last bits.
  centerline_search: full
  # The poses the metrics (tracking and formation errors) are measured from: the robots'
  # true poses (truth), or the tracking system's, with its noise (tracked), as the paper's
  # tables were measured from the OptiTrack's.
  metric_poses: truth
  # What reaches the workstation late or not at all over the WiFi, like the commands: nothing
  # (none), each robot's reading (readings), or its reading and tracked pose in one packet
  # (readings_and_poses), with the noise preset's dropout and latency.
  uplink: none
