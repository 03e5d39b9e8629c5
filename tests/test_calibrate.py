"""python -m jaxnav.calibrate: the score against closed forms and brute force, the loop
recovering a known parameter from a synthetic testbed's trials (the user-CSV path end to
end), its outputs, and bad target files refused by name."""

import itertools

import numpy as np
import pandas as pd
import pytest
import yaml
from omegaconf import OmegaConf
from scipy import stats as sps

from jaxnav import calibrate, runs
from jaxnav.engine import catalog, config
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import parse


def test_crps_against_its_definition_and_the_gaussian_closed_form():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=7), np.array([-0.3, 0.4, 2.5])
    pairs = [abs(a - b) for a, b in itertools.permutations(x, 2)]
    brute = [np.mean(np.abs(x - v)) - 0.5 * np.mean(pairs) for v in y]
    np.testing.assert_allclose(calibrate.crps(x, y), brute, rtol=1e-12)
    # Of N(mu, s): s [z (2 Phi(z) - 1) + 2 phi(z) - 1 / sqrt(pi)], z = (y - mu) / s.
    big = rng.normal(1.0, 0.5, 40000)
    z = (y - 1.0) / 0.5
    exact = 0.5 * (z * (2 * sps.norm.cdf(z) - 1) + 2 * sps.norm.pdf(z) - 1 / np.sqrt(np.pi))
    np.testing.assert_allclose(calibrate.crps(big, y), exact, atol=4e-3)
    # Proper: a sample from the measured values' own distribution scores best.
    obs = rng.normal(0.0, 1.0, 200)
    scores = {s: calibrate.crps(rng.normal(0.0, s, 4000), obs).mean() for s in (0.5, 1, 2)}
    assert min(scores, key=scores.get) == 1


def test_the_paper_targets_are_tables_1_to_8():
    t = calibrate.paper_targets()
    assert len(t) == 4 * (5 + 7) + 1  # and exp 4's time to its saddle (IV-D)
    assert t[t.metric == "t_reach_s"]["value"].item() == 70
    exp4 = t[(t.scenario == "exp4") & (t.metric == "tracking_rms_m")]["value"]
    np.testing.assert_allclose(exp4.mean() * 1e3, 70.854, atol=0.01)  # the text's 70.85 mm
    assert t[(t.scenario == "exp3") & (t.metric == "rms_beta5_rad")]["value"].item() == 0.3675


TRUTH = 1.0  # controller.k_d of the synthetic testbed (the fit starts at 2.5)
MODEL = ["scenario.duration_s=15", "noise.sensor_sigma=0.003", "robot.counts_per_rev=0"]


@pytest.fixture(scope="module")
def recovered(tmp_path_factory):
    """A synthetic testbed: 48 exp 1 trials of a model whose formation gain k_d is 1, as a
    lab's CSV (its d_i errors); then a fit of k_d from 2.5 to those trials."""
    tmp = tmp_path_factory.mktemp("calibrate")
    cfgs = {"exp1": config.compose(["scenario=exp1", "noise=none", *MODEL])}
    lab = calibrate.Batch(cfgs, ["controller.k_d"], 4, seed=7, chunk_rows=64)
    rows = lab.run(np.array([[TRUTH]]), 48, trial0=5000)
    csv = tmp / "lab.csv"
    rows[["scenario", "rms_d2_m", "rms_d3_m", "rms_d4_m", "rms_d5_m"]].to_csv(csv, index=False)
    argv = [
        f"targets={csv}",
        "params=[controller.k_d]",
        "calibrate.base=[noise=none]",
        "calibrate.generations=8",
        "calibrate.popsize=6",
        "calibrate.trials=32",
        "calibrate.validation_trials=16",
        "calibrate.sigma0=0.2",
        "calibrate.w_fail=0",
        "calibrate.figures=false",
        *MODEL,
        "controller.k_d=2.5",
    ]
    return calibrate.calibrate(argv, tmp / "run"), cfgs


@pytest.mark.slow
def test_the_fit_recovers_the_testbeds_gain(recovered):
    res, _ = recovered
    (fitted,) = res["fitted"]
    assert abs(fitted - TRUTH) < 0.25, fitted
    h = res["history"]
    assert h.best_loss.iloc[-1] < h.best_loss.iloc[0]
    val = res["validation"]
    # The calibrated model ranks the lab's trials closer to the middle than the start does.
    assert (val.rank_calibrated - 50).abs().mean() < (val.rank_start - 50).abs().mean()


