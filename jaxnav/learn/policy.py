"""A neural adaptive-navigation law: a small MLP from the cluster's differential readings to
the cluster command, run as any user's law (``jaxnav.controller``; ``law:
jaxnav.learn.policy:mlp`` in a controller file).

**Features** (6,), none of which depends on where the field is: the four differentials of
eqs. 3-5 (z2 - z4, z3 - z5, z2 - z3, z4 - z5) and the two of the straddle criterion (eqs. 6-7:
z1 - z2, z1 - z3), each times the scenario's direction d (so that one policy serves ridges,
d = +1, and trenches, d = -1, as the paper's laws do) and divided by ``feature_scale``
[scalar units].

**Command**: ``bounds * tanh(MLP(features))``, ``bounds`` = (``v_long_m_s``, ``v_lat_m_s``,
``omega_rad_s``), the paper's setpoints by default: the policy never commands more than the
paper's law does. Hidden layers are tanh. The metrics' s is the straddle criterion's (1 on
the feature, -1 off it), as the paper's state machine with no margin: the policy itself
reads the criterion's differentials and decides what to do off the feature.

**Parameters** (``params``): ``weights``, a dict ``w0, b0, w1, b1, ...`` (layer k: ``w_k``
(n_in, n_out), ``b_k`` (n_out,)), and the scalars above. The weights are array leaves, so a
batch of different policies runs as one program.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model import navigation, supervisor
from jaxnav.model.controller import Action, Observation

N_FEATURES = 6
N_ACTIONS = 3


def features(z: jax.Array, direction: jax.Array, scale: jax.Array) -> jax.Array:
    """(6,) features of one trial's readings (see the module docstring): the four
    differentials of eqs. 3-5 and the two of the straddle criterion (eqs. 6-7), times the
    direction, over the scale.

    Args:
        z: (5,) readings of robots 1..5 [scalar units].
        direction: the scenario's direction d: +1 ridge, -1 trench.
        scale: ``feature_scale``, the features' divisor [scalar units].

    Returns:
        (6,) ``d (z2 - z4, z3 - z5, z2 - z3, z4 - z5, z1 - z2, z1 - z3) / scale``.
    """
    criterion = jnp.stack([z[0] - z[1], z[0] - z[2]])
    return direction * jnp.concatenate([navigation.differentials(z), criterion]) / scale


def forward(weights: dict, x: jax.Array) -> jax.Array:
    """The MLP's output (3,) in (-1, 1) for features ``x`` (6,): every layer, the last
    included, is affine then tanh.

    Args:
        weights: the layers' weights, ``w0, b0, w1, b1, ...`` (layer k: ``w_k`` (n_in,
            n_out), ``b_k`` (n_out,)).
        x: (6,) features (``features``).

    Returns:
        (3,) output in (-1, 1), before the bounds of ``mlp``.
    """
    n_layers = len(weights) // 2
    h = x
    for k in range(n_layers):
        h = h @ weights[f"w{k}"] + weights[f"b{k}"]
        h = jnp.tanh(h)
    return h


def mlp(params: dict, obs: Observation) -> Action:
    """The policy as a law without state (``jaxnav.controller.of``).

    Args:
        params: the controller file's ``params``: ``weights`` (a dict, as ``forward``
            takes), ``feature_scale`` [scalar units], and the bounds ``v_long_m_s``,
            ``v_lat_m_s`` [m/s] and ``omega_rad_s`` [rad/s].
        obs: this servo step's observation (the readings ``z`` and ``direction`` are read).

    Returns:
        the command ``bounds * forward(weights, features)`` (3,) and s: 1 while the straddle
        criterion holds (no margin), else -1.
    """
    x = features(obs.z, obs.direction, params["feature_scale"])
    bounds = jnp.stack([params["v_long_m_s"], params["v_lat_m_s"], params["omega_rad_s"]])
    s = jnp.where(supervisor.criterion(obs.z, obs.direction, 0.0), 1.0, -1.0)
    return Action(v=bounds * forward(params["weights"], x), s=s)


def shapes(hidden: tuple[int, ...]) -> dict[str, tuple[int, ...]]:
    """Each weight's shape for hidden layer widths ``hidden``.

    Args:
        hidden: the hidden layers' widths, input side first.

    Returns:
        ``{"w0": (6, hidden[0]), "b0": (hidden[0],), ..., "wK": (hidden[-1], 3), "bK":
        (3,)}``, in layer order (the flat vector's order).
    """
    sizes = [N_FEATURES, *hidden, N_ACTIONS]
    out = {}
    for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        out[f"w{k}"], out[f"b{k}"] = (a, b), (b,)
    return out


def size(hidden: tuple[int, ...]) -> int:
    """Number of weights of the MLP.

    Args:
        hidden: the hidden layers' widths.

    Returns:
        D, the length of the flat weight vector.
    """
    return sum(int(np.prod(s)) for s in shapes(hidden).values())


def unflatten(flat: np.ndarray | jax.Array, hidden: tuple[int, ...]) -> dict:
    """The weights dict of a flat vector (D,) (``flatten``'s inverse).

    Args:
        flat: (D,) weights in ``shapes``' order (a NumPy or a JAX array; the dict's arrays
            are slices of it, of its type).
        hidden: the hidden layers' widths.

    Returns:
        ``{"w0": ..., "b0": ..., ...}`` shaped as ``shapes(hidden)``.
    """
    out, i = {}, 0
    for name, shape in shapes(hidden).items():
        n = int(np.prod(shape))
        out[name] = flat[i : i + n].reshape(shape)
        i += n
    return out


def flatten(weights: dict) -> np.ndarray:
    """The flat vector (D,) of a weights dict, in ``shapes``' order.

    Args:
        weights: ``w0, b0, w1, b1, ...`` as ``forward`` takes.

    Returns:
        (D,) float64 weights.
    """
    n_layers = len(weights) // 2
    names = [f"{p}{k}" for k in range(n_layers) for p in ("w", "b")]
    return np.concatenate([np.ravel(np.asarray(weights[n], np.float64)) for n in names])


def hidden_of(weights: dict) -> tuple[int, ...]:
    """The hidden layer widths of a weights dict.

    Args:
        weights: ``w0, b0, w1, b1, ...`` as ``forward`` takes.

    Returns:
        the widths, input side first (each ``b_k``'s length but the last layer's).
    """
    n_layers = len(weights) // 2
    return tuple(int(np.shape(weights[f"b{k}"])[0]) for k in range(n_layers - 1))


def glorot(key: jax.Array, hidden: tuple[int, ...]) -> np.ndarray:
    """Flat random weights (Glorot-uniform matrices, zero biases).

    Args:
        key: JAX PRNG key (``jax.random.key``).
        hidden: the hidden layers' widths.

    Returns:
        (D,) float64 weights in ``shapes``' order.
    """
    parts = []
    for name, shape in shapes(hidden).items():
        key, sub = jax.random.split(key)
        if name.startswith("w"):
            limit = np.sqrt(6.0 / (shape[0] + shape[1]))
            parts.append(np.asarray(jax.random.uniform(sub, shape, minval=-limit, maxval=limit)))
        else:
            parts.append(np.zeros(shape))
    return np.concatenate([np.ravel(p) for p in parts]).astype(np.float64)
