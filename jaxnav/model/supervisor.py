"""State machine (Section II-D, eqs. 6-7): is the cluster straddling its feature?

Ridge criterion (d = +1): z1 > z2 and z1 > z3. Trench criterion (d = -1): z1 < z2 and
z1 < z3. Both read ``d (z1 - z_i) > margin`` for i = 2, 3, with the margin of footnote 2
against noise. ``s = 1`` when the criterion holds, else ``s_off`` (-1 in the paper: back up
the surface until the feature is re-acquired; 0: halt).

Slow switching (Section II-B), beyond the paper: a hysteresis (the criterion lets go only
below ``margin - hysteresis``) and a dwell time (s follows the criterion only after it has
disagreed with s for ``dwell_s``). Both at zero give the paper's memoryless machine.

Smoothed for gradients (``nav.smooth_tau`` > 0, ``jaxnav.smooth``, used by
``jaxnav.tune`` only): each comparison ``d (z1 - z_i) > margin`` becomes
sigmoid((d (z1 - z_i) - margin) / tau), their "and" a product, and s the blend
``p + (1 - p) s_off`` of the two states by that probability-like weight p; the hysteresis'
"s is on" test is smoothed the same way. The dwell counter stays discrete (it counts steps
on which the criterion and s differ by more than 1/2, the exact ``!=`` at tau = 0), so its
own parameter dwell_s has no gradient and is not tunable.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from jaxnav.model import smooth

if TYPE_CHECKING:
    from typing import Any


def criterion(z: jax.Array, direction: jax.Array, margin: jax.Array) -> jax.Array:
    """Eqs. 6-7 for readings ``z`` (5, ...) of robots 1..5; True when straddling.

    Args:
        z: (5, ...) readings of robots 1..5 [scalar units].
        direction: (...) d, +1 ridge, -1 trench.
        margin: (...) the criterion's margin (footnote 2) [scalar units].

    Returns:
        (...) bool, ``d (z1 - z2) > margin`` and ``d (z1 - z3) > margin``.
    """
    a = direction * (z[0] - z[1])
    b = direction * (z[0] - z[2])
    return (a > margin) & (b > margin)


def next_state(
    z: jax.Array,
    direction: jax.Array,
    margin: jax.Array,
    s_off: jax.Array,
    tau: jax.Array | float = 0.0,
) -> jax.Array:
    """Controller state s (...,): 1 on the feature, ``s_off`` otherwise (the paper); smoothed
    (``tau`` > 0), the blend of the two by the smoothed criterion.

    Args:
        z: (5, ...) readings of robots 1..5 [scalar units].
        direction: (...) d, +1 ridge, -1 trench.
        margin: (...) the criterion's margin (footnote 2) [scalar units].
        s_off: (...) s when the criterion fails, -1 (the paper) or 0.
        tau: temperature of the smoothed simulator (``jaxnav.smooth``); 0: exact.

    Returns:
        (...) the state s.
    """
    a = direction * (z[0] - z[1])
    b = direction * (z[0] - z[2])
    on = smooth.step(a - margin, tau) * smooth.step(b - margin, tau)
    return jnp.where(
        smooth.is_smooth(tau),
        s_off + on * (1.0 - s_off),
        jnp.where(criterion(z, direction, margin), 1.0, s_off),
    )


def switch(
    nav: Any,
    s_prev: jax.Array,
    pending: jax.Array,
    z: jax.Array,
    dt_s: float | jax.Array,
    first: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """(s, pending steps) after this step's readings, with hysteresis and dwell time.

    Args:
        nav: the law's parameters, a ``jaxnav.navigation.NavParams`` (``direction``,
            ``margin``, ``s_off``, ``hysteresis``, ``dwell_s``, ``smooth_tau``).
        s_prev: (...) s of the previous step.
        pending: (...) int, consecutive steps the criterion has disagreed with ``s_prev``.
        z: (5, ...) readings of robots 1..5 [scalar units].
        dt_s: servo period [s].
        first: (...) bool, the trial's first step (s takes the criterion's value).

    Returns:
        (...) s of this step and (...) the pending steps after it (0 once s has switched,
            or while s agrees with the criterion).
    """
    tau = nav.smooth_tau
    margin = nav.margin - nav.hysteresis * smooth.step(s_prev - 0.5, tau)
    want = next_state(z, nav.direction, margin, nav.s_off, tau)
    # s takes the values 1 and s_off (-1 or 0), so at tau = 0 this is want != s_prev.
    pending = jnp.where(jnp.abs(want - s_prev) > 0.5, pending + 1, 0)
    go = first | (pending * dt_s >= nav.dwell_s - 1e-6 * dt_s)
    return jnp.where(go, want, s_prev), jnp.where(go, 0, pending)
