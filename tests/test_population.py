"""jaxnav.population: CMA-ES over a batch-evaluated loss, in the unit box of the bounds."""

import numpy as np
import pytest

from jaxnav.engine.config import ConfigError
from jaxnav.engine.population import cma_minimize


def quadratic(centre, scale):
    """Batched ``sum(scale * (x - centre)^2)``: (P, D) -> (P,)."""
    return lambda x: np.sum(np.asarray(scale) * (x - np.asarray(centre)) ** 2, axis=1)


def rosenbrock(x):
    """Batched Rosenbrock, minimum 0 at (1, ..., 1): (P, D) -> (P,)."""
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def test_quadratic_in_mixed_units():
    # Ranges four orders of magnitude apart: the unit box searches them alike.
    centre = np.array([0.3, -20.0, 0.004])
    lo, hi = np.array([0.0, -50.0, 0.0]), np.array([1.0, 50.0, 0.01])
    h = cma_minimize(
        quadratic(centre, 1.0 / (hi - lo) ** 2),
        [0.9, 40.0, 0.009],
        lo,
        hi,
        sigma0=0.3,
        generations=80,
        seed=1,
        names=["a", "b", "c"],
    )
    last = h.iloc[-1]
    np.testing.assert_allclose(
        (last[["a", "b", "c"]].to_numpy(float) - centre) / (hi - lo), 0.0, atol=1e-3
    )
    assert last["best_loss"] < 1e-6
    assert list(h["generation"]) == list(range(80))
    assert h["n_evaluations"].iloc[-1] == 80 * (4 + int(3 * np.log(3)))


@pytest.mark.parametrize("dim", [2, 4])
def test_rosenbrock(dim):
    lo, hi = np.full(dim, -2.0), np.full(dim, 2.0)
    h = cma_minimize(
        rosenbrock, np.full(dim, -1.0), lo, hi, sigma0=0.25, generations=400, popsize=16, seed=0
    )
    best = h.loc[h["best_loss"].idxmin()]
    np.testing.assert_allclose(best[[f"x{i}" for i in range(dim)]].to_numpy(float), 1.0, atol=1e-2)
    assert best["best_loss"] < 1e-4
    # The search distribution's mean converges there too.
    np.testing.assert_allclose(
        h.iloc[-1][[f"mean_x{i}" for i in range(dim)]].to_numpy(float), 1.0, atol=1e-2
    )


def test_candidates_never_leave_the_bounds():
    # The unconstrained minimum lies outside the box: the search presses against the bounds.
    lo, hi = np.array([0.0, 1.0, -1.0]), np.array([1.0, 3.0, 0.0])
    seen = []

    def callback(g, x, losses):
        seen.append(x.copy())
        np.testing.assert_allclose(losses, quadratic([5.0, -5.0, 0.5], 1.0)(x))

    h = cma_minimize(
        quadratic([5.0, -5.0, 0.5], 1.0),
        [0.5, 2.0, -0.5],
        lo,
        hi,
        sigma0=0.5,
        generations=100,
        popsize=12,
        seed=3,
        callback=callback,
    )
    x = np.concatenate(seen)
    assert x.shape == (100 * 12, 3)
    assert np.all(x >= lo) and np.all(x <= hi)
    np.testing.assert_allclose(
        h.iloc[-1][["x0", "x1", "x2"]].to_numpy(float), [1.0, 1.0, 0.0], atol=1e-3
    )


def test_same_seed_same_history_and_nonfinite_ranked_last():
    def loss(x):
        out = quadratic([0.2, 0.7], 1.0)(x)
        return np.where(x[:, 0] > 0.6, np.nan, out)  # a "diverged" region

    runs = [
        cma_minimize(loss, [0.5, 0.5], [0, 0], [1, 1], sigma0=0.3, generations=30, seed=7)
        for _ in range(2)
    ]
    assert runs[0].equals(runs[1])
    assert np.isfinite(runs[0]["best_loss"]).all()
    np.testing.assert_allclose(
        runs[0].iloc[-1][["x0", "x1"]].to_numpy(float), [0.2, 0.7], atol=1e-3
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(x0=[2.0], lower=[0.0], upper=[1.0]), "x0 of x0: 2"),
        (dict(x0=[0.5], lower=[0.0], upper=[np.inf]), "bounds of x0"),
        (dict(x0=[0.5], lower=[1.0], upper=[0.0]), "bounds of x0"),
        (dict(x0=[0.5, 0.5], lower=[0.0], upper=[1.0]), "shapes"),
        (dict(sigma0=0.0), "sigma0=0"),
        (dict(generations=0), "generations=0"),
        (dict(popsize=3), "popsize=3: must be >= 4"),
        (dict(names=["a", "b"]), "2 names for D=1"),
    ],
)
def test_bad_input(kwargs, match):
    args = dict(x0=[0.5], lower=[0.0], upper=[1.0], sigma0=0.2, generations=3) | kwargs
    with pytest.raises(ConfigError, match=match):
        cma_minimize(quadratic([0.1], 1.0), **args)


def test_evaluate_of_the_wrong_shape():
    with pytest.raises(ValueError, match="one loss per candidate"):
        cma_minimize(lambda x: np.zeros(1), [0.5, 0.5], [0, 0], [1, 1], sigma0=0.2, generations=2)
