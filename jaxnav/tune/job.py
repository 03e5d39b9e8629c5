"""The whole tuning job: ``python -m jaxnav.tune`` (its outputs are listed in
``jaxnav.tune``)."""

from __future__ import annotations

import logging
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import yaml
from omegaconf import OmegaConf

from jaxnav import cli, tracker
from jaxnav.engine import config, population, rundir
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import NOT_SWEPT, override_key, parse
from jaxnav.engine.rundir import write_atomic
from jaxnav.model import rollout
from jaxnav.model.rollout import Params
from jaxnav.tune.objective import Weights, batch_objective, iteration_keys, optimise
from jaxnav.tune.settings import (
    TUNABLE,
    Interval,
    TuneConfig,
    compose_tune,
    interval,
    key_of,
    split_args,
    start_value,
    unit_of,
)
from jaxnav.tune.validation import (
    VALIDATION_COLUMNS,
    exact_objective,
    exact_results,
    kept_iterations,
    validate_candidates,
)

if TYPE_CHECKING:
    from collections.abc import Callable

# ---------------------------------------------------------------------------------------------
# The whole job


log = logging.getLogger("jaxnav.tune")  # its level: jaxnav.tune.settings


def tuned_overrides(base: list[str], names: list[str], values: np.ndarray) -> list[str]:
    """The base overrides, then ``key=value`` of each tuned parameter (these win).

    Args:
        base: the simulated config's overrides; those of a tuned key are dropped.
        names: the tuned parameters.
        values: (k,) their values [natural units], in ``names``' order.

    Returns:
        The overrides of the tuned configuration.
    """
    keys = {key_of(n) for n in names}
    kept = [o for o in base if o.split("=", 1)[0] not in keys]
    return kept + [f"{key_of(n)}={config.exact(v)}" for n, v in zip(names, values, strict=True)]


def write_tuned(path: Path, overrides: list[str], header: str, about: dict | None = None) -> None:
    """``tuned.yaml`` in the format of ``sweeps/`` (the sweep reads only ``overrides``;
    ``about`` goes under the key ``tune``), written atomically.

    Args:
        path: the file to write.
        overrides: the tuned configuration's overrides (``tuned_overrides``).
        header: lines written first, each as a ``#`` comment.
        about: the tuner's notes (method, whether it beat the start, ...); None or empty:
            no ``tune`` key.
    """
    text = "".join(f"# {line}\n" for line in header.splitlines())
    body = {"overrides": overrides, **({"tune": about} if about else {})}
    write_atomic(path, text + yaml.safe_dump(body, sort_keys=False))


