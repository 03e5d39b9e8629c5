"""The oracle's field (Appendix B) and cluster space (Section II-B, Appendix A), each by
another route than the engine's."""

from __future__ import annotations

import numpy as np

from .params import N_ROBOTS, NPParams, NPState, wrap

# ---------------------------------------------------------------------------------------------
# Field (Appendix B).


def project(p: NPParams, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest centerline point of field-unit positions ``uv`` (n, 2).

    The minima of f(v) = (u(v) - X)^2 + (v - Y)^2 are among the real roots of f'(v) = 0, a
    polynomial of degree 5 (cubic centerline), 3 (quadratic) or 1 (line). All its roots come
    from the eigenvalues of its companion matrix; f is evaluated at their real parts (a complex
    root's real part cannot beat the real global minimum) and the smallest wins.

    Args:
        p: the trial's parameters (the centerline ``coeffs`` and the stationarity
            polynomial ``stat_base``, ``stat_x``, ``stat_y``, ``stat_deg``).
        uv: (n, 2) positions (X, Y) [field units].

    Returns:
        (d2, v): (n,) squared distance to the nearest centerline point [field units^2] and
        (n,) that point's centerline parameter v [field units].
    """
    X, Y = uv[:, 0], uv[:, 1]
    c = p.stat_base + X[:, None] * p.stat_x + Y[:, None] * p.stat_y  # (n, 6), ascending
    n = p.stat_deg
    monic = c[:, :n] / c[:, n : n + 1]
    if n == 1:
        roots = -monic
    else:
        comp = np.zeros((len(X), n, n))
        comp[:, 1:, :-1] = np.eye(n - 1)
        comp[:, :, -1] = -monic
        roots = np.linalg.eigvals(comp).real  # (n_points, n)
    a = p.coeffs
    u = a[0] + roots * (a[1] + roots * (a[2] + roots * a[3]))
    f = (u - X[:, None]) ** 2 + (roots - Y[:, None]) ** 2
    best = np.argmin(f, axis=1)
    rows = np.arange(len(X))
    return f[rows, best], roots[rows, best]


def value_and_distance(p: NPParams, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Field at positions ``xy`` (n, 2) [m].

    Args:
        p: the trial's parameters (the field's).
        xy: (n, 2) positions [m].

    Returns:
        (z, dist_m, v): (n,) field values [scalar units], (n,) centerline distances [m] and
        (n,) nearest-point parameters [field units].
    """
    uv = np.asarray(xy, np.float64) / p.scale_m
    d2, v = project(p, uv)
    u, w = uv[:, 0], uv[:, 1]
    x_nl = np.where(u < p.nl_cut, p.nl_amp * (u + p.nl_shift) ** 2, 0.0)
    z = p.h * (p.y_s * w + 1.0) * (p.x_s * u + 1.0 + x_nl) / (d2 / p.d_hv**2 + 1.0)
    return z, np.sqrt(d2) * p.scale_m, v


def read(
    p: NPParams, state: NPState, z_true: np.ndarray, xy: np.ndarray, eps: np.ndarray
) -> np.ndarray:
    """Readings (5,) [scalar units]: print (z + banding, grey map, quantization, saturation),
    then each robot's sensor gain and offset, sensor noise ``sensor_sigma * eps`` (in scalar
    units, added in grey), saturation, back to scalar units.

    Args:
        p: the trial's parameters (field grey map, noise, ``footprint_m``).
        state: the trial's state (print banding ``band_k``, ``band_phase``; sensor
            ``sensor_gain``, ``sensor_offset``).
        z_true: (5,) field values under the robots [scalar units].
        xy: (5, 2) the robots' positions [m] (the banding varies along y).
        eps: (5,) standard normal draws of the sensor noise.

    Returns:
        (5,) readings [scalar units].
    """
    band = 0.0
    if len(state.band_k):
        # A Gaussian spot of std footprint_m averages cos(k y) to exp(-(k footprint_m)^2/2) of it.
        amp = (
            p.banding_sigma
            * np.sqrt(2.0 / len(state.band_k))
            * np.exp(-0.5 * (state.band_k * p.footprint_m) ** 2)
        )
        band = (amp * np.cos(np.outer(xy[:, 1], state.band_k) + state.band_phase)).sum(axis=1)
    grey_per_unit = (p.grey_max - p.grey_min) / (p.z_hi - p.z_lo)
    grey = p.grey_min + (z_true + band - p.z_lo) * grey_per_unit
    res = p.grey_res * p.quantize
    if res > 0:
        grey = np.round(grey / res) * res
    seen = state.sensor_gain * np.clip(grey, 0.0, 1.0) + state.sensor_offset
    grey = np.clip(seen + p.sensor_sigma * grey_per_unit * eps, 0.0, 1.0)
    return p.z_lo + (grey - p.grey_min) / grey_per_unit


# ---------------------------------------------------------------------------------------------
# Cluster space (Section II-B, Appendix A).


def forward(R: np.ndarray) -> np.ndarray:
    """Eqs. 8-22: poses (5, 3) -> cluster vector (15,), angles wrapped.

    Args:
        R: (5, 3) poses (x [m], y [m], heading [rad]), rows robots 1..5.

    Returns:
        (15,) C: x_c, y_c (robot 1's position) [m], theta_c [rad], d2, d3, d4, d5 [m],
        beta3, beta4, beta5 and phi1..phi5 [rad].
    """
    x, y, th = R[:, 0], R[:, 1], R[:, 2]
    tc = np.arctan2(x[0] - x[1], y[1] - y[0])
    return np.concatenate(
        [
            [
                x[0],
                y[0],
                tc,
                np.hypot(x[1] - x[0], y[1] - y[0]),
                np.hypot(x[2] - x[0], y[2] - y[0]),
                np.hypot(x[3] - x[1], y[3] - y[1]),
                np.hypot(x[4] - x[2], y[4] - y[2]),
            ],
            wrap(
                np.array(
                    [
                        np.arctan2(x[2] - x[0], y[0] - y[2]) - tc,
                        np.arctan2(y[3] - y[1], x[3] - x[1]) - tc,
                        np.arctan2(y[4] - y[2], x[4] - x[2]) - tc,
                    ]
                )
            ),
            wrap(th - tc),
        ]
    )


def _ix(robot: int, k: int) -> int:
    return 3 * robot + k


def jacobian(R: np.ndarray) -> np.ndarray:
    """Analytic Jacobian (15, 15) of eqs. 8-22, dC/dR with R flattened robot-major (x, y, th).

    Each entry of C is a coordinate, a distance ``hypot(dx, dy)`` (gradient: the unit vector)
    or an angle ``atan2(a, b)`` (gradient ``(b grad a - a grad b) / (a^2 + b^2)``) of
    differences of robot coordinates.

    Args:
        R: (5, 3) poses (x [m], y [m], heading [rad]), rows robots 1..5.

    Returns:
        (15, 15) J, row i the gradient of C_i with respect to the 15 robot coordinates.
    """
    x, y = R[:, 0], R[:, 1]
    J = np.zeros((15, 15))
    J[0, _ix(0, 0)] = J[1, _ix(0, 1)] = 1.0

    def atan2_row(a, b, ga, gb):
        return (b * ga - a * gb) / (a * a + b * b)

    def grad(*terms):
        g = np.zeros(15)
        for robot, k, coef in terms:
            g[_ix(robot, k)] += coef
        return g

    # theta_c = atan2(x1 - x2, y2 - y1), eq. 10
    J[2] = atan2_row(
        x[0] - x[1], y[1] - y[0], grad((0, 0, 1), (1, 0, -1)), grad((1, 1, 1), (0, 1, -1))
    )
    for row, (i, j) in zip(range(3, 7), [(0, 1), (0, 2), (1, 3), (2, 4)], strict=True):
        dx, dy = x[j] - x[i], y[j] - y[i]
        r = np.hypot(dx, dy)
        J[row] = grad((j, 0, dx / r), (j, 1, dy / r), (i, 0, -dx / r), (i, 1, -dy / r))
    # beta3 = atan2(x3 - x1, y1 - y3) - theta_c, eq. 16
    J[7] = (
        atan2_row(
            x[2] - x[0], y[0] - y[2], grad((2, 0, 1), (0, 0, -1)), grad((0, 1, 1), (2, 1, -1))
        )
        - J[2]
    )
    # beta4 = atan2(y4 - y2, x4 - x2) - theta_c, beta5 = atan2(y5 - y3, x5 - x3) - theta_c
    for row, (i, j) in ((8, (1, 3)), (9, (2, 4))):
        J[row] = (
            atan2_row(
                y[j] - y[i], x[j] - x[i], grad((j, 1, 1), (i, 1, -1)), grad((j, 0, 1), (i, 0, -1))
            )
            - J[2]
        )
    for i in range(N_ROBOTS):  # phi_i = theta_i - theta_c
        J[10 + i] = -J[2]
        J[10 + i, _ix(i, 2)] += 1.0
    return J


def resolved_rate(p: NPParams, R_meas: np.ndarray, v_cluster: np.ndarray) -> np.ndarray:
    """Eq. 2 and the shape servo: solve ``J(R) R_dot = C_dot_AN + K (C_des - C)``.

    ``C_dot_AN`` is the AN command rotated into the world frame by theta_c; ``C_des`` keeps
    the measured pose (x_c, y_c, theta_c), every distance at ``cluster_size`` and every angle
    at 0 (angle errors wrapped).

    Args:
        p: the trial's parameters (``gains`` K (15,) [1/s], ``cluster_size`` [m]).
        R_meas: (5, 3) tracked poses [m, m, rad].
        v_cluster: (3,) AN command in the cluster frame (v_long [m/s], v_lat [m/s],
            omega [rad/s]).

    Returns:
        R_dot (5, 3) world-frame robot velocities [m/s, m/s, rad/s].
    """
    C = forward(R_meas)
    c, s = np.cos(C[2]), np.sin(C[2])
    vx, vy, w = v_cluster
    C_des = np.concatenate([C[:3], np.full(4, p.cluster_size), np.zeros(8)])
    err = C_des - C
    err[7:] = wrap(err[7:])  # beta_i, phi_i (the pose part is zero)
    C_dot = p.gains * err
    C_dot[:3] += [c * vx - s * vy, s * vx + c * vy, w]
    return np.linalg.solve(jacobian(R_meas), C_dot).reshape(N_ROBOTS, 3)
