"""Sensing and the testbed's real-world effects (Sections III, IV-E).

Each effect is one parameter of :class:`NoiseParams` and switches off at zero:

- print banding: spatial noise on the printed field, fixed for a trial (stripes across the
  print direction, a random sum of cosines drawn at the trial's start) [scalar units];
- grey quantization and saturation: the printed grey is the field's colormap rounded to its
  resolution (Table 10) and clipped to [0, 1];
- sensor noise: white noise on each reflectivity reading [scalar units];
- tracking noise: white noise on each robot's tracked pose, per axis [m, m, rad];
- packet dropout and servo latency: see :mod:`jaxnav.network`.

A reading is the printed grey under the robot plus sensor noise, saturated and expressed in
scalar units (the inverse grey map), so differentials are in the paper's scalar units.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav import field


class NoiseParams(NamedTuple):
    """Real-world effects (array leaves); every one can be zero.

    Attributes:
        sensor_sigma: std of reading noise [scalar units].
        banding_sigma: std of the print banding [scalar units].
        banding_wavelength_min_m, banding_wavelength_max_m: range of band wavelengths [m].
        quantize: 1 to print at the field's grey resolution, 0 for a continuous print.
        tracking_sigma: (3,) std of tracked pose noise (x [m], y [m], theta [rad]).
        dropout_prob: probability that a command packet is lost.
        latency_s: delay of every command packet [s].
        latency_jitter_s: extra delay, uniform in [0, latency_jitter_s], per packet [s].
    """

    sensor_sigma: jax.Array
    banding_sigma: jax.Array
    banding_wavelength_min_m: jax.Array
    banding_wavelength_max_m: jax.Array
    quantize: jax.Array
    tracking_sigma: jax.Array
    dropout_prob: jax.Array
    latency_s: jax.Array
    latency_jitter_s: jax.Array


class Banding(NamedTuple):
    """Print banding of one trial: ``sum_k amp cos(k_k y + phase_k)``, each (K,)."""

    wavenumber: jax.Array  # [rad / m]
    phase: jax.Array  # [rad]


def draw_banding(noise: NoiseParams, key: jax.Array, n_modes: int) -> Banding:
    """Banding modes for one trial, wavelengths log-uniform in the configured range."""
    k1, k2 = jax.random.split(key)
    lo, hi = jnp.log(noise.banding_wavelength_min_m), jnp.log(noise.banding_wavelength_max_m)
    wavelength = jnp.exp(lo + (hi - lo) * jax.random.uniform(k1, (n_modes,)))
    phase = 2.0 * jnp.pi * jax.random.uniform(k2, (n_modes,))
    return Banding(2.0 * jnp.pi / wavelength, phase)


def banding_at(noise: NoiseParams, band: Banding, xy: jax.Array) -> jax.Array:
    """Banding offset [scalar units] at positions (..., 2); its std over space is banding_sigma."""
    n = band.phase.shape[-1]
    amp = noise.banding_sigma * jnp.sqrt(2.0 / n)
    return amp * jnp.sum(jnp.cos(band.wavenumber * xy[..., 1:2] + band.phase), axis=-1)


def read(
    fp: field.FieldParams, noise: NoiseParams, band: Banding, z_true: jax.Array,
    xy: jax.Array, key: jax.Array
) -> jax.Array:
    """Readings [scalar units] (...,) of sensors at ``xy`` (..., 2) where the field is ``z_true``.

    Print: z + banding, mapped to grey, quantized, saturated. Sensor: grey + noise, saturated,
    mapped back to scalar units.
    """
    res = fp.grey_res * noise.quantize
    printed = jnp.clip(field.quantize(field.to_grey(fp, z_true + banding_at(noise, band, xy)),
                                      res), 0.0, 1.0)
    grey_per_unit = (fp.grey_max - fp.grey_min) / (fp.z_hi - fp.z_lo)
    eps = jax.random.normal(key, z_true.shape, z_true.dtype)
    measured = jnp.clip(printed + noise.sensor_sigma * grey_per_unit * eps, 0.0, 1.0)
    return field.from_grey(fp, measured)


def track(noise: NoiseParams, pose: jax.Array, key: jax.Array) -> jax.Array:
    """Tracked poses (..., 5, 3): true poses plus per-axis Gaussian noise."""
    eps = jax.random.normal(key, pose.shape, pose.dtype)
    return pose + noise.tracking_sigma * eps
