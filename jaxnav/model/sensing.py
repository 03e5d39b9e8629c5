"""Sensing and the testbed's real-world effects (Sections III, IV-E).

Each effect is one parameter of ``NoiseParams`` and switches off at zero:

- print banding: spatial noise on the printed field, fixed for a trial (stripes across the
  print direction, a random sum of cosines drawn at the trial's start) [scalar units];
- the sensor's footprint: a reflectivity sensor sees a spot, not a point; a Gaussian spot of
  std ``footprint_m`` averages each banding cosine of wavenumber k by exp(-(k footprint_m)^2 / 2)
  (exact for a cosine; the smooth field itself varies too little over a spot of millimetres to
  matter, and the grey is quantized at the spot's centre);
- grey quantization and saturation: the printed grey is the field's colormap rounded to its
  resolution (Table 10) and clipped to [0, 1];
- sensor noise: white noise on each reflectivity reading [scalar units];
- sensor calibration: robot-to-robot differences of the reflectivity sensors (LED
  brightness, phototransistor gain, mounting height), drawn once per trial: robot i reads
  ``(1 + g_i) grey + o_i`` of the printed grey, with relative gain errors g_i of std
  ``sensor_gain_sigma`` and offsets o_i of std ``sensor_offset_sigma`` [grey, the sensor's
  0-1 range]. A difference of two robots' readings then carries a bias that the field's own
  differential must exceed, which matters most where the field is flat across the cluster;
- tracking noise: white noise on each robot's tracked pose, per axis [m, m, rad];
- tracking delay: the tracked pose is the true pose ``tracking_delay_s`` old (camera
  exposure, processing and the hop to the workstation), interpolated between servo steps;
- packet dropout and servo latency: see ``jaxnav.network``;
- robot-to-robot differences and wheel slip: see ``jaxnav.omnidrive``.

A reading is the printed grey under the robot plus sensor noise, saturated and expressed in
scalar units (the inverse grey map), so differentials are in the paper's scalar units.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.model import field, lanes
from jaxnav.model.angles import sincos, wrap
from jaxnav.model.lanes import Leaf


class NoiseParams(NamedTuple):
    """Real-world effects (array leaves); every one can be zero.

    Attributes:
        sensor_sigma: std of reading noise [scalar units].
        banding_sigma: std of the print banding [scalar units].
        banding_wavelength_min_m: shortest band wavelength [m].
        banding_wavelength_max_m: longest band wavelength [m].
        quantize: 1 to print at the field's grey resolution, 0 for a continuous print.
        tracking_sigma: (3,) std of tracked pose noise (x [m], y [m], theta [rad]).
        dropout_prob: probability that a command packet is lost.
        latency_s: delay of every command packet [s].
        latency_jitter_s: extra delay, uniform in [0, latency_jitter_s], per packet [s].
        footprint_m: std of the sensor's Gaussian spot on the print [m].
        tracking_delay_s: age of the tracked poses the controller receives [s].
        wheel_radius_sigma: relative std of each wheel's effective radius, robot to robot
            (see ``jaxnav.omnidrive``).
        motor_gain_sigma: relative std of each motor's gain, robot to robot (see
            ``jaxnav.omnidrive``).
        slip_sigma: relative std of the wheel slip on each robot's body velocity, per servo
            period (see ``jaxnav.omnidrive``).
        sensor_gain_sigma: std of each robot's sensor gain error (relative), per trial.
        sensor_offset_sigma: std of each robot's sensor offset [grey, of the 0-1 range],
            per trial.

    The fields after ``latency_jitter_s`` default to 0 (the model without them).
    """

    sensor_sigma: Leaf
    banding_sigma: Leaf
    banding_wavelength_min_m: Leaf
    banding_wavelength_max_m: Leaf
    quantize: Leaf
    tracking_sigma: Leaf
    dropout_prob: Leaf
    latency_s: Leaf
    latency_jitter_s: Leaf
    footprint_m: Leaf = 0.0
    tracking_delay_s: Leaf = 0.0
    wheel_radius_sigma: Leaf = 0.0
    motor_gain_sigma: Leaf = 0.0
    slip_sigma: Leaf = 0.0
    sensor_gain_sigma: Leaf = 0.0
    sensor_offset_sigma: Leaf = 0.0


class SensorCal(NamedTuple):
    """Each robot's reflectivity sensor as built, fixed for a trial: robot i reads
    ``gain[i] * grey + offset[i]`` of the printed grey under it, each (n, ...)."""

    gain: jax.Array
    offset: jax.Array


def draw_calibration(noise: NoiseParams, key: jax.Array, n_robots: int) -> SensorCal:
    """Per-robot sensor gains ``1 + sensor_gain_sigma eps`` and offsets
    ``sensor_offset_sigma eps'`` [grey] from standard normal draws (exactly 1 and 0 at
    zero).

    Args:
        noise: the effects' parameters (``sensor_gain_sigma``, ``sensor_offset_sigma``).
        key: the trial's calibration key.
        n_robots: n, robots in the cluster.

    Returns:
        The sensors' gains and offsets, each (n,).
    """
    k_g, k_o = jax.random.split(key)
    return SensorCal(
        1.0 + noise.sensor_gain_sigma * jax.random.normal(k_g, (n_robots,)),
        noise.sensor_offset_sigma * jax.random.normal(k_o, (n_robots,)),
    )


class Banding(NamedTuple):
    """Print banding of one trial as the sensor sees it:
    ``amp sum_k seen_k cos(k_k y + phase_k)``, each (K, ...) (any batch axes last)."""

    wavenumber: jax.Array  # [rad / m]
    phase: jax.Array  # [rad]
    seen: jax.Array | None = None  # the footprint's attenuation of each mode; None: a point


def draw_banding(
    noise: NoiseParams, key: jax.Array, n_modes: int, footprint: bool = False
) -> Banding:
    """Banding modes for one trial, wavelengths log-uniform in the configured range; with
    ``footprint``, as a sensor of ``noise.footprint_m`` sees them (else as a point does).

    Args:
        noise: the effects' parameters (``banding_wavelength_min_m``,
            ``banding_wavelength_max_m``, ``footprint_m``).
        key: the trial's banding key.
        n_modes: K, cosines in the banding.
        footprint: whether to attenuate the modes by the sensor's footprint (else
            ``seen`` is None).

    Returns:
        The trial's banding, wavenumbers [rad / m] and phases [rad] each (K,), phases
            uniform in [0, 2 pi).
    """
    k1, k2 = jax.random.split(key)
    lo, hi = jnp.log(noise.banding_wavelength_min_m), jnp.log(noise.banding_wavelength_max_m)
    wavelength = jnp.exp(lo + (hi - lo) * jax.random.uniform(k1, (n_modes,)))
    phase = 2.0 * jnp.pi * jax.random.uniform(k2, (n_modes,))
    wavenumber = 2.0 * jnp.pi / wavelength
    return Banding(
        wavenumber, phase, footprint_gain(noise.footprint_m, wavenumber) if footprint else None
    )


def footprint_gain(footprint_m: jax.Array, wavenumber: jax.Array) -> jax.Array:
    """(K,) factor by which a Gaussian spot of std ``footprint_m`` [m] averages cosines of
    wavenumbers (K,) [rad / m]: the spot's Fourier transform, exp(-(k footprint_m)^2 / 2)
    (exactly 1 at footprint_m = 0).

    Args:
        footprint_m: std of the sensor's Gaussian spot [m].
        wavenumber: (K,) the cosines' wavenumbers [rad / m].

    Returns:
        (K,) the attenuation of each cosine, at most 1.
    """
    return jnp.exp(-0.5 * jnp.square(wavenumber * footprint_m))


def banding_at(noise: NoiseParams, band: Banding, y: jax.Array) -> jax.Array:
    """Banding offset [scalar units] the sensor sees at ``y`` [m] (n, ...) (the bands run
    along x); its std over space is banding_sigma for a point sensor, less under a wider
    footprint.

    Args:
        noise: the effects' parameters (``banding_sigma`` [scalar units]).
        band: the trial's banding; its modes are (K, ...), with the batch axes of ``y``.
        y: (n, ...) the sensors' y positions [m].

    Returns:
        (n, ...) the banding offset [scalar units].
    """
    n_modes, n_inner = band.phase.shape[0], y.ndim - band.phase.ndim + 1
    amp = noise.banding_sigma * jnp.sqrt(2.0 / n_modes)
    k, phase = lanes.spread(band.wavenumber, n_inner), lanes.spread(band.phase, n_inner)
    modes = sincos(k * y + phase)[1]
    return amp * jnp.sum(
        modes if band.seen is None else lanes.spread(band.seen, n_inner) * modes, axis=0
    )


def read(
    fp: field.FieldParams,
    noise: NoiseParams,
    band: Banding,
    z_true: jax.Array,
    xy: jax.Array,
    eps: jax.Array,
    cal: SensorCal | None = None,
) -> jax.Array:
    """Readings [scalar units] (n, ...) of sensors at ``xy`` (n, 2, ...) where the field is
    ``z_true`` (n, ...).

    Print: z + banding, mapped to grey, quantized, saturated. Sensor: gain x grey + offset +
    noise, saturated, mapped back to scalar units.

    Args:
        fp: the field (its grey map and grey resolution).
        noise: the effects' parameters (``quantize``, ``sensor_sigma``, ``banding_sigma``).
        band: the trial's banding.
        z_true: (n, ...) the field's value under each sensor [scalar units].
        xy: (n, 2, ...) the sensors' positions [m].
        eps: (n, ...) standard normal draws for the sensor noise.
        cal: the sensors' gains and offsets (None: ideal sensors, the step without them).

    Returns:
        (n, ...) the readings [scalar units].
    """
    res = fp.grey_res * noise.quantize
    printed = jnp.clip(
        field.quantize(field.to_grey(fp, z_true + banding_at(noise, band, xy[:, 1])), res), 0.0, 1.0
    )
    grey_per_unit = (fp.grey_max - fp.grey_min) / (fp.z_hi - fp.z_lo)
    seen = printed if cal is None else cal.gain * printed + cal.offset
    measured = jnp.clip(seen + noise.sensor_sigma * grey_per_unit * eps, 0.0, 1.0)
    return field.from_grey(fp, measured)


def track(noise: NoiseParams, pose: jax.Array, eps: jax.Array) -> jax.Array:
    """Tracked poses (n, 3, ...): true poses plus per-axis Gaussian noise.

    Args:
        noise: the effects' parameters (``tracking_sigma``, (3,) [m, m, rad]).
        pose: (n, 3, ...) true (or delayed) poses [m, m, rad].
        eps: standard normal draws of the poses' shape.

    Returns:
        (n, 3, ...) the tracked poses [m, m, rad] (headings not wrapped).
    """
    return pose + noise.tracking_sigma * eps


def init_history(pose: jax.Array, n_slots: int) -> jax.Array:
    """(H, n, 3, ...) pose history of a trial's start: the initial poses (n, 3, ...) in every
    slot.

    Args:
        pose: (n, 3, ...) the initial poses [m, m, rad].
        n_slots: H, servo steps the history holds (``Static.track_slots``).

    Returns:
        (H, n, 3, ...) the history, newest first.
    """
    return jnp.broadcast_to(pose, (n_slots, *pose.shape))


def delayed(
    noise: NoiseParams, history: jax.Array, pose: jax.Array, dt_s: float
) -> tuple[jax.Array, jax.Array]:
    """The poses the tracking system reports now, ``tracking_delay_s`` old.

    Delays beyond H - 1 steps are held at H - 1 (the configuration refuses them).

    Args:
        noise: the effects' parameters (``tracking_delay_s`` [s]).
        history: (H, n, 3, ...) true poses of the last H servo steps, newest first.
        pose: (n, 3, ...) true poses now [m, m, rad].
        dt_s: servo period [s].

    Returns:
        The delayed poses (n, 3, ...), interpolated linearly between servo steps (headings
            by their wrapped difference), and the new history (H, n, 3, ...) with ``pose``
            first.
    """
    history = jnp.concatenate([pose[None], history[:-1]], axis=0)
    lag = noise.tracking_delay_s / dt_s
    k = jnp.clip(jnp.floor(lag), 0, history.shape[0] - 2).astype(jnp.int32)
    frac = jnp.clip(lag - k, 0.0, 1.0)
    newer, older = lanes.select(history[:-1], k), lanes.select(history[1:], k)
    step = older - newer
    step = jnp.stack([step[:, 0], step[:, 1], wrap(step[:, 2])], axis=1)
    return jnp.where(lag > 0, newer + frac * step, pose), history
