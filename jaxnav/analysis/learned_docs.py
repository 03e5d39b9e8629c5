"""Regenerate the learned controller's documented results (``docs/learned-controller.md``).

``python -m analysis.learned_docs [--out DIR] [--trials N] [--ship]``

1. ``python -m jaxnav.learn`` on its defaults into ``DIR/train`` (default
   ``runs/learned_docs``), unless it finished there;
2. with ``--ship``: its ``conf/controller/learned.yaml`` and ``learned.npz`` become
   ``conf/controller/``'s;
3. the learned policy, the paper's law and the saturated proportional laws on the paper's
   four experiments under ``noise=paper`` and ``noise=calibrated`` (``DIR/experiments``),
   then on what training never saw (``DIR/fields``: the shipped non-paper fields; ``DIR/size``:
   exp 4 with another cluster size; ``DIR/noise2``: the calibrated noise's random effects
   doubled), N held-out trials each (N = 200, seed 2000: neither the training's 0 nor the
   selection's 1000); each sweep runs the trained policy of ``DIR/train`` (``--config-dir``);
4. the second approach, the same search on a wider mix (``VARIANTS``, ``DIR/train_randomised``),
   on the held-out fields (``DIR/randomised``);
5. rewrites the page's generated blocks (``jaxnav.analysis.blocks``): ``training``,
   ``experiments``, ``generalisation``, ``randomised``, and copies the training's history figure to
   ``docs/figures/``. A step whose output is already in ``DIR`` is not
   run again.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import yaml

from jaxnav import cli
from jaxnav.analysis import blocks, docs_runs
from jaxnav.engine import config, runner, stats
from jaxnav.learn import job
from jaxnav.tune.validation import pair_verdicts

if TYPE_CHECKING:
    from collections.abc import Sequence

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "learned-controller.md"
FIGURES = ROOT / "docs" / "figures"
SCRIPT = "learned_docs"
SEED = 2000
LAWS = ("paper", "proportional", "learned")
# The calibrated noise's random effects, doubled for the robustness check (latencies kept:
# the link's delay is a fixed property of the testbed's network, not a noise amplitude).
DOUBLED = (
    "sensor_sigma",
    "banding_sigma",
    "tracking_sigma_x_m",
    "tracking_sigma_y_m",
    "tracking_sigma_theta_rad",
    "dropout_prob",
    "footprint_m",
    "wheel_radius_sigma",
    "motor_gain_sigma",
    "slip_sigma",
    "sensor_gain_sigma",
    "sensor_offset_sigma",
)


# The second approach: the same search on a wider mix (domain randomisation): other cluster
# sizes on the paper's fields, and a Gaussian ridge on a sloped floor.
VARIANTS = [
    "scenario=exp1 cluster_size=0.5",
    "scenario=exp2 cluster_size=0.5",
    "scenario=exp3 cluster_size=0.6",
    "scenario=exp4 cluster_size=0.7",
    "scenario=exp4 field=ridge field.slope=[0.0,0.06]",
]


def variants_override() -> str:
    """The learner's override ``learn.variants=[...]`` of ``VARIANTS``, each quoted."""
    return "learn.variants=[" + ",".join(f"'{v}'" for v in VARIANTS) + "]"


def train(out: Path, args: Sequence[str] = ()) -> Path:
    """The learner's run in ``out`` with ``args`` (run unless it finished there).

    Args:
        out: the learner's output directory; finished when it holds ``validation.csv``.
        args: overrides of ``python -m jaxnav.learn`` (e.g. ``variants_override()``);
            none: its defaults.

    Returns:
        ``out``.
    """
    if not (out / "validation.csv").exists():
        job.learn(list(args), out)
    return out


def doubled_noise() -> list[str]:
    """Overrides that double ``noise=calibrated``'s random effects (``DOUBLED``)."""
    nz = config.compose(["noise=calibrated"]).noise
    return [f"noise.{k}={config.exact(2 * float(nz[k]))}" for k in DOUBLED]