def test_the_run_directory_is_found_with_its_fit_and_summary(recovered):
    res, _ = recovered
    run = catalog.read(res["out"])
    assert run.command == "calibrate" and run.finished
    assert run.headline["summary"] == res["summary"]
    assert run.headline["fitted"] == {"controller.k_d": float(res["fitted"][0])}
    assert run.config["calibrate.generations"] == 8 and run.config["controller.k_d"] == 2.5
    listed = runs.list_table(res["out"].parent, ["command=calibrate", "controller.k_d=2.5"])
    assert list(listed["dir"]) == ["run"] and listed["finished"][0] == "yes"
    assert listed["headline"][0] == next(x for x in res["summary"] if x.startswith("calibrated"))


def test_the_outputs_run_as_a_preset_and_as_a_sweep(recovered):
    res, _ = recovered
    out = res["out"]
    for f in ("calibrated.yaml", "sweep.yaml", "history.csv", "validation.csv", "validation.md"):
        assert (out / f).is_file(), f
    preset = yaml.safe_load((out / "calibrated.yaml").read_text())
    assert preset["controller"]["k_d"] == res["fitted"][0]  # exactly: the validated value
    assert (out / "calibrated.yaml").read_text().startswith("# @package _global_")
    # What the validation ran: the base model with the fitted value set.
    validated = config.compose(["scenario=exp1", "noise=none", *MODEL])
    OmegaConf.update(validated, "controller.k_d", float(res["fitted"][0]))
    # The preset, as a user's noise=fit, and the sweep file compose to it, every value.
    mine = out / "mine" / "noise"
    mine.mkdir(parents=True)
    (mine / "fit.yaml").write_text((out / "calibrated.yaml").read_text())
    as_preset = config.compose(
        ["scenario=exp1", f"hydra.searchpath=[file://{mine.parent}]", "noise=fit"]
    )
    assert OmegaConf.to_container(as_preset) == OmegaConf.to_container(validated)
    plan = parse([f"sweep={out / 'sweep.yaml'}"])
    as_sweep = config.compose([o for o in plan.fixed if not o.startswith("sweep=")])
    assert OmegaConf.to_container(as_sweep) == OmegaConf.to_container(validated)
    assert len(pd.read_csv(out / "history.csv")) == 8


def test_the_preset_composes_to_the_model_it_was_fitted_on(tmp_path):
    # It once took the first noise= of its base where Hydra takes the last, dropped the
    # base's other overrides, nested a calibrated base as noise: noise:, read the base's
    # preset from the shipped conf/ alone, and rounded the fitted values to 4 digits.
    base = [
        "noise=harsh",
        "noise=calibrated",
        "robot.v_max_m_s=0.25",
        "scenario.start_v=-0.3",
        "controller=proportional",
    ]
    cfg = config.compose(["scenario=exp4", *base])
    names, values = ["noise.sensor_sigma", "controller.k_d"], np.array([0.00512345678, 1.2345678])
    text = calibrate.preset_text(names, values, cfg, base, "fitted by a test")
    assert "fitted with controller=proportional" in text
    (tmp_path / "noise").mkdir()
    (tmp_path / "noise" / "fit.yaml").write_text(text)
    got = config.compose(
        [
            "scenario=exp4",
            f"hydra.searchpath=[file://{tmp_path}]",
            "noise=fit",
            "controller=proportional",
        ]
    )
    for k, v in zip(names, values, strict=True):
        OmegaConf.update(cfg, k, float(v))
    assert OmegaConf.to_container(got) == OmegaConf.to_container(cfg)


@pytest.mark.parametrize(
    "content, says",
    [
        ("trial,tracking_rms_m\n1,0.1\n", "no 'scenario' column"),
        ("scenario,tracking_rms_mm\nexp1,82\n", "unknown column(s) tracking_rms_mm"),
        ("scenario,tracking_rms_m\nexp9,0.1\n", "scenario(s) exp9 not in conf/scenario"),
        ("scenario,tracking_rms_m\nexp1,-0.1\n", "tracking_rms_m=-0.1"),
        ("scenario,tracking_rms_m\nexp1,abc\n", "no numeric metric value"),
        ("", "not a CSV file"),
    ],
)
def test_bad_target_files_are_refused_by_name(tmp_path, content, says):
    path = tmp_path / "t.csv"
    path.write_text(content)
    with pytest.raises(ConfigError, match=None) as err:
        calibrate.csv_targets(path)
    assert says in str(err.value) and str(path) in str(err.value)
    with pytest.raises(ConfigError, match="no such file"):
        calibrate.csv_targets(tmp_path / "missing.csv")


