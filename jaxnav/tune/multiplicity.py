"""How often the tuner's selection calls a candidate better than the start when none is:
``python -m jaxnav.tune.multiplicity [--families N] [--seed S] [--better SUCCESS FACTOR]``.

The tuner validates its kept candidates against the start on one set of held-out trials and
returns one of those called better (``jaxnav.tune.family_verdicts``): a multiple
comparison. This measures the family-wise rate of a false "better" under a synthetic null,
the start and every candidate drawn from the same distribution of per-trial outcomes, with
and without the Holm correction, and the power to find a candidate that is clearly better.

The synthetic trials (``family``) are modelled on exp 4's validation (docs/tuning.md):
a success rate of 95 % (the kept candidates' range is 89-99 %), a tracking RMS with a median
of 60 mm, a spread of 0.3 in log and, in 5 % of a run's trials, a bad stretch that makes it
e^1.5 = 4.5 times larger: a per-trial standard deviation of 0.05 m about a mean of 73 mm
(measured on exp 4: 0.05-0.11 m about 65-87 mm). Every run of a family shares one
per-trial component, half the variance of its latent outcome: the same starts and noise
(common random numbers) make the runs' results on a trial alike. A failed trial is off the
mat (``out_of_bounds``), so its tracking RMS does not count.
"""

from __future__ import annotations

import gc

import numpy as np
import pandas as pd
from scipy.stats import norm
from statsmodels.stats.proportion import proportion_confint

from jaxnav.tune.validation import family_verdicts

SUCCESS = 0.95  # the probability of a success, every run
RMS_MEDIAN_M = 0.06  # the tracking RMS of a typical trial [m]
RMS_SIGMA = 0.3  # its spread, in log
TAIL_P, TAIL_LOG = 0.05, 1.5  # a run's trial with a bad stretch, and how much larger (log)
SHARED = 0.5  # the fraction of a latent outcome's variance shared by the runs on a trial
CLEARLY_BETTER = (0.99, 0.75)  # a candidate at 99% success, tracking 25% lower


def _runs(rng: np.random.Generator, n_runs: int, n_trials: int) -> np.ndarray:
    """(n_runs, n_trials) standard normal latents, correlated ``SHARED`` within a trial."""
    shared = rng.standard_normal(n_trials)
    own = rng.standard_normal((n_runs, n_trials))
    return np.sqrt(SHARED) * shared + np.sqrt(1 - SHARED) * own


def family(
    rng: np.random.Generator,
    n_candidates: int = 6,
    n_trials: int = 200,
    better: tuple[float, float] = (SUCCESS, 1.0),
) -> tuple[pd.DataFrame, list[pd.DataFrame]]:
    """The start and ``n_candidates`` candidates on the same ``n_trials`` synthetic trials,
    every run's outcomes from the same distribution, except the first candidate's: its
    probability of a success and the factor on its tracking RMS are ``better`` (the
    default: the null). Each a frame with the columns ``jaxnav.tune.paired_tests``
    reads, rows in trial order.

    Args:
        rng: the generator the outcomes are drawn from.
        n_candidates: candidates besides the start.
        n_trials: trials per run.
        better: the first candidate's probability of a success and factor on its tracking
            RMS; the default ``(SUCCESS, 1.0)`` makes it like the others.

    Returns:
        The start's frame and the candidates' frames (``success``, ``tracking_rms_m`` [m],
        ``diverged``, ``out_of_bounds``), ``n_trials`` rows each.
    """
    n_runs = n_candidates + 1
    p_success = np.full((n_runs, 1), SUCCESS)
    p_success[1] = better[0]
    success = _runs(rng, n_runs, n_trials) < norm.ppf(p_success)
    log_rms = RMS_SIGMA * _runs(rng, n_runs, n_trials)
    log_rms += TAIL_LOG * (rng.random((n_runs, n_trials)) < TAIL_P)
    rms = RMS_MEDIAN_M * np.exp(log_rms)
    rms[1] *= better[1]
    runs = [
        pd.DataFrame(
            {
                "success": success[r],
                "tracking_rms_m": rms[r],
                "diverged": np.zeros(n_trials, bool),
                "out_of_bounds": ~success[r],
            }
        )
        for r in range(n_runs)
    ]
    return runs[0], runs[1:]


def called_better(
    n_families: int,
    seed: int = 0,
    holm: bool = True,
    n_candidates: int = 6,
    better: tuple[float, float] = (SUCCESS, 1.0),
    alpha: float = 0.05,
) -> np.ndarray:
    """(n_families, n_candidates) bool: which candidates ``family_verdicts`` calls better
    in each of ``n_families`` synthetic families (``family``, one generator seeded
    ``seed``; the same families for every ``holm``).

    Args:
        n_families: synthetic families to draw.
        seed: the generator's seed.
        holm: Holm-adjust each family (``family_verdicts``); False: each comparison alone.
        n_candidates: candidates per family, besides the start.
        better: the first candidate's probability of a success and factor on its tracking
            RMS (``family``); the default: the null.
        alpha: the significance level.

    Returns:
        (n_families, n_candidates) bool, True where a candidate is called better.
    """
    rng = np.random.default_rng(seed)
    # multipletests(method="holm") runs gc.collect() on every call; frozen, the objects
    # already there (JAX's, pandas') are not scanned each time.
    gc.freeze()
    try:
        return np.array(
            [
                [
                    v["better"]
                    for v in family_verdicts(
                        *family(rng, n_candidates, better=better), alpha, holm=holm
                    )
                ]
                for _ in range(n_families)
            ]
        )
    finally:
        gc.unfreeze()


def _rate(hits: np.ndarray) -> str:
    """A proportion of ``hits`` with its Wilson 95% interval, in percent."""
    lo, hi = proportion_confint(hits.sum(), len(hits), method="wilson")
    return f"{100 * hits.mean():.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def main(argv: list[str] | None = None) -> None:
    """``python -m jaxnav.tune.multiplicity``: print, for 5 and 6 candidates, uncorrected and
    Holm-adjusted, the rate of a false "better" under the null and the rate at which the
    ``--better`` candidate is called better, each with its Wilson 95% interval.

    Args:
        argv: the command line after the program's name; None: ``sys.argv[1:]``.
    """
    from jaxnav import cli

    ap = cli.ArgumentParser(
        prog="python -m jaxnav.tune.multiplicity", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--families", type=int, default=2000, help="synthetic families per rate")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--better",
        type=float,
        nargs=2,
        default=CLEARLY_BETTER,
        metavar=("SUCCESS", "RMS_FACTOR"),
        help="the better candidate's probability of a success and factor on its tracking RMS",
    )
    args = ap.parse_args(argv)
    better = tuple(args.better)
    print(
        f"{args.families} synthetic families of 200 trials (seed {args.seed}), start and "
        f"candidates at {100 * SUCCESS:g}% success; rates with their Wilson 95% intervals"
    )
    for n in (5, 6):
        for holm in (False, True):
            null = called_better(args.families, args.seed, holm, n).any(axis=1)
            alt = called_better(args.families, args.seed, holm, n, better)[:, 0]
            print(
                f"{n} candidates, {'Holm-adjusted' if holm else 'uncorrected'}: "
                f"false 'better' (any candidate, none better) {_rate(null)}; "
                f"a candidate at {100 * better[0]:g}% success tracking {better[1]:g} x "
                f"as much called better {_rate(alt)}"
            )


if __name__ == "__main__":
    main()
