"""Shared by the tests that check the engine step by step against the NumPy loop."""

import jax

from jaxnav.model import rollout


def states_and_records(params, key, static):
    """Scan ``jaxnav.rollout.step`` over ``static.n_steps`` steps of one trial (``key``):
    the state before every step and the step's record, each with a leading (n_steps,) axis."""
    noise_key = rollout.split_key(key).noise

    def body(st, _):
        new, rec = rollout.step(params, st, jax.random.fold_in(noise_key, st.t), static)
        return new, (st, rec)

    return jax.lax.scan(body, rollout.init(params, key, static), None, length=static.n_steps)[1]