@pytest.mark.parametrize(
    "argv, says",
    [
        (["params=[noise.nonsense]"], "params=noise.nonsense: no plausible range"),
        (["params=[]"], "nothing to fit"),
        (["calibrate.ranges.noise.slip_sigma=[0.3,0.1]"], "not a range"),
        (["calibrate.trials=0"], "calibrate.trials=0"),
        (["holdout=exp7"], "holdout=exp7: not a scenario of the targets"),
        (["calibrate.method=abc", "calibrate.abc_samples=50"], "accepts 5 sets; a posterior"),
    ],
)
def test_bad_settings_are_refused_before_anything_runs(argv, says):
    with pytest.raises(ConfigError) as err:
        calibrate.calibrate(argv)
    assert says in str(err.value)


@pytest.fixture(scope="module")
def posterior_run(tmp_path_factory):
    """The synthetic testbed's trials (k_d = 1), one of them an impossible 5 m d_2 error,
    and a posterior over k_d and a key that changes nothing (the banding's wavelength, with
    no banding)."""
    tmp = tmp_path_factory.mktemp("posterior")
    cfgs = {"exp1": config.compose(["scenario=exp1", "noise=none", *MODEL])}
    lab = calibrate.Batch(cfgs, ["controller.k_d"], 4, seed=7, chunk_rows=64)
    rows = lab.run(np.array([[TRUTH]]), 24, trial0=5000)
    rows = rows[["scenario", "rms_d2_m", "rms_d4_m"]]
    rows.loc[rows.index[0], "rms_d2_m"] = 5.0
    csv = tmp / "lab.csv"
    rows.to_csv(csv, index=False)
    argv = [
        f"targets={csv}",
        "params=[controller.k_d,noise.banding_wavelength_max_m]",
        "calibrate.base=[noise=none]",
        "calibrate.method=abc",
        "calibrate.abc_samples=80",
        "calibrate.abc_accept=0.25",
        "calibrate.popsize=8",
        "calibrate.trials=16",
        "calibrate.validation_trials=8",
        "calibrate.w_fail=0",
        "calibrate.figures=false",
        *MODEL,
    ]
    return calibrate.calibrate(argv, tmp / "run")


def test_the_posterior_pins_what_the_trials_decide_and_leaves_the_rest_free(posterior_run):
    """``calibrate.method=abc``: the accepted sets' k_d lies about the testbed's and its
    interval is narrow; the wavelength of an absent banding, which changes no trial, keeps
    most of its prior's width; the posterior predictive puts the lab's values inside and
    names the impossible one, which no prior set reaches."""
    out = posterior_run["out"]
    shrink = pd.read_csv(out / "posterior.csv").set_index("param")
    kd, wl = shrink.loc["controller.k_d"], shrink.loc["noise.banding_wavelength_max_m"]
    assert kd.pinned and abs(kd["median"] - TRUTH) < 0.4, kd
    assert not wl.pinned and wl.width_ratio > 0.6, wl
    samples = posterior_run["history"]
    assert len(samples) == 80 and samples.accepted.sum() == 20
    accepted = samples.loc[samples.accepted, "loss"]
    assert accepted.max() <= samples.loc[~samples.accepted, "loss"].min()
    checks = pd.read_csv(out / "predictive.csv")
    impossible = checks.value == 5.0
    assert checks.reachable[~impossible].all() and not checks.reachable[impossible].any()
    assert checks.inside_posterior[~impossible].mean() > 0.8  # on other trials than the fit's
    line = next(x for x in posterior_run["summary"] if x.startswith("out of the model's reach"))
    assert "1/48" in line and "rms_d2_m 5 " in line, line
    # One set at a time: the most values inside at once is that of some set, never all 48.
    most = samples.n_inside.max()
    line = next(x for x in posterior_run["summary"] if x.startswith("one set at a time"))
    assert 0 < most < 48 and f"at most {most}/48" in line, line
    assert (out / "calibrated.yaml").is_file()  # the point: the set of smallest loss


def test_accepted_sets_are_the_smallest_losses_and_never_a_nan():
    from jaxnav.calibrate import posterior

    losses = np.array([0.5, np.nan, 0.1, 0.3, 0.2, np.inf])
    np.testing.assert_array_equal(
        posterior.accepted(losses, 0.5), [False, False, True, False, True, False]
    )
    assert posterior.accepted(losses, 0.01).sum() == 1