def conditions(trained: Path, trials: int) -> dict[str, list[str]]:
    """Each comparison sweep's overrides.

    Args:
        trained: the learner's run directory, whose ``conf/`` goes first on Hydra's search
            path (so ``controller=learned`` is its trained policy).
        trials: held-out trials per grid point (seed ``SEED``).

    Returns:
        Sweep name (``experiments``, ``fields``, ``size``, ``noise2``) -> its overrides, each
        comparing the laws of ``LAWS`` without records or figures.
    """
    common = [
        f"hydra.searchpath=[file://{(trained / 'conf').resolve()}]",
        f"controller={','.join(LAWS)}",
        f"trials={trials}",
        f"seed={SEED}",
        "record=0",
        "figures=false",
    ]
    return {
        "experiments": [*common, "scenario=exp1,exp2,exp3,exp4", "noise=paper,calibrated"],
        "fields": [*common, "field=ridge,two_bumps,image_trench", "noise=calibrated"],
        "size": [*common, "scenario=exp4", "cluster_size=0.7", "noise=calibrated"],
        "noise2": [*common, "scenario=exp1,exp2,exp3,exp4", "noise=calibrated", *doubled_noise()],
    }


def sweep(out: Path, overrides: list[str]) -> pd.DataFrame:
    """The rows of the sweep in ``out`` (run unless it finished there).

    Args:
        out: the sweep's output directory; finished when it holds ``results.parquet``.
        overrides: the sweep's overrides (``conditions``).

    Returns:
        Its ``results.parquet``.
    """
    if not (out / "results.parquet").exists():
        runner.run_sweep(overrides, out)
    return pd.read_parquet(out / "results.parquet")


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def table(rows: pd.DataFrame, by: list[str], laws: tuple[str, ...] = LAWS) -> str:
    """Per condition (the columns ``by``) and law: success with its Wilson 95 % interval,
    tracking RMS, median time to goal, mean formation RMS; the learned policy's paired verdict
    against the paper's law and against the proportional laws (each table one family).

    Args:
        rows: a comparison sweep's rows, each law's on the same trials (columns
            ``controller``, ``trial``, ``t_goal_s`` and those of ``by``).
        by: the columns that name a condition; empty: one condition, ``all``.
        laws: the controllers, in the table's order, ``"learned"`` among them; the learned
            policy's verdict is against each of the others.

    Returns:
        The table as Markdown: tracking RMS and the mean of d_2-d_5's RMS in mm, time to
        goal in s; each verdict with the mean tracking difference [mm] and its interval, and the
        trials won and lost.
    """
    groups = rows.groupby(by, sort=False) if by else [((), rows)]
    keyed = []
    for key, g in groups:
        key = key if isinstance(key, tuple) else (key,)
        keyed.append((key, {c: d.sort_values("trial") for c, d in g.groupby("controller")}))
    refs = [law for law in laws if law != "learned"]
    pairs = [(by_law[ref], by_law["learned"]) for _, by_law in keyed for ref in refs]
    verdicts = iter(pair_verdicts(pairs))
    lines = [
        f"| {' | '.join(by) or 'condition'} | law | success [Wilson 95%] | "
        "tracking RMS mean (mm) | median time to goal (s) | mean d_i RMS (mm) | "
        "learned vs this law |",
        "|" + "---|" * (len(by or [0]) + 6),
    ]
    for key, by_law in keyed:
        against = {ref: next(verdicts) for ref in refs}
        for law in laws:
            df = by_law[law]
            s = stats.summarize_group(df)
            d_rms = np.nanmean([s[f"rms_d{i}_mean_m"] for i in (2, 3, 4, 5)])
            if law == "learned":
                vs = ""
            else:
                v = against[law]
                vs = (
                    f"{v['verdict']} ({1e3 * v['tracking_diff_mean_m']:+.1f} mm "
                    f"[{1e3 * v['tracking_diff_lo_m']:+.1f}, "
                    f"{1e3 * v['tracking_diff_hi_m']:+.1f}], "
                    f"{v['wins']}/{v['losses']} trials won/lost)"
                )
            lines.append(
                f"| {' | '.join(map(str, key)) or 'all'} | {law} | {_pct(s['success_rate'])}% "
                f"[{_pct(s['success_lo'])}, {_pct(s['success_hi'])}] | "
                f"{1e3 * s['tracking_rms_mean_m']:.1f} | {s['t_goal_median_s']:.1f} | "
                f"{1e3 * d_rms:.1f} | {vs} |"
            )
    return "\n".join(lines)


