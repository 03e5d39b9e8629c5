"""Candidates x scenarios as one compiled batch of the exact simulator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from jaxnav.engine import batch, config
from jaxnav.engine.runner import Runner
from jaxnav.model import scenario


class Batch:
    """Candidates x scenarios as one compiled program, every candidate on the same trials.

    A candidate sets the fitted keys in each scenario's composed model and rebuilds its
    Params with ``jaxnav.config.build`` (one code path from config to Params), so a
    candidate's grid point is exactly what ``python -m jaxnav.sweep`` builds from the same
    overrides. The grid always holds ``n_candidates`` candidates (fewer are padded) and every
    call runs chunks of one size: the fit and its validation share one compiled program,
    made at the first ``run``.

    Args:
        cfgs: the composed model of each scenario (the start), by scenario name.
        names: the fitted keys (dotted, ``noise.slip_sigma``), in a candidate's order.
        n_candidates: the candidates the grid holds.
        seed: the runner's seed (the trials' keys).
        chunk_rows: trials per chunk, rounded up to a whole number of the runner's lanes
            (``Runner.chunk_size``).
    """

    def __init__(
        self,
        cfgs: dict[str, DictConfig],
        names: list[str],
        n_candidates: int,
        seed: int,
        chunk_rows: int,
    ):
        self.cfgs, self.names, self.seed = cfgs, names, seed
        self.scenarios = list(cfgs)
        self.n_candidates, self.chunk_rows = n_candidates, chunk_rows
        self.runner: Runner | None = None
        self.static = None
        self.chunk = 0
        self.steps_run = 0

    def configs(self, x: np.ndarray) -> list[DictConfig]:
        """The composed config of each scenario with the values ``x`` set, each validated
        (``jaxnav.config.validate``).

        Args:
            x: (D,) a value per fitted key (``names``' order); a NaN keeps each scenario's own
                value (the start of a fit over a per-scenario key).

        Returns:
            one config per scenario, in ``cfgs``' order.
        """
        out = []
        for scn in self.scenarios:
            cfg = self.cfgs[scn].copy()
            for k, v in zip(self.names, x, strict=True):
                if not np.isnan(v):
                    OmegaConf.update(cfg, k, float(v))
            config.validate(cfg)
            out.append(cfg)
        return out

    def _set_grid(self, X: np.ndarray) -> None:
        pad = self.n_candidates - len(X)
        if pad < 0:
            raise ValueError(f"{len(X)} candidates; this batch holds {self.n_candidates}")
        X = np.concatenate([X, np.repeat(X[-1:], pad, 0)])
        params, static = batch.stack_grid([config.build(c) for x in X for c in self.configs(x)])
        # One program for the whole fit: effects traced even for a candidate with none, and
        # the mixed starts where the fit names their keys.
        mixed = any(n.removeprefix("scenario.") in scenario.MIXED_START_FIELDS for n in self.names)
        static = dataclasses.replace(
            static, testbed=True, mixed_starts=static.mixed_starts or mixed
        )
        if self.runner is None:
            self.runner, self.static = Runner(static, self.seed, False, params), static
            self.chunk = self.runner.chunk_size(self.chunk_rows, self.chunk_rows)
        elif static != self.static:
            raise ValueError(f"the candidates changed a shape-setting key: {static}")
        else:
            self.runner.set_grid(params)

    def run(self, X: np.ndarray, trials: int, trial0: int = 0) -> pd.DataFrame:
        """Results rows of ``trials`` trials of every candidate in every scenario, as one
        batch (a ``ValueError`` for more than ``n_candidates`` candidates, or for candidates
        that change a shape-setting key).

        Args:
            X: (P, D) candidates, P at most ``n_candidates`` (one candidate: (D,)); NaN as in
                ``configs``.
            trials: trials per candidate and scenario.
            trial0: the first trial index (indices ``trial0 ... trial0 + trials - 1``, the
                same for every candidate).

        Returns:
            one row per trial: ``candidate`` (row of ``X``), ``scenario``, ``trial``, the
            results' columns and ``t_reach_s`` (``t_goal_s`` less the scenario's
            ``hold_s``) [s].
        """
        X = np.atleast_2d(np.asarray(X, np.float64))
        self._set_grid(X)
        n_points = len(X) * len(self.scenarios)
        grid_idx = np.repeat(np.arange(n_points), trials)
        trial_idx = np.tile(np.arange(trial0, trial0 + trials), n_points)
        parts = []
        for a in range(0, len(grid_idx), self.chunk):
            res, _ = self.runner(
                grid_idx[a : a + self.chunk], trial_idx[a : a + self.chunk], self.chunk
            )
            parts.append(pd.DataFrame(res))
        self.steps_run += len(grid_idx) * self.static.n_steps
        out = pd.concat(parts, ignore_index=True)
        out.insert(0, "trial", trial_idx)
        out.insert(0, "scenario", np.array(self.scenarios)[grid_idx % len(self.scenarios)])
        out.insert(0, "candidate", grid_idx // len(self.scenarios))
        hold_s = out["scenario"].map({s: float(c.scenario.hold_s) for s, c in self.cfgs.items()})
        out["t_reach_s"] = out["t_goal_s"] - hold_s
        return out
