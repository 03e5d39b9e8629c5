"""The WiFi link: commands reach the robots late or not at all (Sections III, IV-E), and,
with ``sim.uplink``, so do the robots' readings (and poses) the workstation receives.

The workstation sends each robot a command every servo step. A packet is lost with
probability ``dropout_prob``; otherwise it arrives ``latency_s + U(0, latency_jitter_s)``
later, rounded to servo steps. Each robot applies the newest command that has arrived and keeps
its last one while nothing newer has (a lost packet means "keep the last command"). The
uplink is the same kind of link the other way: each robot's packet (its reading, and its
tracked pose with ``readings_and_poses``), the workstation holding the newest that arrived.

A link is a ring of the last ``L`` packets (``L`` static: the longest delay it can hold,
in steps, plus one), newest first, with the step at which each arrives.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.model import lanes
from jaxnav.model.sensing import NoiseParams

NEVER = jnp.iinfo(jnp.int32).max


class Link(NamedTuple):
    """In-flight packets, newest first: commands (k = 3) on the servo link, readings (k = 1)
    or readings and poses (k = 4) on the uplink.

    Attributes:
        cmd: (L, n, k, ...) packets sent at steps t, t-1, ..., t-L+1.
        arrive: (L, n, ...) step at which each arrives (NEVER if lost), int32.
        applied: (n, k, ...) the newest packet of each robot's that has arrived: the command
            each robot is executing, or the reading the workstation holds.
        applied_sent: (n, ...) step at which ``applied`` was sent, int32.

    (The lanes layout of ``jaxnav.lanes``: any batch axes last.)
    """

    cmd: jax.Array
    arrive: jax.Array
    applied: jax.Array
    applied_sent: jax.Array


def init_link(n_slots: int, n_robots: int = 5, width: int = 3) -> Link:
    """An empty link of one trial: nothing in flight, every robot executing zeros.

    Args:
        n_slots: L, the ring's length (the longest delay it holds, in steps, plus one).
        n_robots: n, robots in the cluster.
        width: k, numbers in a packet (3: a command).

    Returns:
        The link, without batch axes: every ``arrive`` NEVER, ``applied`` zeros and
            ``applied_sent`` -1 (before any step).
    """
    return Link(
        cmd=jnp.zeros((n_slots, n_robots, width)),
        arrive=jnp.full((n_slots, n_robots), NEVER, jnp.int32),
        applied=jnp.zeros((n_robots, width)),
        applied_sent=jnp.full((n_robots,), -1, jnp.int32),
    )


def send(
    noise: NoiseParams,
    link: Link,
    cmd: jax.Array,
    t: jax.Array,
    dt_s: float,
    u_drop: jax.Array,
    u_jit: jax.Array,
) -> Link:
    """Send ``cmd`` (n, k, ...) at step ``t`` and deliver what has arrived by then.

    Args:
        noise: the link's parameters (``dropout_prob``, ``latency_s``,
            ``latency_jitter_s``).
        link: the link before this step.
        cmd: (n, k, ...) packets sent at step ``t``: body-frame commands (v_x [m/s],
            v_y [m/s], omega [rad/s]), or the robots' readings (and poses).
        t: (...) int32, this step's index.
        dt_s: servo period [s] (delays are rounded to whole steps of it, at most L - 1).
        u_drop: (n, ...) uniform draws in [0, 1) for each packet's loss.
        u_jit: (n, ...) uniform draws in [0, 1) for each packet's latency jitter.

    Returns:
        The new link; ``link.applied`` is what the robots execute during step ``t``.
    """
    n_slots = link.cmd.shape[0]
    lost = u_drop < noise.dropout_prob
    delay_s = noise.latency_s + noise.latency_jitter_s * u_jit
    delay = jnp.clip(jnp.round(delay_s / dt_s), 0, n_slots - 1).astype(jnp.int32)
    arrive_new = jnp.where(lost, NEVER, t + delay)
    cmds = jnp.concatenate([cmd[None], link.cmd[:-1]], axis=0)
    arrive = jnp.concatenate([arrive_new[None], link.arrive[:-1]], axis=0)
    arrived = arrive <= t  # (L, n, ...)
    newest = jnp.argmax(arrived, axis=0)  # first True = most recently sent
    sent = t - newest
    take = jnp.any(arrived, axis=0) & (sent > link.applied_sent)
    candidate = lanes.select(cmds, newest[:, None])
    applied = jnp.where(take[:, None], candidate, link.applied)
    applied_sent = jnp.where(take, sent, link.applied_sent)
    return Link(cmds, arrive, applied, applied_sent)
