"""Run directories found again (python -m jaxnav.runs list, compare; jaxnav.engine.catalog)
and logged to MLflow (tracker=mlflow; jaxnav.tracker), read back through MLflow's own API.

The tools' run directories (tune, calibrate, learn, sensitivity) are read back in their own
test modules, where their runs are made.
"""

import shutil

import numpy as np
import pandas as pd
import pytest
import yaml
from scipy import stats as sps

from jaxnav import runs, sweep, tracker
from jaxnav.engine import catalog
from jaxnav.engine.config import ConfigError

# Two grid points of few short trials: A with the paper's effects, B without any (same
# seed: the same trials), C as A on another seed.
SMALL = [
    "scenario=exp1",
    "cluster_size=0.5,0.7",
    "trials=24",
    "duration_s=3",
    "record=0",
    "figures=false",
]


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """outputs/ with three sweeps (a, b, c) and an unfinished copy of a (d)."""
    root = tmp_path_factory.mktemp("outputs")
    sweep.run_sweep([*SMALL, "noise=paper"], root / "day1" / "a")
    sweep.run_sweep([*SMALL, "noise=none"], root / "day1" / "b")
    sweep.run_sweep([*SMALL, "noise=paper", "seed=1"], root / "day2" / "c")
    shutil.copytree(root / "day1" / "a", root / "day2" / "d")
    (root / "day2" / "d" / "results.parquet").unlink()
    return root


def test_list_finds_every_sweep_once_with_its_grid_trials_and_state(root):
    table = runs.list_table(root, [])
    assert list(table.columns) == [
        "dir",
        "date",
        "command",
        "grid",
        "trials",
        "headline",
        "finished",
    ]
    assert sorted(table["dir"]) == ["day1/a", "day1/b", "day2/c", "day2/d"]
    assert set(table["command"]) == {"sweep"} and set(table["grid"]) == {"cluster_size(2)"}
    assert set(table["trials"]) == {"48"}
    by_dir = table.set_index("dir")
    assert by_dir.loc["day2/d", "finished"] == "no" and by_dir.loc["day1/a", "finished"] == "yes"
    summary = pd.read_csv(root / "day1" / "a" / "summary.csv")
    lo, hi = summary["tracking_rms_median_m"].min(), summary["tracking_rms_median_m"].max()
    assert f"tracking median {lo:.4g}-{hi:.4g} m" in by_dir.loc["day1/a", "headline"]
    assert by_dir.loc["day2/d", "headline"] == ""  # unfinished: no numbers


def test_list_filters_by_group_choice_key_value_and_command(root):
    def dirs(*filters):
        return sorted(runs.list_table(root, list(filters))["dir"])

    assert dirs("noise=none") == ["day1/b"]
    assert dirs("noise=paper") == ["day1/a", "day2/c", "day2/d"]
    assert dirs("scenario=exp1", "seed=1") == ["day2/c"]
    assert dirs("cluster_size=0.70") == dirs("cluster_size=.7") == dirs()  # a point, by value
    assert dirs("cluster_size=0.6") == []
    assert dirs("noise.sensor_sigma=0.0") == ["day1/b"]  # a resolved key
    assert dirs("controller=paper", "field=paper") == dirs()  # the default choices
    assert dirs("command=tune") == []
    with pytest.raises(ConfigError, match="noise: a filter is key=value"):
        runs.list_table(root, ["noise"])
    with pytest.raises(ConfigError, match="not a directory"):
        runs.list_table(root / "nothing", [])


def test_a_run_directory_inside_another_is_part_of_it_and_an_empty_root_lists_nothing(
    root, tmp_path
):
    shutil.copytree(root / "day1" / "a", tmp_path / "a")
    shutil.copytree(root / "day1" / "b", tmp_path / "a" / "inner")  # e.g. a learner's sweep
    assert list(runs.list_table(tmp_path, [])["dir"]) == ["a"]
    (tmp_path / "empty").mkdir()
    assert runs.list_table(tmp_path / "empty", []).empty
    with pytest.raises(ConfigError, match="not a run directory"):
        catalog.read(tmp_path / "empty")


