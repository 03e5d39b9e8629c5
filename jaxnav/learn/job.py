"""The whole learning job: ``python -m jaxnav.learn`` (see ``jaxnav.learn``)."""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pandas as pd
import yaml
from omegaconf import OmegaConf

from jaxnav import cli, tracker
from jaxnav.engine import batch, config, rundir, runner, stats
from jaxnav.engine.config import Allowed, ConfigError, param
from jaxnav.engine.rundir import write_atomic
from jaxnav.learn import policy, train
from jaxnav.tune.objective import Weights
from jaxnav.tune.validation import exact_objective, pair_verdicts

log = logging.getLogger("jaxnav.learn")
log.setLevel(logging.INFO)
LEARN_YAML = config.CONF_DIR / "learn.yaml"
LAW = "jaxnav.learn.policy:mlp"
INITS = ("proportional", "random")


@dataclasses.dataclass
class LearnConfig:
    """The learner's keys (``learn.*`` on the command line; defaults in ``conf/learn.yaml``)."""

    scenarios: list[str] = dataclasses.field(
        default_factory=lambda: ["exp1", "exp2", "exp3", "exp4"]
    )
    # Further training conditions, each overrides separated by spaces ("scenario=exp4
    # cluster_size=0.7"): trained on beside the scenarios, not validated.
    variants: list[str] = dataclasses.field(default_factory=list)
    base: list[str] = dataclasses.field(default_factory=lambda: ["noise=calibrated"])
    hidden: list[int] = dataclasses.field(default_factory=lambda: [16, 16])
    feature_scale: float = param(0.1, config.POSITIVE)
    init: str = param("proportional", Allowed(choices=INITS))
    band: float = param(0.1, config.POSITIVE)
    generations: int = param(150, config.AT_LEAST_1)
    popsize: int = param(64, Allowed(4, 10**6))
    trials: int = param(4, config.AT_LEAST_1)
    duration_s: float = param(60.0, config.POSITIVE)
    sigma0: float = param(0.05, config.POSITIVE)
    seed: int = param(0, Allowed(0, 2**32 - 1))
    w_time: float = param(0.1, config.NON_NEGATIVE)
    w_fail: float = param(0.3, config.NON_NEGATIVE)
    validation_trials: int = param(200, config.AT_LEAST_1)
    validation_seed: int = param(1000, Allowed(0, 2**32 - 1))
    figures: bool = True


def compose_learn(dotlist: list[str]) -> LearnConfig:
    """``conf/learn.yaml`` over ``LearnConfig``, then ``dotlist``; every value checked
    (``ConfigError`` names a bad one).

    Args:
        dotlist: the learner's own ``KEY=VALUE`` overrides, ``learn.`` prefix removed.

    Returns:
        the learner's settings.

    Raises:
        ConfigError: if a value is not allowed (``jaxnav.cli.tool_config``), if
            ``learn.scenarios`` is empty, if ``learn.hidden`` is empty or has a width below
            1, or if ``learn.validation_seed`` equals ``learn.seed``.
    """
    lc: LearnConfig = cli.tool_config(LearnConfig, LEARN_YAML, dotlist, "learn")
    if not lc.scenarios:
        raise ConfigError("learn.scenarios=[]: nothing to train on; name conf/scenario choices")
    if not lc.hidden or min(lc.hidden) < 1:
        raise ConfigError(f"learn.hidden={lc.hidden}: layer widths must be >= 1, at least one")
    cli.check_seeds("learn", lc.seed, lc.validation_seed)
    return lc


