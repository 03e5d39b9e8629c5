"""A ridge law of your own: the paper's eqs. 3, 5 and 6-7, with eq. 4's lateral command
proportional-integral instead of bang-bang (docs/own-controller.md)."""

import jax.numpy as jnp

from jaxnav import Action


def straddles(z, d):
    """Eqs. 6-7 without a margin: robot 1 above robots 2 and 3 (d = +1, a ridge) or below."""
    return (d * (z[0] - z[1]) > 0) & (d * (z[0] - z[2]) > 0)


class pi_ridge:  # noqa: N801 (named as the YAML names it: mylaws:pi_ridge)
    """State: the integral of eq. 4's lateral differential [scalar units x s]."""

    @staticmethod
    def init(params, obs):
        return jnp.zeros(())

    @staticmethod
    def step(params, integral, obs):
        z, d = obs.z, obs.direction
        s = jnp.where(straddles(z, d), 1.0, -1.0)  # off the feature: back up, as the paper
        lateral = (z[1] - z[2]) + (z[3] - z[4])  # eq. 4's (z2 - z3) + (z4 - z5)
        bound = params["i_max"]
        integral = jnp.clip(integral + lateral * obs.dt_s, -bound, bound)
        v_lat = params["k_lat"] * lateral + params["k_int"] * integral
        v_lat = d * jnp.clip(v_lat, -params["v_lat_max_m_s"], params["v_lat_max_m_s"])
        v_long = s * d * params["v_long_m_s"] * jnp.sign((z[1] - z[3]) + (z[2] - z[4]))  # eq. 3
        omega = d * params["omega_rad_s"] * jnp.sign((z[3] - z[4]) - (z[1] - z[2]))  # eq. 5
        return integral, Action(v=jnp.stack([v_long, v_lat, omega]), s=s)
