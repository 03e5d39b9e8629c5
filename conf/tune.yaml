# python -m jaxnav.tune: the tuner's defaults (override with tune.KEY=VALUE; params=[...]).
# Sized for a meaningful run in a few minutes on a 2-core CPU; scale iterations, batch and
# duration_s up on a bigger machine (see README, "Tune a controller by gradient").
params: [cluster_size, v_x, v_y, omega_z, margin]  # the issue's example set
iterations: 60         # Adam steps
batch: 32              # trials per step, redrawn every step (starts and noise)
duration_s: 60.0       # training horizon [s]: exp 4 reaches its saddle in 15-56 s (5 s hold incl.)
lr: 0.1                # peak learning rate on the unconstrained parameters u
warmup: 4              # linear warm-up steps, then cosine decay ...
lr_end_frac: 0.1       # ... to this fraction of the peak
clip_norm: 1.0         # gradients clipped to this global norm
tau0: 0.05             # smoothing temperature at the start [scalar units]: about half the median
                       # |differential| of exp 4 with the paper's effects (0.09)
tau_end: 0.005         # ... annealed geometrically to this (the 10th percentile is 0.012)
w_time: 0.1            # weight of the soft time to goal (fraction of the horizon) [m]
w_fail: 0.3            # weight of the soft failure probability [m]: about five tracking RMSs
soft_goal_m: 0.05      # width of the soft "outside the goal region" [m], a third of exp 4's
                       # goal radius: the term's gradient is that of the time it is entered
soft_fail_m: 0.02      # width of the soft failure indicators [m]
seed: 0                # training keys: fold_in(fold_in(key(seed), iteration), trial)
validation_trials: 200 # held-out trials per candidate (exact simulator)
validation_seed: 1000  # the sweep's seed for them: never the training seed
train_overrides:       # the training simulator differs from the validated one only in these:
  - noise.quantize=false  # a quantized reading is flat along the mat: no gradient
upper:                 # upper ends of the intervals (none: unbounded above, softplus)
  cluster_size: 1.0    # controller.size_max_m's default: wider clusters straddle both flanks of nothing
  v_x: 0.3             # robot.v_max_m_s: faster commands are scaled down anyway
  v_y: 0.3
  omega_z: 2.0         # robot.omega_max_rad_s
truncate_steps: 20     # truncated backpropagation in windows of 20 servo steps (2 s); 0: none.
                       # Measured: without it the gradient grows ~10x per second of horizon at
                       # tau = 0.05 (1e10 after 10 s); with it, it stays O(1-100)
remat: true            # recompute each step in reverse mode: memory flat in the horizon
figures: true          # figures/tune_history.{pdf,png}