def write_controller(out: Path, flat: np.ndarray, lc: LearnConfig, note: str) -> Path:
    """``out/conf/controller/learned.yaml`` and its weights ``learned.npz`` beside it: the
    policy as a controller file (``python -m jaxnav.sweep --config-dir out/conf
    controller=learned``; a directory of its own: Hydra would take the run directory's
    other folders, ``figures/``, for config groups). Both are written atomically; the
    bounds are the paper's setpoints.

    Args:
        out: the run directory.
        flat: (D,) the policy's flat weights (written as float32).
        lc: the learner's settings (``hidden``, ``feature_scale``).
        note: text written at the top of the YAML file, each line a comment.

    Returns:
        the path of ``learned.yaml``.
    """
    where = out / "conf" / "controller"
    where.mkdir(parents=True, exist_ok=True)
    weights = policy.unflatten(np.asarray(flat, np.float32), tuple(lc.hidden))
    with open(where / ".learned.npz.tmp", "wb") as f:
        np.savez(f, **weights)
    (where / ".learned.npz.tmp").replace(where / "learned.npz")
    paper = config.compose([]).controller
    body = {
        "law": LAW,
        "params": {
            "weights": "learned.npz",
            "feature_scale": lc.feature_scale,
            "v_long_m_s": float(paper.v_x),
            "v_lat_m_s": float(paper.v_y),
            "omega_rad_s": float(paper.omega_z),
        },
    }
    text = "".join(f"# {line}\n" for line in note.splitlines()) + yaml.safe_dump(
        body, sort_keys=False
    )
    write_atomic(where / "learned.yaml", text)
    return where / "learned.yaml"


def learn(argv: list[str], out_dir: str | Path | None = None) -> dict:
    """Run the learner as the command line does: bad input is refused (``ConfigError``)
    before anything is written or compiled.

    Args:
        argv: the command line's overrides: the model's, ``learn.KEY=VALUE`` and
            ``hydra.run.dir=DIR``.
        out_dir: the output directory; None: ``hydra.run.dir``, else
            ``outputs/learn/DATE/TIME``.

    Returns:
        ``out`` (the run directory), ``history`` (one row per generation), ``validation``
        (``verdict_table``'s table) and ``trials`` (the held-out sweep's rows), DataFrames
        but ``out``; ``better`` (bool) and ``verdict`` (a sentence, ``overall``);
        ``train_s`` (the search's seconds in this process) and ``controller`` (the path of
        ``learned.yaml``).
    """
    model, own, run_dir = cli.split_tool_args(argv, "learn")
    lc = compose_learn(own)
    hidden = tuple(lc.hidden)
    conditions = [[f"scenario={sc}"] for sc in lc.scenarios] + [v.split() for v in lc.variants]
    horizon_s = f"duration_s={lc.duration_s:g}"
    # bad input: refused before anything is written or compiled
    first, *_ = [config.compose([*lc.base, *c, *model, horizon_s]) for c in conditions]
    tracker.check([*lc.base, *model])
    out = cli.tool_output(out_dir, run_dir, "learn")
    rundir.write_record(out, "learn", argv, first, lc)
    with rundir.log_file(out / "learn.log", log):
        t0 = time.perf_counter()
        x0 = (
            train.imitate(hidden, lc.seed, lc.band / lc.feature_scale)
            if lc.init == "proportional"
            else policy.glorot(jax.random.key(lc.seed), hidden)
        )
        write_controller(out, x0, lc, "the search's start")
        user = [f"hydra.searchpath=[file://{(out / 'conf').resolve()}]", *model]
        cfgs = [
            config.compose([*lc.base, *c, "controller=learned", *user, horizon_s])
            for c in conditions
        ]
        base, static = batch.stack_grid([config.build(c) for c in cfgs])
        law, n_scen = static.law.name, len(cfgs)
        w = Weights(lc.w_time, lc.w_fail)
        n_points = lc.popsize * n_scen
        run = runner.Runner(
            static,
            lc.seed,
            False,
            train.with_weights(base, np.stack([x0] * lc.popsize), hidden, law),
        )
        chunk = run.chunk_size(n_points * lc.trials, n_points * lc.trials)
        horizon = static.n_steps * static.dt_s

        def evaluate(X: np.ndarray, g: int) -> np.ndarray:
            run.set_grid(train.with_weights(base, X, hidden, law))
            gi = np.repeat(np.arange(n_points), lc.trials)
            ti = np.tile(g * lc.trials + np.arange(lc.trials), n_points)
            res = {
                k: np.asarray(v).reshape(lc.popsize, -1) for k, v in run(gi, ti, chunk)[0].items()
            }
            return exact_objective(res, horizon, w).mean(axis=1)

        bar = runner.progress_bar(lc.generations, desc="learn", unit="generation")
        rows = []

        def progress(row):
            rows.append(row)
            write_atomic(out / "history.csv", pd.DataFrame(rows))  # so far (this process's)
            bar.update()
            log.info(
                "learn: generation %3d  J mean %.4f best %.4f  sigma %.3g  (%.0f s)",
                row["generation"],
                row["mean_loss"],
                row["best_loss"],
                row["sigma"],
                time.perf_counter() - t0,
            )

        log.info(
            "learn: %d weights (hidden %s), %d generations of %d candidates x %d scenarios x "
            "%d trials x %d steps",
            x0.size,
            list(hidden),
            lc.generations,
            lc.popsize,
            n_scen,
            lc.trials,
            static.n_steps,
        )
        found = train.search(
            evaluate,
            x0,
            lc.sigma0,
            lc.generations,
            lc.popsize,
            lc.seed,
            out / "checkpoint.pkl",
            progress,
        )
        bar.close()
        train_s = time.perf_counter() - t0
        history = pd.DataFrame(found["history"])
        steps = n_points * lc.trials * static.n_steps
        history["sim_steps"] = (history["generation"] + 1) * steps
        write_atomic(out / "history.csv", history)
        log.info("learn: trained in %.1f s, %d cluster-steps", train_s, len(history) * steps)
        yaml_path = write_controller(out, found["mean"], lc, "the search's last mean")
        table, trials = validate(out, lc, model)
        better, verdict = overall(table)
        write_controller(
            out, found["mean"], lc, f"python -m jaxnav.learn {' '.join(argv)}\n{verdict}"
        )
        write_atomic(out / "validation.csv", table)
        write_atomic(out / "validation.md", table.to_markdown(index=False, floatfmt=".4g") + "\n")
        timing = {
            "train_s": train_s,  # of this process (a resumed run: its remaining generations)
            "total_s": time.perf_counter() - t0,
            "cluster_steps": int(history["sim_steps"].iloc[-1]),
            "weights": int(x0.size),
            "validation_trials": lc.validation_trials,
            "git_commit": str(rundir.provenance()["git_commit"]),
        }
        write_atomic(out / "timing.yaml", yaml.safe_dump(timing, sort_keys=False))
        if lc.figures:
            plot_history(history, out / "figures" / "learn_history")
        log.info("learn: %s", verdict)
        log.info("learn: done in %.1f s", time.perf_counter() - t0)
    rundir.write_outcome(out, "learn", verdict=verdict, better=bool(better))
    tracker.log_run(out)
    return {
        "out": out,
        "history": history,
        "validation": table,
        "trials": trials,
        "better": better,
        "verdict": verdict,
        "train_s": train_s,
        "controller": yaml_path,
    }


