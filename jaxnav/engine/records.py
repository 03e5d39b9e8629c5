"""The recorded trials as a table: ``trajectories.parquet``, one row per (trial, kept step).

``trajectories_frame`` flattens a ``jaxnav.model.rollout.Record`` (arrays of shape
(trials, steps, ...)) into named columns with their units: time, controller state, tracking
error, every robot's true pose (``x1_m``, ``y1_m``, ``theta1_rad``, ...) and its reading
as the controller received it (``z1``, ...; with ``sim.uplink``, late), the differentials,
the gradient of the plane through those readings (``grad_x_per_m``, ``grad_y_per_m``), the
cluster's variables (``x_c_m``, the sizes and angles of its formation) and its commanded
velocities (``cmd_v_long_m_s``, ...).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxnav.model import cluster, rollout


def trajectories_frame(
    rec: rollout.Record, every: int = 1, formation: cluster.Formation = cluster.FIVE
) -> pd.DataFrame:
    """Long table of recorded trials: one row per (trial, kept step), flat named columns.

    Args:
        rec: the per-step records of a batch of trials, each leaf (trials, steps, ...)
            (``jaxnav.engine.batch.simulate`` with ``record``).
        every: keep every ``every``-th step (steps 0, every, 2 every, ...); 1 keeps all.
        formation: the cluster's formation, which names the robots' and the cluster's
            columns (default the paper's five robots).

    Returns:
        One row per (trial, kept step), trial-major: ``row`` first (the trial's index in
            ``rec``), then the named columns with their units (``t_s``, ``x1_m``, ...).
    """
    sl = slice(None, None, every)
    n, t = rec.t_s[:, sl].shape
    cols = {
        "t_s": rec.t_s[:, sl].ravel(),
        "s": rec.s[:, sl].ravel(),
        "active": rec.active[:, sl].ravel(),
        "tracking_err_m": rec.tracking_err_m[:, sl].ravel(),
        "cluster_size_m": rec.size_m[:, sl].ravel(),
        "leg": rec.leg[:, sl].ravel(),
    }
    f = formation
    for i in range(f.n_robots):
        for j, name in enumerate(("x", "y", "theta")):
            unit = "rad" if name == "theta" else "m"
            cols[f"{name}{i + 1}_{unit}"] = rec.pose[:, sl, i, j].ravel()
        cols[f"z{i + 1}"] = rec.z[:, sl, i].ravel()
    for j, name in enumerate(("dz24", "dz35", "dz23", "dz45")[: rec.diff.shape[2]]):
        cols[name] = rec.diff[:, sl, j].ravel()
    for j, name in enumerate(("grad_x_per_m", "grad_y_per_m")):
        cols[name] = rec.grad[:, sl, j].ravel()
    names = (
        ["x_c_m", "y_c_m", "theta_c_rad"]
        + [f"{n}_m" for n in f.size_names]
        + [f"{n}_rad" for n in f.angle_names]
        + [f"phi{i + 1}_rad" for i in range(f.n_robots)]
    )
    for j, name in enumerate(names):
        cols[name] = rec.C[:, sl, j].ravel()
    for j, name in enumerate(("v_long_m_s", "v_lat_m_s", "omega_rad_s")):
        cols[f"cmd_{name}"] = rec.v_cluster[:, sl, j].ravel()
    frame = pd.DataFrame(cols)
    frame.insert(0, "row", np.repeat(np.arange(n), t))
    return frame
