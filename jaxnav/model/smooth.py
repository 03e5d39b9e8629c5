"""The one switch between the exact simulator and the smoothed one used for gradients.

The paper's controller is made of steps: the bang-bang laws (eqs. 3-5, sign), the straddle
criterion (eqs. 6-7, a comparison) and the choices that hang on s (the hysteresis, the size
law). Their derivatives are zero almost everywhere, so a gradient through the exact
simulator says nothing about speeds, margins or cluster sizes. ``jaxnav.tune`` runs the
same step function with a temperature ``tau`` > 0 (``NavParams.smooth_tau``, an array leaf,
so annealing it does not recompile), which replaces each step by a smooth one of width
``tau``:

- sign(x) -> tanh(x / tau)  (``sign``),
- [x > 0] -> sigmoid(x / tau)  (``step``).

At ``tau = 0`` both return the exact value itself (a ``where`` on the exact expression), so
every result of the exact simulator is unchanged bit for bit. As ``tau`` -> 0 the smooth
forms converge pointwise to the exact ones (except at x = 0 itself).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _safe(tau: jax.Array | float) -> jax.Array:
    # The smooth branch is evaluated at tau = 0 too (then discarded by the where); a safe
    # divisor keeps its value, and so its gradient, finite.
    return jnp.where(tau > 0, tau, 1.0)


def sign(x: jax.Array, tau: jax.Array | float) -> jax.Array:
    """sign(x) at ``tau = 0``, else tanh(x / tau).

    Args:
        x: the argument, any shape.
        tau: temperature (``NavParams.smooth_tau``), broadcasting against ``x``; 0 gives the
            exact sign.

    Returns:
        sign(x) or tanh(x / tau), ``x`` and ``tau`` broadcast together.
    """
    return jnp.where(tau > 0, jnp.tanh(x / _safe(tau)), jnp.sign(x))


def step(x: jax.Array, tau: jax.Array | float) -> jax.Array:
    """1.0 where x > 0 else 0.0 at ``tau = 0``, else sigmoid(x / tau) (float, shape of x).

    Args:
        x: the argument, any shape (floats: the exact step takes its dtype).
        tau: temperature (``NavParams.smooth_tau``), broadcasting against ``x``; 0 gives the
            exact step.

    Returns:
        [x > 0] or sigmoid(x / tau) as floats.
    """
    return jnp.where(tau > 0, jax.nn.sigmoid(x / _safe(tau)), (x > 0).astype(x.dtype))


def is_smooth(tau: jax.Array | float) -> jax.Array | bool:
    """Whether the step runs smoothed (a bool array; a bool for a float ``tau``).

    Args:
        tau: temperature (``NavParams.smooth_tau``), any shape.

    Returns:
        ``tau > 0``, the shape of ``tau``.
    """
    return tau > 0
