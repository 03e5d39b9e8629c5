"""Candidates x scenarios as one compiled batch of the exact simulator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from jaxnav.engine import batch, config
from jaxnav.engine.runner import Runner


class Batch:
    """Candidates x scenarios as one compiled program, every candidate on the same trials.

    ``cfgs``: the composed model of each scenario (the start); a candidate sets the fitted
    keys in each and rebuilds its Params with ``jaxnav.config.build`` (one code path from
    config to Params), so a candidate's grid point is exactly what ``python -m jaxnav.sweep``
    builds from the same overrides. The grid always holds ``n_candidates`` candidates (fewer
    are padded) and every call runs chunks of one size: the fit and its validation share one
    compiled program.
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
        """The composed config of each scenario with the values ``x`` (D,) set; a NaN keeps
        each scenario's own value (the start of a fit over a per-scenario key)."""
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
        # One program for the whole fit: effects traced even for a candidate with none.
        static = dataclasses.replace(static, testbed=True)
        if self.runner is None:
            self.runner, self.static = Runner(static, self.seed, False, params), static
            self.chunk = self.runner.chunk_size(self.chunk_rows, self.chunk_rows)
        elif static != self.static:
            raise ValueError(f"the candidates changed a shape-setting key: {static}")
        else:
            self.runner.set_grid(params)

    def run(self, X: np.ndarray, trials: int, trial0: int = 0) -> pd.DataFrame:
        """Results rows of ``trials`` trials (indices trial0...) of every candidate (rows of
        ``X``, at most ``n_candidates``) in every scenario, as one batch."""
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