def test_compare_names_the_keys_that_differ_and_the_summaries_side_by_side(root):
    a, b = catalog.read(root / "day1" / "a"), catalog.read(root / "day1" / "b")
    keys = runs.differing_keys(a, b).set_index("key")
    # noise=paper against noise=none: the effects' values differ, the scenario's do not.
    assert keys.loc["noise.sensor_sigma", "B"] == "0.0" and "noise.dropout_prob" in keys.index
    assert not any(k.startswith(("scenario.", "controller.")) for k in keys.index)
    table = runs.side_by_side(a, b)
    sa = pd.read_csv(a.path / "summary.csv")
    sb = pd.read_csv(b.path / "summary.csv")
    for g in range(2):
        rows = table[table["cluster_size"] == str(sa["cluster_size"][g])].set_index("value")
        for col in ("success_rate", "tracking_rms_mean_m", "rms_d2_mean_m"):
            va, vb = sa[col][g], sb[col][g]
            assert rows.loc[col, "A"] == f"{va:.4g}" and rows.loc[col, "B"] == f"{vb:.4g}"
            assert rows.loc[col, "B - A"] == f"{vb - va:.4g}"
    assert "success_lo" in set(table["value"])
    assert len(runs.side_by_side(a, b, every=True)) > len(table)


def test_compare_pairs_the_trials_of_one_seed_as_an_independent_paired_test_does(root):
    a, b = catalog.read(root / "day1" / "a"), catalog.read(root / "day1" / "b")
    table, why = runs.paired(a, b)
    assert why == "" and len(table) == 2
    ra = pd.read_parquet(a.path / "results.parquet")
    rb = pd.read_parquet(b.path / "results.parquet")
    for _, row in table.iterrows():
        ga = ra[ra["cluster_size"] == row["cluster_size"]].set_index("trial").sort_index()
        gb = rb[rb["cluster_size"] == row["cluster_size"]].set_index("trial").sort_index()
        assert row["pairs"] == len(ga) == 24
        sa, sb = ga["success"].to_numpy(bool), gb["success"].to_numpy(bool)
        assert row["wins"] == np.sum(~sa & sb) and row["losses"] == np.sum(sa & ~sb)
        kept = ~(ga["diverged"] | ga["out_of_bounds"] | gb["diverged"] | gb["out_of_bounds"])
        kept &= np.isfinite(ga["tracking_rms_m"]) & np.isfinite(gb["tracking_rms_m"])
        x, y = ga["tracking_rms_m"][kept], gb["tracking_rms_m"][kept]
        t = sps.ttest_rel(y, x)
        assert row["tracking_rms B - A [m]"] == f"{(y - x).mean():.4g}"
        ci = t.confidence_interval(0.95)
        assert row["95% interval [m]"] == f"[{ci.low:.4g}, {ci.high:.4g}]"
        assert row["t-test p"] == f"{t.pvalue:.4g}"
    text = runs.compare_text(a.path, b.path)
    assert "paired differences on the same trials (seed=0" in text
    assert table.to_markdown(index=False) in text


def test_compare_says_why_it_does_not_pair(root):
    a, c = catalog.read(root / "day1" / "a"), catalog.read(root / "day2" / "c")
    table, why = runs.paired(a, c)
    assert table is None and "the seeds differ (A seed=0, B seed=1)" in why
    assert why in runs.compare_text(a.path, c.path)
    assert "no config key differs" not in runs.compare_text(a.path, c.path)  # seed differs
    d = catalog.read(root / "day2" / "d")
    table, why = runs.paired(a, d)
    assert table is None and "need both sweeps finished" in why


def test_compare_refuses_a_run_without_its_summary(root, tmp_path):
    shutil.copytree(root / "day1" / "b", tmp_path / "b")
    (tmp_path / "b" / "summary.csv").unlink()
    with pytest.raises(ConfigError, match="b: no summary.csv yet"):
        runs.compare_text(root / "day1" / "a", tmp_path / "b")


def test_the_command_line_prints_the_list_and_a_bad_filter_in_one_line(root, capsys):
    runs.main(["list", str(root), "noise=none"])
    out = capsys.readouterr().out
    assert "day1/b" in out and "day1/a" not in out
    runs.main(["list", str(root), "noise=harsh"])
    assert capsys.readouterr().out.startswith("no run directories under")
    with pytest.raises(SystemExit) as err:
        runs.main(["list", str(root), "noise"])
    assert err.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "jaxnav.runs: error: noise: a filter is key=value (scenario=exp3, noise=calibrated, "
        "command=tune)"
    ]


# --- tracker=mlflow ------------------------------------------------------------------------


def _client(uri):
    pytest.importorskip("mlflow")  # the extra jaxnav[mlflow], which jaxnav[dev] installs
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def _runs(client, experiment="jaxnav"):
    exp = client.get_experiment_by_name(experiment)
    every = client.search_runs([exp.experiment_id])
    parents = [r for r in every if "mlflow.parentRunId" not in r.data.tags]
    children = [r for r in every if "mlflow.parentRunId" in r.data.tags]
    return parents, children


