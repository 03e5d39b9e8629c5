"""State machine, AN laws, sensing and servo link against the paper's equations."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.engine import config
from jaxnav.model import field, navigation, network, sensing, supervisor


def _nav(direction=1.0, s_off=-1.0, margin=0.0, **beyond):
    """The paper's laws, or with the ``beyond`` the paper fields (band, filter_tau_s, ...)."""
    zero = {k: jnp.float32(0.0) for k in navigation.NavParams._fields}
    given = {
        **dict(
            v_x=0.1,
            v_y=0.1,
            omega_z=0.3,
            direction=direction,
            margin=margin,
            s_off=s_off,
            size_contrast=0.15,
            size_min_m=0.3,
            size_max_m=1.0,
        ),
        **beyond,
    }
    return navigation.NavParams(**{**zero, **{k: jnp.float32(v) for k, v in given.items()}})


def test_state_machine_eqs_6_7_with_margin_and_s_off():
    rng = np.random.default_rng(0)
    z = rng.normal(size=(2000, 5)).astype(np.float32)
    for d, s_off, margin in [
        (1.0, -1.0, 0.0),
        (-1.0, -1.0, 0.0),
        (1.0, 0.0, 0.3),
        (-1.0, 0.0, 0.3),
    ]:
        # The layers take a trial's axes first, any batch last (jaxnav.lanes).
        s = np.asarray(supervisor.next_state(jnp.asarray(z.T), d, margin, s_off))
        if d > 0:  # ridge: z1 > z2 and z1 > z3 (eq. 6), by the margin
            ok = (z[:, 0] > z[:, 1] + margin) & (z[:, 0] > z[:, 2] + margin)
        else:  # trench: z1 < z2 and z1 < z3 (eq. 7)
            ok = (z[:, 0] < z[:, 1] - margin) & (z[:, 0] < z[:, 2] - margin)
        np.testing.assert_array_equal(s, np.where(ok, 1.0, s_off))
        assert 0 < ok.sum() < len(ok)


def test_an_laws_eqs_3_5_written_out():
    rng = np.random.default_rng(1)
    z = rng.normal(size=(1000, 5)).astype(np.float32)
    s = rng.choice([-1.0, 0.0, 1.0], size=1000).astype(np.float32)
    for d in (1.0, -1.0):
        v = np.asarray(navigation.command(_nav(d), jnp.asarray(z.T), jnp.asarray(s))).T
        z1, z2, z3, z4, z5 = z.T
        np.testing.assert_allclose(v[:, 0], s * d * 0.1 * np.sign((z2 - z4) + (z3 - z5)))
        np.testing.assert_allclose(v[:, 1], d * 0.1 * np.sign((z2 - z3) + (z4 - z5)))
        np.testing.assert_allclose(v[:, 2], d * 0.3 * np.sign((z4 - z5) - (z2 - z3)), rtol=1e-6)


def test_an_law_moves_a_straddling_cluster_down_a_ridge_and_onto_it():
    """Geometry check: on a ridge along x whose height falls with x, a cluster offset to -y
    moves +x (descends) and +y (towards the crest), and turns towards the crest's heading."""

    def ridge(xy):
        return (1.0 - 0.2 * xy[..., 0]) / (1.0 + (xy[..., 1] - 0.1 * xy[..., 0]) ** 2)

    d = 0.5
    slots = np.array([[0, 0], [0, d], [0, -d], [d, d], [d, -d]], np.float32)
    z = ridge(slots + np.array([0.0, -0.1], np.float32))
    v = np.asarray(navigation.command(_nav(1.0), jnp.asarray(z), jnp.float32(1.0)))
    assert v[0] > 0 and v[1] > 0 and v[2] > 0


def test_sensor_noise_and_banding_have_their_configured_std():
    fp = field.paper_field(4)
    base = dict(
        sensor_sigma=0.0,
        banding_sigma=0.0,
        banding_wavelength_min_m=0.02,
        banding_wavelength_max_m=0.2,
        quantize=0.0,
        tracking_sigma=np.zeros(3),
        dropout_prob=0.0,
        latency_s=0.0,
        latency_jitter_s=0.0,
    )
    xy = jnp.asarray(np.random.default_rng(2).uniform(-1, 1, (20000, 2)), jnp.float32)
    z = field.value(fp, xy)
    key = jax.random.key(0)
    eps = jax.random.normal(key, z.shape)
    band0 = sensing.draw_banding(sensing.NoiseParams(**base), key, 8)
    clean = sensing.read(fp, sensing.NoiseParams(**base), band0, z, xy, eps)
    np.testing.assert_allclose(np.asarray(clean), np.asarray(z), atol=1e-5)
    noisy = sensing.read(
        fp, sensing.NoiseParams(**{**base, "sensor_sigma": 0.01}), band0, z, xy, eps
    )
    assert abs(float(jnp.std(noisy - z)) - 0.01) < 0.001
    nb = sensing.NoiseParams(**{**base, "banding_sigma": 0.05})
    stds = [
        float(jnp.std(sensing.read(fp, nb, sensing.draw_banding(nb, k, 8), z, xy, eps) - z))
        for k in jax.random.split(key, 20)
    ]
    assert abs(np.mean(stds) - 0.05) < 0.01


def test_tracking_noise_per_axis():
    nz = sensing.NoiseParams(
        0.0, 0.0, 0.02, 0.2, 0.0, jnp.array([0.007, 0.003, 0.002]), 0.0, 0.0, 0.0
    )
    pose = jnp.zeros((20000, 5, 3))
    err = np.asarray(sensing.track(nz, pose, jax.random.normal(jax.random.key(0), pose.shape)))
    np.testing.assert_allclose(err.reshape(-1, 3).std(0), [0.007, 0.003, 0.002], rtol=0.03)


def _run_link(dropout, latency, jitter, n_steps=200):
    nz = config.paper_params(1, "none")[0].noise._replace(
        dropout_prob=np.float32(dropout),
        latency_s=np.float32(latency),
        latency_jitter_s=np.float32(jitter),
    )
    cmds = jnp.arange(1, n_steps + 1, dtype=jnp.float32)[:, None, None] * jnp.ones((1, 5, 3))

    def body(link, t):
        u_drop, u_jit = jax.random.uniform(jax.random.fold_in(jax.random.key(0), t), (2, 5))
        link = network.send(nz, link, cmds[t], t, 0.1, u_drop, u_jit)
        return link, (link.applied[:, 0], link.applied_sent)

    _, (applied, sent) = jax.lax.scan(body, network.init_link(11), jnp.arange(n_steps))
    return np.asarray(applied), np.asarray(sent)


def test_link_keeps_the_last_command_when_packets_drop():
    applied, sent = _run_link(dropout=0.5, latency=0.0, jitter=0.0)
    t = np.arange(len(applied))[:, None]
    # Each robot executes a command that was sent, never a future one, never an older one
    # than it had, and keeps it while packets drop.
    have = sent >= 0
    np.testing.assert_array_equal(applied[have], sent[have] + 1.0)
    assert np.all(sent <= t) and np.all(np.diff(sent, axis=0) >= 0)
    held = np.diff(sent, axis=0) == 0
    assert 0.3 < held.mean() < 0.7
    all_lost, _ = _run_link(dropout=1.0, latency=0.0, jitter=0.0)
    np.testing.assert_array_equal(all_lost, 0.0)


def test_link_latency_jitter_bounds_the_age_of_commands():
    applied, sent = _run_link(dropout=0.0, latency=0.2, jitter=0.5)
    age = np.arange(len(applied))[:, None] - sent
    assert age[20:].min() >= 2 and age[20:].max() <= 7
