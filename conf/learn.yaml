# python -m jaxnav.learn: a neural adaptive-navigation law trained by evolution strategies
# (learn.KEY=VALUE on the command line).
scenarios: [exp1, exp2, exp3, exp4]  # the mix trained on, every generation
base: [noise=calibrated]             # the model trained and validated in
hidden: [16, 16]                     # the MLP's hidden layer widths
feature_scale: 0.1                   # the features' unit [scalar units]: the banding's size
init: proportional                   # warm start: imitate the saturated proportional laws (or random)
band: 0.1                            # the imitated laws' band [scalar units]
generations: 150
popsize: 64                          # candidates per generation
trials: 4                            # per scenario and candidate, fresh each generation
duration_s: 60.0                     # of each training trial [s]
sigma0: 0.05                         # first step size of the search [weight units]
seed: 0
w_time: 0.1                          # objective weights, as the tuner's [m]
w_fail: 0.3
validation_trials: 200               # held-out trials per scenario
validation_seed: 1000
figures: true
