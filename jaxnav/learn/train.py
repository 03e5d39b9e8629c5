"""The search: a warm start by imitation, then separable CMA-ES on the exact simulator, one
generation one batch, its state checkpointed after every generation.

**Warm start** (``learn.init=proportional``): the MLP is fitted (optax Adam, mean squared
error) to the saturated proportional laws of eqs. 3-5 (``controller=proportional``: full
speed beyond a differential of ``band``), with s from the straddle criterion, on features
drawn from a standard normal (differentials of about ``feature_scale``). The search then
starts from a policy that already acquires and follows a ridge; ``learn.init=random`` starts
from Glorot-uniform weights instead.

**Search**: ``cmaes.SepCMA`` (CMA-ES with a diagonal covariance: its cost grows with
the number of weights D, not D^2, and it learns a step size per weight). Each generation
asks ``popsize`` weight vectors and runs them all on the same ``trials`` starts and noise
per scenario (common random numbers: candidates differ by their weights, not their dice;
the trials are drawn afresh each generation), as one batch of one compiled program
(``with_weights``, run by ``jaxnav.engine.runner.Runner``). The loss of a
candidate is the mean over its trials of the tuner's exact objective
(``jaxnav.tune.validation.exact_objective``): tracking RMS [m] + ``w_time`` x time to
goal / horizon + ``w_fail`` x (1 - success).

**Checkpoint**: after each generation the search's state (the SepCMA object, the history,
the best candidate; each generation draws from a seed of its own) is written atomically to
``checkpoint.pkl``; a run started again in the same directory with the same settings
resumes from it and gives the same result as a run never stopped.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
from cmaes import SepCMA

from jaxnav.engine.rundir import write_atomic
from jaxnav.learn import policy
from jaxnav.model.rollout import Params


def imitation_targets(x: jax.Array, band_over_scale: float) -> jax.Array:
    """(B, 3) the proportional laws of eqs. 3-5 in (-1, 1) units: s x sat(long), sat(lat),
    sat(rot), s = +-1 by the straddle criterion (both criterion features > 0), sat(u) = u /
    ``band_over_scale`` clipped to [-1, 1].

    Args:
        x: (B, 6) features (``jaxnav.learn.policy.features``: direction-normalised
            differentials over ``feature_scale``).
        band_over_scale: band / feature_scale, the laws' band in feature units.

    Returns:
        (B, 3) targets in [-1, 1].
    """
    sat = lambda u: jnp.clip(u / band_over_scale, -1.0, 1.0)  # noqa: E731
    s = jnp.where((x[:, 4] > 0) & (x[:, 5] > 0), 1.0, -1.0)
    return jnp.stack(
        [s * sat(x[:, 0] + x[:, 1]), sat(x[:, 2] + x[:, 3]), sat(x[:, 3] - x[:, 2])], 1
    )


def imitate(
    hidden: tuple[int, ...], seed: int, band_over_scale: float, steps: int = 3000
) -> np.ndarray:
    """Flat weights of the MLP fitted to ``imitation_targets`` (targets scaled by 0.95,
    inside tanh's range): optax Adam (learning rate 3e-3) on the mean squared error, from
    Glorot-uniform weights, each step on 512 fresh standard-normal feature vectors.

    Args:
        hidden: the hidden layers' widths.
        seed: seeds the starting weights and the features drawn.
        band_over_scale: band / feature_scale (``imitation_targets``).
        steps: Adam steps.

    Returns:
        (D,) float64 weights in ``jaxnav.learn.policy.shapes``' order.
    """
    key = jax.random.key(seed)
    flat = jnp.asarray(policy.glorot(key, hidden), jnp.float32)
    opt = optax.adam(3e-3)

    def loss(w, x):
        out = jax.vmap(lambda xi: policy.forward(policy.unflatten(w, hidden), xi))(x)
        return jnp.mean((out - 0.95 * imitation_targets(x, band_over_scale)) ** 2)

    @jax.jit
    def fit(w):
        def body(carry, k):
            w, state = carry
            x = jax.random.normal(k, (512, policy.N_FEATURES))
            g = jax.grad(loss)(w, x)
            updates, state = opt.update(g, state)
            return (optax.apply_updates(w, updates), state), None

        keys = jax.random.split(jax.random.fold_in(key, 1), steps)
        (w, _), _ = jax.lax.scan(body, (w, opt.init(w)), keys)
        return w

    return np.asarray(fit(flat), np.float64)


def with_weights(base: Params, W: np.ndarray, hidden: tuple[int, ...], law: str) -> Params:
    """The grid of every candidate in every scenario: (P x S) points, candidate-major, each
    with its candidate's weights.

    Args:
        base: Params stacked over S scenarios (leading axis S), the learned law ``law``
            among their laws.
        W: (P, D) candidates' flat weights.
        hidden: the hidden layers' widths.
        law: the learned law's name (``Static.law.name``), its key in ``Params.law``.

    Returns:
        Params of P x S points (point ``c * S + s``: candidate c in scenario s), the law's
        ``weights`` float32.
    """
    n_scen = jax.tree.leaves(base)[0].shape[0]
    grid = jax.tree.map(lambda x: np.tile(np.asarray(x), (len(W),) + (1,) * (np.ndim(x) - 1)), base)
    weights = {
        k: np.repeat(np.stack([np.asarray(policy.unflatten(w, hidden)[k]) for w in W]), n_scen, 0)
        for k in policy.shapes(hidden)
    }
    own = {**grid.law, law: {**grid.law[law], "weights": jax.tree.map(np.float32, weights)}}
    return grid._replace(law=own)


def search(
    evaluate: Callable[[np.ndarray, int], np.ndarray],
    x0: np.ndarray,
    sigma0: float,
    generations: int,
    popsize: int,
    seed: int,
    checkpoint: Path,
    progress: Callable[[dict], None] = lambda row: None,
) -> dict:
    """Minimise ``evaluate`` by SepCMA from ``x0``, resuming from ``checkpoint`` when it
    holds this search's state (same ``x0``, ``sigma0``, ``popsize`` and ``seed``).

    Args:
        evaluate: ``evaluate(X (popsize, D), generation) -> losses (popsize,)``; non-finite
            losses rank last.
        x0: (D,) the search distribution's first mean.
        sigma0: its first step size.
        generations: generations in all (a resumed search runs only those left).
        popsize: candidates per generation.
        seed: seeds SepCMA; each generation draws from a seed of its own made from it.
        checkpoint: the pickle the state is written to, atomically, after every generation.
        progress: called with each generation's history row once it is checkpointed.

    Returns:
        ``{"mean", "best", "best_loss", "history"}``: the search distribution's last mean,
        the best candidate evaluated and its loss (``x0`` and inf while none is finite), one
        history row per generation (``generation``, ``mean_loss`` of the finite losses,
        ``best_loss``, ``sigma``).
    """
    settings = {"x0": x0.tobytes(), "sigma0": sigma0, "popsize": popsize, "seed": seed}
    state = None
    if checkpoint.exists():
        held = pickle.loads(checkpoint.read_bytes())
        if held["settings"] == settings:
            state = held
    if state is None:
        opt = SepCMA(mean=x0.copy(), sigma=sigma0, population_size=popsize, seed=seed)
        state = {"settings": settings, "opt": opt, "history": [], "best": x0, "best_loss": np.inf}
    opt = state["opt"]
    for g in range(len(state["history"]), generations):
        # Each generation's draws from its own seed: the package leaves its random state out
        # of a pickle, so a resumed search draws what the uninterrupted one draws.
        opt.reseed_rng(int(np.random.SeedSequence([seed, g]).generate_state(1)[0]))
        X = np.stack([opt.ask() for _ in range(popsize)])
        losses = np.asarray(evaluate(X, g), np.float64)
        ranked = np.where(np.isfinite(losses), losses, np.inf)
        opt.tell(list(zip(X, ranked, strict=True)))
        b = int(np.argmin(ranked))
        if ranked[b] < state["best_loss"]:
            state["best"], state["best_loss"] = X[b].copy(), float(ranked[b])
        row = {
            "generation": g,
            "mean_loss": float(np.mean(losses[np.isfinite(losses)]))
            if np.isfinite(losses).any()
            else np.nan,
            "best_loss": float(ranked[b]),
            "sigma": float(opt._sigma),  # the package exposes no public getter
        }
        state["history"].append(row)
        write_atomic(checkpoint, pickle.dumps(state))
        progress(row)
    return {
        "mean": np.asarray(opt.mean, np.float64).copy(),
        "best": state["best"],
        "best_loss": state["best_loss"],
        "history": state["history"],
    }