def plot_history(history: pd.DataFrame, names: list[str], stem: Path) -> list[Path]:
    """Objective (with its terms and tau) and each parameter over the iterations (CMA-ES:
    the generations, the search distribution's mean), one panel each, two columns.

    Args:
        history: the tuner's history (``run_gradient``, ``run_cmaes``): ``iteration``,
            ``objective``, ``tracking_rms_m``, ``tau`` (gradient) or ``sigma`` (CMA-ES),
            and a column per parameter.
        names: the parameters, a panel each.
        stem: the figure's path without suffix.

    Returns:
        The files written, ``stem.pdf`` and ``stem.png``.
    """
    from jaxnav.analysis import style

    n_panels = 1 + len(names)
    ncols = 2 if n_panels > 1 else 1
    nrows = -(-n_panels // ncols)
    fig, axes = style.figure(
        nrows, ncols, width_in=style.PAGE_IN, height_in=1.6 * nrows + 0.3, squeeze=False
    )
    it = history["iteration"]
    population = "sigma" in history  # CMA-ES: generations, the population's mean J
    step = "generation" if population else "iteration"
    ax = axes.flat[0]
    ax.plot(it, history["objective"], label="objective J")
    ax.plot(it, history["tracking_rms_m"], label="tracking RMS [m]")
    ax.set(xlabel=step, ylabel="J, population mean [m]" if population else "J, training batch [m]")
    if "tau" in history:  # the gradient method's temperature
        twin = ax.twinx()
        twin.semilogy(it, history["tau"], color=style.REFERENCE, ls=":", label="tau")
        twin.set_ylabel("tau [scalar units]")
        twin.spines["right"].set_visible(True)
    ax.legend(loc="upper left")
    for k, n in enumerate(names):
        a = axes.flat[k + 1]
        a.plot(it, history[n], color=style.PALETTE[(k + 2) % len(style.PALETTE)])
        a.set(
            xlabel=step,
            ylabel=f"{n} [{unit_of(n)}]" + (", search mean" if population else ""),
        )
    for a in list(axes.flat)[n_panels:]:
        a.set_visible(False)
    return style.save(fig, stem)


def run_gradient(
    tc: TuneConfig,
    names: tuple[str, ...],
    intervals: list[Interval],
    x0: np.ndarray,
    params: Params,
    static: rollout.Static,
    w: Weights,
    progress: Callable[[dict], None] | None,
) -> tuple[pd.DataFrame, np.ndarray, list[str]]:
    """Adam through the smoothed simulator (``params``: the training config).

    Args:
        tc: the tuner's settings.
        names: the tuned parameters (k of them).
        intervals: their intervals, in ``names``' order.
        x0: (k,) the start [natural units].
        params: the training config's parameters (``tune.train_overrides`` applied).
        static: its static settings.
        w: the objective's weights and widths.
        progress: called with each iteration's history row (``optimise``); None: not.

    Returns:
        The history (``optimise``'s, the parameters' columns named, with ``sim_steps``),
        the kept iterates (K, k) [natural units] (``kept_iterations``; the last the final
        parameters) and their labels (``iteration I``).
    """
    u0 = np.array([iv.inverse(x) for iv, x in zip(intervals, x0, strict=True)], np.float32)

    def to_natural(u):
        return jnp.stack([iv.forward(u[i]) for i, iv in enumerate(intervals)])

    def loss(theta, tau, i):
        keys = iteration_keys(tc.seed, 0 if tc.crn else i, tc.batch)
        return batch_objective(
            theta,
            tau,
            keys,
            params,
            names,
            static,
            w,
            tc.remat,
            tc.truncate_steps,
            tc.clip_percentile,
        )

    u, history = optimise(loss, u0, tc, to_natural, progress)
    history = history.rename(columns=dict(enumerate(names)))
    history["sim_steps"] = (history["iteration"] + 1) * tc.batch * static.n_steps
    final = np.asarray(to_natural(jnp.asarray(u)), np.float64)
    kept = kept_iterations(tc.iterations, tc.candidates)
    thetas = np.stack(
        [
            final if i == tc.iterations else history.loc[i, list(names)].to_numpy(np.float64)
            for i in kept
        ]
    )
    return history, thetas, [f"iteration {i}" for i in kept]


def run_cmaes(
    tc: TuneConfig,
    names: tuple[str, ...],
    intervals: list[Interval],
    x0: np.ndarray,
    params: Params,
    static: rollout.Static,
    w: Weights,
    progress: Callable[[dict], None],
) -> tuple[pd.DataFrame, np.ndarray, list[str]]:
    """CMA-ES (``jaxnav.population.cma_minimize``) on the exact simulator ``params``:
    each generation is one batch of ``popsize x batch`` trials, every candidate on the
    generation's same trials, scored by ``exact_objective``.

    Args:
        tc: the tuner's settings (``sigma0``, ``popsize``, ``iterations`` generations,
            ``batch``, ``seed``, ``candidates``).
        names: the tuned parameters (k of them).
        intervals: their intervals, in ``names``' order; every ``hi`` finite (the search
            box).
        x0: (k,) the start [natural units], the search distribution's first mean.
        params: the exact simulator's parameters.
        static: its static settings.
        w: the objective's weights.
        progress: called after each generation with ``iteration`` (the generation),
            ``objective`` (the population's mean), ``tau`` (0) and the generation's best
            candidate by parameter index.

    Returns:
        The history (one row per generation: mean and best objective, mean tracking RMS
        and success rate, the search mean and best candidate per parameter, ``sigma``,
        ``sim_steps``), the kept candidates (K, k) [natural units] (the search
        distribution's means at evenly spaced generations, and the best candidate
        evaluated) and their labels.
    """
    horizon = static.n_steps * static.dt_s
    terms = []

    def evaluate(x):
        keys = iteration_keys(tc.seed, len(terms), tc.batch)
        res = {
            k: np.asarray(v)
            for k, v in exact_results(
                jnp.asarray(x, jnp.float32), keys, params, names, static
            ).items()
        }
        terms.append(
            {
                "tracking_rms_m": float(np.nanmean(res["tracking_rms_m"])),
                "success_rate": float(np.mean(res["success"])),
            }
        )
        return exact_objective(res, horizon, w).mean(axis=1)

    def report(g, x, losses):
        progress(
            {
                "iteration": g,
                "objective": float(np.mean(losses)),
                "tau": 0.0,
                **dict(enumerate(x[int(np.argmin(losses))].tolist())),
            }
        )

    pop = population.cma_minimize(
        evaluate,
        x0,
        [iv.lo for iv in intervals],
        [iv.hi for iv in intervals],
        sigma0=tc.sigma0,
        generations=tc.iterations,
        popsize=tc.popsize,
        seed=tc.seed,
        callback=report,
        names=list(names),
    )
    history = pd.DataFrame(
        {
            "iteration": pop["generation"],
            "objective": pop["mean_loss"],
            "best_objective": pop["best_loss"],
            **pd.DataFrame(terms),
            **{n: pop[f"mean_{n}"] for n in names},
            **{f"best_{n}": pop[n] for n in names},
            "sigma": pop["sigma"],
            "sim_steps": pop["n_evaluations"] * tc.batch * static.n_steps,
        }
    )
    kept = [g - 1 for g in kept_iterations(tc.iterations, tc.candidates)]
    best = int(pop["best_loss"].idxmin())
    thetas = np.stack(
        [
            *(pop.loc[g, [f"mean_{n}" for n in names]].to_numpy(np.float64) for g in kept),
            pop.loc[best, list(names)].to_numpy(np.float64),
        ]
    )
    return (
        history,
        thetas,
        [f"mean at generation {g}" for g in kept] + [f"best of generation {best}"],
    )


def tune(argv: list[str], out_dir: str | Path | None = None) -> dict:
    """Run the tuner as the command line does (see the module's docstring); progress goes
    to the ``jaxnav.tune`` logger and ``tune.log``. Bad input raises ``ConfigError`` before
    anything compiles.

    Args:
        argv: the overrides (simulated config, ``tune.*``, ``params=[...]``,
            ``hydra.run.dir=``), Hydra's flags split off.
        out_dir: the output directory; None: ``hydra.run.dir``, else
            ``outputs/tune/DATE/TIME``.

    Returns:
        ``out`` (the output directory), ``history``, ``validation`` (the summary table) and
        ``trials`` (the per-trial rows) DataFrames, ``train_s`` (training time [s]),
        ``tuned`` (name -> value), ``beats_start``, ``verdict`` (a sentence) and
        ``tuned_yaml`` (its path).

    Raises:
        ConfigError: for a sweep axis among the overrides (one configuration is tuned),
            for a scenario other than one leg of ``primitive=feature`` with
            ``formation=five``, and with ``tune.method=cmaes`` for a parameter without
            ``tune.upper``; and as ``split_args``, ``compose_tune``, ``interval`` and
            ``start_value`` say.
    """
    base_args, tune_args, run_dir = split_args(argv)
    plan = parse(base_args)  # expands sweep=NAME|PATH; refuses malformed overrides
    if plan.axes:
        key, values = plan.axes[0]
        raise ConfigError(
            f"{key}={','.join(values)}: the tuner optimises one configuration; "
            f"{key} takes one value"
        )
    tc = compose_tune(tune_args)
    base = [f for f in plan.fixed if override_key(f) not in NOT_SWEPT]
    cfg = config.compose(base)
    horizon = [f"duration_s={tc.duration_s:g}"] if tc.duration_s else []
    # The gradient trains on the smoothed simulator, which needs tune.train_overrides; CMA-ES
    # on the exact one with the scenario's own noise.
    train = (list(tc.train_overrides) if tc.method == "gradient" else []) + horizon
    train_cfg = config.compose(base + train)
    names = list(tc.params)
    intervals = [interval(cfg, tc, n) for n in names]
    x0 = np.array([start_value(cfg, n) for n in names])

    sc = train_cfg.scenario
    if sc.formation != "five" or sc.primitive != "feature" or len(sc.then):
        raise ConfigError(
            f"scenario.primitive={sc.primitive} (scenario.formation={sc.formation}, "
            f"{1 + len(sc.then)} leg(s)): the tuner's objective scores the paper's ridge, trench "
            f"and saddle tasks; tune a five-robot scenario of one leg with primitive=feature"
        )
    if tc.method == "cmaes":
        for iv in intervals:
            if math.isinf(iv.hi):
                raise ConfigError(
                    f"tune.upper.{iv.name}: not set; tune.method=cmaes searches "
                    f"a bounded box: set tune.upper.{iv.name} to a value above "
                    f"{iv.lo:g}"
                )
    tracker.check(base_args)
    out = cli.tool_output(out_dir, run_dir, "tune")
    rundir.write_record(out, "tune", argv, cfg, tc)
    with rundir.log_file(out / "tune.log", log):
        train_params, static = config.build(train_cfg)
        train_params = jax.tree.map(jnp.asarray, train_params)
        w = Weights(tc.w_time, tc.w_fail, tc.soft_goal_m, tc.soft_fail_m)
        tnames = tuple(names)
        log.info(
            "tune: %s %s from %s, %d iterations of %d trials x %d steps, on %s",
            tc.method,
            names,
            dict(zip(names, x0.tolist(), strict=True)),
            tc.iterations,
            tc.batch * (tc.popsize if tc.method == "cmaes" else 1),
            static.n_steps,
            jax.devices()[0],
        )
        t0 = time.perf_counter()

        def report(row):
            log.info(
                "tune: it %3d  J %.4f  tau %.4g  %s  (%.0f s)",
                row["iteration"],
                row["objective"],
                row["tau"],
                "  ".join(f"{n} {row[k]:.4g}" for k, n in enumerate(names)),
                time.perf_counter() - t0,
            )

        run = run_gradient if tc.method == "gradient" else run_cmaes
        history, thetas, labels = run(tc, tnames, intervals, x0, train_params, static, w, report)
        train_s = time.perf_counter() - t0
        write_atomic(out / "history.csv", history)
        log.info(
            "tune: trained in %.1f s, %d simulated trial-steps",
            train_s,
            int(history["sim_steps"].iloc[-1]),
        )

        exact_params, exact_static = config.build(cfg)
        trials, table, chosen = validate_candidates(
            np.concatenate([x0[None], thetas]),
            ["start", *labels],
            jax.tree.map(jnp.asarray, exact_params),
            tnames,
            exact_static,
            tc,
        )
        valid = out / "validation"
        valid.mkdir(exist_ok=True)
        write_atomic(valid / "trials.parquet", trials)
        write_atomic(out / "validation.csv", table)
        write_atomic(
            out / "validation.md",
            table[VALIDATION_COLUMNS].to_markdown(index=False, floatfmt=".4g") + "\n",
        )
        tuned = np.concatenate([x0[None], thetas])[chosen]
        beats = chosen > 0
        verdict = (
            f"chosen: {table['candidate'][chosen]} ({table['verdict'][chosen]})"
            if beats
            else "no candidate beat the start: these are the start's values"
        )
        tuned_yaml = out / "tuned.yaml"
        write_tuned(
            tuned_yaml,
            tuned_overrides(base, names, tuned),
            f"python -m jaxnav.tune {' '.join(argv)}\n"
            f"start: {dict(zip(names, x0.round(6).tolist(), strict=True))}\n"
            f"{verdict}\n"
            f"run with: python -m jaxnav.sweep sweep={tuned_yaml}",
            {
                "method": tc.method,
                "beats_start": bool(beats),
                "chosen": str(table["candidate"][chosen]),
                "verdict": verdict,
            },
        )
        log.info("tune: %s; %s", verdict, dict(zip(names, tuned.round(5).tolist(), strict=True)))
        if tc.figures:
            plot_history(history, names, out / "figures" / "tune_history")
        log.info("tune: done in %.1f s", time.perf_counter() - t0)
    rundir.write_outcome(
        out,
        "tune",
        verdict=verdict,
        tuned={n: float(v) for n, v in zip(names, tuned, strict=True)},
    )
    tracker.log_run(out)
    return {
        "out": out,
        "history": history,
        "validation": table,
        "train_s": train_s,
        "tuned": dict(zip(names, tuned.tolist(), strict=True)),
        "beats_start": beats,
        "verdict": verdict,
        "trials": trials,
        "tuned_yaml": tuned_yaml,
    }


def help_text(argv: list[str]) -> str:
    """``--help``: the usage, the tuner's keys (from ``TuneConfig``) with the values
    ``argv`` gives them, and where the simulated config's keys are listed.

    Args:
        argv: the overrides, Hydra's flags split off.

    Returns:
        The help text.
    """
    return cli.tool_help(
        "python -m jaxnav.tune [--help] [--cfg job] [--config-dir DIR] [overrides] "
        "params=[a,b,...]",
        sys.modules[__package__].__doc__.split("\n\n")[1],  # jaxnav.tune's
        OmegaConf.structured(compose_tune(split_args(argv)[1])),
        TuneConfig,
        "tune",
        (
            f"tunable parameters (params=[...]): {', '.join(TUNABLE)}, and a law's of your "
            "own, controller.params.NAME",
            "",
        ),
    )


def configs_text(argv: list[str]) -> str:
    """``--cfg job``: the tuner's composed config and the simulated configuration's.

    Args:
        argv: the overrides, Hydra's flags split off.

    Returns:
        Both configs as YAML, each under a comment.
    """
    base, tune_args, _ = split_args(argv)
    plan = parse(base)
    tc = OmegaConf.structured(compose_tune(tune_args))
    return (
        f"# tune\n{OmegaConf.to_yaml(tc)}\n# the configuration tuned\n"
        f"{OmegaConf.to_yaml(config.compose(plan.fixed))}"
    )


def main(argv: list[str] | None = None) -> None:
    """``python -m jaxnav.tune``: ``tune`` through ``jaxnav.cli.tool_main``, then the
    validation table, the verdict and the path of ``tuned.yaml`` on stdout.

    Args:
        argv: the command line after the program's name; None: ``sys.argv[1:]``.

    Raises:
        SystemExit: as ``jaxnav.cli.cli_errors`` says (2 for bad input).
    """
    logging.basicConfig(level=logging.WARNING, format="[%(name)s] %(message)s")
    done = cli.tool_main(
        "jaxnav.tune", sys.argv[1:] if argv is None else argv, help_text, configs_text, tune
    )
    if done is None:
        return
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(
            done["validation"][VALIDATION_COLUMNS].to_string(
                index=False, float_format=lambda v: f"{v:.4g}"
            )
        )
    print(done["verdict"])
    print(done["tuned_yaml"])
