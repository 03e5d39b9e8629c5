"""Calibrate the model to a testbed: ``python -m jaxnav.calibrate``.

Fits chosen parameters (``params=[noise.latency_jitter_s, robot.v_max_m_s, ...]``, each within
the physically plausible range ``conf/calibrate.yaml`` gives it) to measured per-trial errors:
by default the paper's Tables 1-8 (``jaxnav/analysis/paper_values.yaml``: five tracking RMS
errors and one trial's seven formation errors per experiment), or a lab's own CSV of trials
(``targets=FILE.csv``: one row per trial, a ``scenario`` column naming a ``conf/scenario``
choice, and metric columns named as in ``results.parquet``, e.g. ``tracking_rms_m``,
``rms_d4_m``). One parameter set serves every experiment: one testbed.

**The distance.** Each measured value ``y`` of a metric in a scenario is scored against the
simulated distribution of that metric by the continuous ranked probability score,
``CRPS = E|X - y| - E|X - X'| / 2`` (X, X' independent simulated trials; the unbiased
ensemble estimator), divided by the mean measured value of that metric and scenario so that
metrics of different units count alike; the loss is the mean, over the kinds of measurement
(tracking errors, formation errors, and each other metric such as exp 4's time to reach its
saddle), of the mean over their measured values, plus ``w_fail`` times the fraction of
simulated trials that diverged, left the mat, never acquired the feature or never reached
their goal (the paper's trials all did).

CRPS is a proper scoring rule (its expectation is smallest when the simulated distribution
is the one the measurements come from), it needs no density estimate,
and it is defined for one measured value (a formation table) as for five (the tracking
tables): a likelihood would need a density of the simulated errors from a few dozen trials, and
a quantile distance quantiles that five values do not have. (Scoring rules of ensembles are a
few lines of NumPy; no library of the project's dependencies has them.)

**The search.** CMA-ES (``jaxnav.population.cma_minimize``) in the unit box of the ranges;
each generation's candidates x scenarios run as one batch of the exact simulator, every
candidate on the same trial keys (common random numbers: candidates differ by their values,
not by their dice), compiled once for the whole fit.

**A posterior** (``calibrate.method=abc``, ``jaxnav.calibrate.posterior``): rejection ABC
on the same loss, ``abc_samples`` sets from the prior (uniform on the ranges), the
``abc_accept`` fraction of smallest loss accepted; which parameters the measurements pin
down, each value's posterior predictive rank, and the values no set within the ranges
reaches. The point it validates and writes as ``calibrated.yaml`` is its set of smallest
loss.

**Outputs** (``hydra.run.dir=DIR``, default ``outputs/calibrate/DATE/TIME``):
``calibrated.yaml`` (a ``noise`` group preset that sets everything the fit changed, robot and
controller keys too: copy it to ``conf/noise/`` and run ``noise=NAME``), ``sweep.yaml`` (a
sweep file that ``python -m jaxnav.sweep sweep=DIR/sweep.yaml`` runs as is), ``history.csv``
and ``figures/calibrate_history.{pdf,png}``, and ``validation.csv`` / ``validation.md``: every
target value's percentile rank in the simulated distribution of the start and of the fit, on
``validation_trials`` held-out trials per scenario (trial indices no fit trial uses).
``holdout=exp3`` leaves a scenario out of the fit and reports its ranks among the rest.
With ``calibrate.method=abc``, ``history.csv`` holds every prior set with its loss and
whether it was accepted, ``posterior.csv`` each parameter's prior and posterior,
``predictive.csv`` each target value's posterior predictive rank and best rank, and
``posterior.md`` both with the summary.

The package: ``settings`` (the keys), ``targets`` (what is fitted), ``distance`` (the CRPS and
the percentile ranks), ``candidates`` (a generation as one batch), ``posterior`` (the ABC
posterior and its checks) and ``job`` (the command).
"""

from jaxnav.calibrate.candidates import Batch
from jaxnav.calibrate.distance import crps, excluded, kind, loss, percentile_ranks
from jaxnav.calibrate.job import (
    calibrate,
    help_text,
    main,
    plot_history,
    preset_text,
    summary_lines,
    sweep_text,
    validation_table,
)
from jaxnav.calibrate.settings import (
    CALIBRATE_YAML,
    FORMATION,
    HELD_OUT_TRIAL0,
    METRICS,
    CalibrateConfig,
    compose_calibrate,
    split_args,
)
from jaxnav.calibrate.targets import csv_targets, load_targets, paper_targets

__all__ = [
    "CALIBRATE_YAML",
    "FORMATION",
    "HELD_OUT_TRIAL0",
    "METRICS",
    "Batch",
    "CalibrateConfig",
    "calibrate",
    "compose_calibrate",
    "crps",
    "csv_targets",
    "excluded",
    "help_text",
    "kind",
    "load_targets",
    "loss",
    "main",
    "paper_targets",
    "percentile_ranks",
    "plot_history",
    "preset_text",
    "split_args",
    "summary_lines",
    "sweep_text",
    "validation_table",
]