def test_a_tracked_sweep_reads_back_through_mlflow_and_logging_again_adds_nothing(tmp_path):
    uri = f"sqlite:///{tmp_path / 'store.db'}"
    client = _client(uri)
    out = tmp_path / "run"
    sweep.run_sweep([*SMALL, "noise=paper"], out)
    # Resumed with the tracker: its rows are there (the tracker is not what a sweep is), so
    # it only merges and logs.
    before = (out / "results.parquet").read_bytes()
    sweep.run_sweep(
        [f"resume={out}", "tracker=mlflow", f"tracker.uri={uri}", "tracker.experiment=t"], out
    )
    assert (out / "results.parquet").read_bytes() == before
    parents, children = _runs(client, "t")
    assert len(parents) == 1 and len(children) == 2
    parent = parents[0]
    assert parent.info.status == "FINISHED"
    assert parent.data.params["axis.cluster_size"] == "0.5,0.7"
    assert parent.data.params["trials"] == "24" and parent.data.params["noise"] == "paper"
    assert parent.data.tags["run_dir"] == str(out.resolve())
    prov = yaml.safe_load((out / "provenance.yaml").read_text())
    assert parent.data.tags["mlflow.source.git.commit"] == str(prov["git_commit"])
    assert parent.data.tags["versions.jax"] == prov["versions"]["jax"]
    # The artifacts beside the database, not in the working directory.
    assert parent.info.artifact_uri.startswith((tmp_path / "artifacts").as_uri())
    names = {a.path for a in client.list_artifacts(parent.info.run_id)}
    assert {"config.yaml", "summary.csv", "sweep.yaml", "provenance.yaml"} <= names
    summary = pd.read_csv(out / "summary.csv")
    for child in children:
        assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id
        row = summary[np.isclose(summary["cluster_size"], float(child.data.params["cluster_size"]))]
        for col in ("success_rate", "success_lo", "tracking_rms_median_m", "rms_beta3_mean_rad"):
            assert child.data.metrics[col] == pytest.approx(float(row[col].iloc[0]), rel=1e-12)
        assert child.data.metrics["n"] == 24 and "n_excluded" in child.data.metrics
    # The same directory again (a resumed or re-merged sweep): the same parent and children.
    assert tracker.log_to_mlflow(out, uri, "t") == parent.info.run_id
    again, children_again = _runs(client, "t")
    assert len(again) == 1 and len(children_again) == 2


def test_a_store_that_cannot_be_written_is_one_line_and_a_finished_sweep(tmp_path, capsys):
    _client("sqlite://")  # MLflow there
    (tmp_path / "file").write_text("not a directory")
    uri = f"sqlite:///{tmp_path / 'file' / 'store.db'}"
    # The command line itself (python -m jaxnav.sweep): it returns, so it exits with 0.
    sweep.main(
        [
            *SMALL,
            "noise=paper",
            "tracker=mlflow",
            f"tracker.uri={uri}",
            f"hydra.run.dir={tmp_path / 'run'}",
        ]
    )
    out, err = capsys.readouterr()
    assert (tmp_path / "run" / "results.parquet").is_file()
    assert out.strip().endswith("summary.csv")
    said = [line for line in err.splitlines() if "tracker" in line]
    assert len(said) == 1 and said[0].startswith(f"jaxnav.tracker: {tmp_path / 'run'} not logged")
    assert "the run directory holds all of it" in said[0]


def test_a_server_that_does_not_answer_is_one_line_after_a_few_retries(root, tmp_path, capsys):
    """No server at ``tracker.uri``: MLflow's client would retry for minutes; the tracker
    bounds its retries (``tracker.HTTP_LIMITS``, restored afterwards), says so in one line
    and returns."""
    import os

    _client("sqlite://")  # MLflow there
    run = tmp_path / "a"
    shutil.copytree(root / "day1" / "a", run)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    cfg["tracker"] = {"kind": "mlflow", "uri": "http://127.0.0.1:9", "experiment": "x"}
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert tracker.log_run(run) is None
    said = capsys.readouterr().err.strip().splitlines()
    assert len(said) == 1 and said[0].startswith(f"jaxnav.tracker: {run} not logged to http")
    assert not set(tracker.HTTP_LIMITS) & set(os.environ)


def test_a_tracker_setting_is_how_a_run_is_kept_not_what_it_computes(tmp_path):
    with pytest.raises(ConfigError, match="tracker takes one value"):
        sweep.run_sweep([*SMALL, "tracker=none,mlflow"], tmp_path / "x")
    with pytest.raises(ConfigError, match="tracker.kind=wandb"):
        sweep.run_sweep([*SMALL, "tracker.kind=wandb"], tmp_path / "y")
