"""Controller design: ``python -m jaxnav.tune [overrides] params=[a,b,...]`` (docs/tuning.md).

Optimises the chosen continuous parameters (cluster size, AN speeds, criterion margin, ...) of
one configuration, by gradient (``tune.method=gradient``: optax through the smoothed
simulator) or by CMA-ES (``tune.method=cmaes``: ``jaxnav.population`` on the exact
simulator, one generation one batch), then validates ``tune.candidates`` kept candidates and
the start in the exact simulator on the same held-out trials and returns the best of those
better than the start by ``family_verdicts`` (the candidates one family of comparisons,
Holm-adjusted, so that a false "better" among them has a chance of at most 5%:
``jaxnav.tune.multiplicity`` measures it), the start when none is. For example::

    python -m jaxnav.tune scenario=exp4 params=[cluster_size,v_x,v_y,omega_z,margin]

**Simulator.** Training runs ``jaxnav.rollout.step`` itself with ``nav.smooth_tau = tau``
> 0 (``jaxnav.smooth``: sign -> tanh(x / tau) in eqs. 3-5, the criterion's steps ->
sigmoids, s a blend; trials do not stop early), on ``tune.duration_s`` of each trial and the
noise of the base config with ``tune.train_overrides`` (default: the print is not quantized
and the encoders are ideal: a rounded reading has no derivative along the mat, and through
the encoder counts' floor automatic differentiation sees the wheel PID loop without its
feedback). tau is annealed geometrically from
``tune.tau0`` to ``tune.tau_end`` over the iterations; it is an array leaf, so nothing
recompiles. Gradients flow back through windows of ``tune.truncate_steps`` servo steps
only (truncated backpropagation, ``jaxnav.rollout.rollout``): through the whole horizon
the closed loop of steep switches makes them grow about tenfold per simulated second.
Within a window they are exact (tests/test_tune.py checks them against central
differences); across windows they are biased towards effects that show within one.

**Objective** (minimised; the mean over a batch of ``tune.batch`` trials whose starts and
noise are redrawn every iteration), per trial:

    J = tracking_rms_m + w_time * time_frac + w_fail * p_fail

- ``tracking_rms_m``: robot 1's distance to the centerline, RMS over the steps, each weighted
  by a soft "acquired" (the running maximum of (s - s_off) / (1 - s_off)), as Section IV-A
  takes it from the first s = 1 on [m];
- ``time_frac``: a soft time to goal as a fraction of the horizon: the mean over the steps of
  sigmoid((g - goal_radius_m) / soft_goal_m), g the distance to the goal (the centre of
  robots 2-5 to a saddle; robot 1 to the finish line's centerline point, counted until first
  reached) [1];
- ``p_fail``: a soft failure, 1 - prod(1 - p_i) over: a robot off the mat (before the goal),
  tracking RMS above the cluster size, not in the goal region at the end of the horizon, two
  robots closer than twice their radius; each p_i a sigmoid of its margin over
  ``soft_fail_m`` [1].

The weights ``w_time`` and ``w_fail`` are in metres (tracking-RMS equivalents).

**Parameters** keep to their intervals by reparameterisation: each is ``lo + (hi - lo)
sigmoid(u)`` when bounded above, else ``lo + softplus(u)``, and Adam works on u. ``lo`` is the
config's ``jaxnav.config.Allowed`` lower end (cluster_size: twice the robots' radius);
``hi`` is ``tune.upper[name]`` where given. A start value on the interval's edge starts just
inside it.

**Optimiser:** ``optax.chain(clip_by_global_norm(tune.clip_norm), adam(schedule))`` with a
warm-up and cosine decay of the learning rate (on u).

**Written** (``hydra.run.dir=DIR``, default ``outputs/tune/DATE/TIME``): ``history.csv`` (one row
per iteration or generation: objective, its terms, tau and gradient norm or sigma, each
parameter in its units, ``sim_steps``), ``validation/trials.parquet`` (every candidate's
held-out trials), ``validation.csv`` and ``validation.md`` (one row per candidate: success
rate with its Wilson 95% interval, tracking RMS mean with its bootstrap interval, median,
the paired verdict against the start with its p-values raw and Holm-adjusted, ``chosen``),
``tuned.yaml`` (the base overrides and the returned values, in the format of ``sweeps/``:
``python -m jaxnav.sweep sweep=DIR/tuned.yaml`` runs it as is; under ``tune:`` whether it
beat the start),
``figures/tune_history.{pdf,png}`` and ``tune.log``.

Training keys are ``fold_in(fold_in(key(tune.seed), iteration), trial)``; validation trials
are the sweep's ``fold_in(key(tune.validation_seed), trial)``, another seed (checked), so the
held-out starts and noise are never trained on.
"""

from jaxnav.tune.job import (
    configs_text,
    help_text,
    main,
    plot_history,
    run_cmaes,
    run_gradient,
    tune,
    tuned_overrides,
    write_tuned,
)
from jaxnav.tune.objective import (
    Weights,
    batch_objective,
    clip_by_percentile,
    iteration_keys,
    optimise,
    optimizer,
    tau_at,
    trial_terms,
    with_values,
)
from jaxnav.tune.settings import (
    METHODS,
    TUNABLE,
    TUNE_YAML,
    UNITS,
    Interval,
    TuneConfig,
    compose_tune,
    interval,
    split_args,
    start_value,
)
from jaxnav.tune.validation import (
    VALIDATION_COLUMNS,
    chosen_row,
    exact_objective,
    exact_results,
    family_verdicts,
    kept_iterations,
    paired_tests,
    paired_verdict,
    validate_candidates,
)

__all__ = [
    "METHODS",
    "TUNABLE",
    "TUNE_YAML",
    "UNITS",
    "VALIDATION_COLUMNS",
    "Interval",
    "TuneConfig",
    "Weights",
    "batch_objective",
    "chosen_row",
    "clip_by_percentile",
    "compose_tune",
    "configs_text",
    "exact_objective",
    "exact_results",
    "family_verdicts",
    "help_text",
    "interval",
    "iteration_keys",
    "kept_iterations",
    "main",
    "optimise",
    "optimizer",
    "paired_tests",
    "paired_verdict",
    "plot_history",
    "run_cmaes",
    "run_gradient",
    "split_args",
    "start_value",
    "tau_at",
    "trial_terms",
    "tune",
    "tuned_overrides",
    "validate_candidates",
    "with_values",
    "write_tuned",
]