def training_block(trained: Path) -> str:
    """The training's sentence: generations, weights, training and total time, the machine,
    and the learner's own held-out verdict.

    Args:
        trained: the learner's run directory (its ``timing.yaml``, ``history.csv``,
            ``validation.csv`` and ``validation/``).
    """
    timing = yaml.safe_load((trained / "timing.yaml").read_text())
    history = pd.read_csv(trained / "history.csv")
    valid = pd.read_csv(trained / "validation.csv")
    _, verdict = job.overall(valid)
    machine = docs_runs.machine(trained / "validation")
    return (
        f"`python -m jaxnav.learn` on its defaults: {len(history)} generations, "
        f"{timing['weights']} weights; {timing['train_s']:.0f} s of training "
        f"({timing['cluster_steps']:.3g} simulated cluster-steps) and {timing['total_s']:.0f} s "
        f"from nothing to the validated policy, on a {machine}"
        f" (jaxnav commit {timing['git_commit'][:7]}). Its own held-out validation "
        f"({timing['validation_trials']} trials per experiment, seed 1000): {verdict}."
    )


def write_page(out: Path, trials: int) -> None:
    """Run the comparison sweeps and the second approach (steps 3-4 of the module's
    docstring) unless they finished, copy the training's history figure and rewrite the
    page's blocks.

    Args:
        out: the script's output directory (``DIR``), the trained policy in ``out/train``.
        trials: held-out trials per grid point of each comparison sweep.
    """
    trained = out / "train"
    shutil.copy(trained / "figures" / "learn_history.png", FIGURES / "learn_history.png")
    runs = {name: sweep(out / name, o) for name, o in conditions(trained, trials).items()}
    blocks.replace_block(PAGE, SCRIPT, "training", training_block(trained))
    blocks.replace_block(
        PAGE, SCRIPT, "experiments", table(runs["experiments"], ["noise", "scenario"])
    )
    fields = runs["fields"].assign(condition=lambda d: "field=" + d["field"])
    size = runs["size"].assign(condition="exp4, cluster_size=0.7 m")
    noise2 = runs["noise2"].assign(condition=lambda d: d["scenario"] + ", noise doubled")
    general = pd.concat([fields, size, noise2], ignore_index=True)
    blocks.replace_block(PAGE, SCRIPT, "generalisation", table(general, ["condition"]))
    wider = train(out / "train_randomised", [variants_override()])
    held_out = sweep(
        out / "randomised",
        [
            f"hydra.searchpath=[file://{(wider / 'conf').resolve()}]",
            "controller=paper,learned",
            "field=two_bumps,image_trench",
            "noise=calibrated",
            f"trials={trials}",
            f"seed={SEED}",
            "record=0",
            "figures=false",
        ],
    )
    timing = yaml.safe_load((wider / "timing.yaml").read_text())
    blocks.replace_block(
        PAGE,
        SCRIPT,
        "randomised",
        f'`python -m jaxnav.learn "{variants_override()}"`: {timing["total_s"]:.0f} s from '
        f"nothing to the validated policy ({timing['cluster_steps']:.3g} cluster-steps); on "
        "the held-out fields, under `noise=calibrated`:\n\n"
        + table(
            held_out.assign(condition=lambda d: "field=" + d["field"]),
            ["condition"],
            ("paper", "learned"),
        ),
    )


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR``, ``--trials N``
    (default 200, at least 1), ``--ship``; prints the page's path.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / SCRIPT, help="output directory")
    ap.add_argument("--trials", type=int, default=200, help="held-out trials per point")
    ap.add_argument("--ship", action="store_true", help="copy the trained controller to conf/")
    args = ap.parse_args(argv)
    runner.use_all_cpu_cores()
    runner.use_compilation_cache()
    if args.trials < 1:
        ap.error(f"--trials {args.trials}: not allowed; --trials must be >= 1")
    with cli.cli_errors(__spec__.name):
        trained = train(args.out / "train")
        if args.ship:
            for name in ("learned.yaml", "learned.npz"):
                shutil.copy(
                    trained / "conf" / "controller" / name, config.CONF_DIR / "controller" / name
                )
        write_page(args.out, args.trials)
    print(PAGE)


if __name__ == "__main__":
    main()
