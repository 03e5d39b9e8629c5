# python -m jaxnav.tune: the tuner's defaults (override with tune.KEY=VALUE; params=[...]).
# Sized for a meaningful run in a few minutes on a 2-core CPU; scale iterations, batch and
# duration_s up on a bigger machine (docs/tuning.md, "tune.method=gradient").
params: [cluster_size, v_x, v_y, omega_z, margin]  # the issue's example set
iterations: 60         # Adam steps
batch: 32              # trials per step, redrawn every step (starts and noise)
duration_s: 60.0       # training horizon [s]: exp 4 reaches its saddle in 15-56 s (5 s hold incl.)
lr: 0.1                # peak learning rate on the unconstrained parameters u
warmup: 4              # linear warm-up steps, then cosine decay ...
lr_end_frac: 0.1       # ... to this fraction of the peak
clip_norm: 1.0         # gradients clipped to this global norm
tau0: 0.2              # smoothing temperature at the start [scalar units], about twice the
                       # median |differential| of exp 4 with the paper's effects (0.09) ...
tau_end: 0.02          # ... annealed geometrically to this (near the differentials' 10th
                       # percentile, 0.012). Measured on exp 4: from 0.05 to 0.005 (and 2 s
                       # windows) the tuner did not improve the exact simulator's results;
                       # from 0.2 to 0.02 with 5 s windows it did (docs/tuning.md)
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
  - robot.counts_per_rev=0  # ideal encoders: through the counts' floor, AD sees a PID loop
                            # without its feedback and overestimates gradients 1.5-4x
                            # (measured against central differences)
upper:                 # upper ends of the intervals (none: unbounded above, softplus)
  cluster_size: 1.0    # controller.size_max_m's default (the size law's range)
  v_x: 0.3             # robot.v_max_m_s: faster commands are scaled down anyway
  v_y: 0.3
  omega_z: 2.0         # robot.omega_max_rad_s
  margin: 0.1          # about the median |differential| of exp 4 (0.09): a wider margin
                       # keeps s off most of the time
truncate_steps: 50     # truncated backpropagation in windows of 50 servo steps (5 s); 0: none.
                       # Measured: without it the gradient grows about 10x per second of
                       # horizon at tau = 0.05 (1e10 after 10 s), inf in 10 s windows
remat: true            # recompute each step in reverse mode: memory flat in the horizon
figures: true          # figures/tune_history.{pdf,png}
method: gradient       # gradient: Adam through the smoothed simulator; cmaes: CMA-ES, each
                       # generation one batch of the exact simulator (tune.popsize candidates
                       # x tune.batch trials, the same trials for every candidate)
clip_percentile: 0     # gradient: clip each trial's gradient to this percentile of the
                       # batch's per-trial gradient norms before averaging (0: off)
crn: false             # gradient: the same training trials every iteration (common random
                       # numbers across iterates) instead of a fresh batch each time
popsize: 8             # cmaes: candidates per generation (tune.iterations generations)
sigma0: 0.2            # cmaes: first step size, a fraction of each parameter's interval
candidates: 5          # iterates kept (evenly spaced, the last included), validated beside
                       # the start on the exact simulator; the best of them is returned