def validate(out: Path, lc: LearnConfig, model: list[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The learned policy and the paper's law on the same held-out trials of every scenario
    (a sweep of ``controller=paper,learned``, seed ``validation_seed``, each scenario's own
    duration, into ``out/validation``), and the paired verdict per scenario (the scenarios
    one family, Holm).

    Args:
        out: the run directory, whose ``conf/`` holds the learned controller.
        lc: the learner's settings (``base``, ``scenarios``, ``validation_trials``,
            ``validation_seed``).
        model: the command line's overrides of the simulated model.

    Returns:
        ``verdict_table``'s table and the sweep's results rows (one per trial).
    """
    rows, _ = runner.run_sweep(
        [
            *lc.base,
            f"hydra.searchpath=[file://{(out / 'conf').resolve()}]",
            *model,
            f"scenario={','.join(lc.scenarios)}",
            "controller=paper,learned",
            f"trials={lc.validation_trials}",
            f"seed={lc.validation_seed}",
            "record=0",
            "figures=false",
        ],
        out / "validation",
    )
    if "scenario" not in rows:  # one scenario: not a sweep axis
        rows = rows.assign(scenario=lc.scenarios[0])
    return verdict_table(rows, lc.scenarios), rows


def verdict_table(rows: pd.DataFrame, scenarios: list[str]) -> pd.DataFrame:
    """Per scenario, the paper's law's and the learned policy's summary of the same trials,
    with the learned policy's paired verdict (the scenarios one family, Holm).

    Args:
        rows: a sweep's results with ``scenario``, ``controller`` (``paper`` and
            ``learned``) and ``trial`` columns.
        scenarios: the scenarios, in the table's order.

    Returns:
        two rows per scenario (``paper``, then ``learned``): ``jaxnav.engine.stats``'s
        summary (``t_goal_median_s`` [s] among it), and ``better`` and ``verdict`` (the paper's row:
        False and ``reference``).
    """
    by = {k: g.sort_values("trial") for k, g in rows.groupby(["scenario", "controller"])}
    pairs = [(by[s, "paper"], by[s, "learned"]) for s in scenarios]
    table = []
    for s, (paper, mine), v in zip(scenarios, pairs, pair_verdicts(pairs), strict=True):
        for name, df in (("paper", paper), ("learned", mine)):
            table.append(
                {
                    "scenario": s,
                    "controller": name,
                    **stats.summarize_group(df),
                    **(v if name == "learned" else {"better": False, "verdict": "reference"}),
                }
            )
    return pd.DataFrame(table)


def overall(table: pd.DataFrame) -> tuple[bool, str]:
    """Is the learned policy better than the paper's law, from ``validate``'s table:
    better in some scenario and worse in none; and the verdict as a sentence.

    Args:
        table: ``verdict_table``'s table.

    Returns:
        (better, the verdict as a sentence naming each scenario's verdict).
    """
    mine = table[table.controller == "learned"]
    better = bool(mine.better.any() and not mine.verdict.str.startswith("worse").any())
    each = "; ".join(f"{s}: {v}" for s, v in zip(mine.scenario, mine.verdict, strict=True))
    if better:
        return True, f"the learned policy is better than the paper's law ({each})"
    return (
        False,
        f"the learned policy is not better than the paper's law: keep the paper's ({each})",
    )


def plot_history(history: pd.DataFrame, stem: Path) -> list[Path]:
    """The objective (mean and best of each generation) and sigma over the generations.

    Args:
        history: the search's history (``generation``, ``mean_loss``, ``best_loss``,
            ``sigma`` columns).
        stem: the figure's path without suffix.

    Returns:
        the files written (``jaxnav.analysis.style.save``).
    """
    from jaxnav.analysis import style

    fig, (a, b) = style.figure(1, 2, width_in=style.PAGE_IN, height_in=2.2)
    a.plot(history.generation, history.mean_loss, label="mean")
    a.plot(history.generation, history.best_loss, label="best")
    a.set(xlabel="generation", ylabel="objective J [m]")
    a.legend()
    b.plot(history.generation, history.sigma)
    b.set(xlabel="generation", ylabel="sigma", yscale="log")
    return style.save(fig, stem)


def help_text(argv: list[str]) -> str:
    """``--help``: the usage, the learner's keys with the values ``argv`` gives them.

    Args:
        argv: the command line, Hydra's flags removed.

    Returns:
        the help text.
    """
    return cli.tool_help(
        "python -m jaxnav.learn [--help] [--config-dir DIR] [overrides] [learn.KEY=VALUE ...]",
        sys.modules[__package__].__doc__.split("\n\n")[1],
        OmegaConf.structured(compose_learn(cli.split_tool_args(argv, "learn")[1])),
        LearnConfig,
        "learn",
    )


def configs_text(argv: list[str]) -> str:
    """``--cfg job``: the learner's composed config.

    Args:
        argv: the command line, Hydra's flags removed.

    Returns:
        the learner's settings as YAML.
    """
    return OmegaConf.to_yaml(
        OmegaConf.structured(compose_learn(cli.split_tool_args(argv, "learn")[1]))
    )


def main(argv: list[str] | None = None) -> None:
    """``python -m jaxnav.learn``: run the learner (``jaxnav.cli.tool_main``: ``--help``,
    ``--cfg job`` and ``--info`` answered instead; bad input one line on stderr and exit
    status 2), then print the validation table, the verdict and the controller file's path.

    Args:
        argv: the command line; None: ``sys.argv[1:]``.
    """
    logging.basicConfig(level=logging.WARNING, format="[%(name)s] %(message)s")
    done = cli.tool_main(
        "jaxnav.learn", sys.argv[1:] if argv is None else argv, help_text, configs_text, learn
    )
    if done is None:
        return
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(done["validation"].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(done["verdict"])
    print(done["controller"])
