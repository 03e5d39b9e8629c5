"""``python -m analysis.calibration_docs``'s choice of the model to ship."""

import pandas as pd

from jaxnav.analysis import calibration_docs as cd


def _models(**held):
    return pd.DataFrame({"model": list(held), "held out in all (of 20)": list(held.values())})


def test_a_candidate_replaces_the_shipped_model_only_when_better_held_out():
    assert cd.best_model(_models(shipped=13, mixed=15, mixed_formation=14)) == "mixed"
    assert cd.best_model(_models(shipped=13, mixed=13, mixed_formation=12)) == "shipped"
    assert cd.best_model(_models(shipped=13, mixed=9, mixed_formation=11)) == "shipped"


def test_each_model_fits_its_own_keys_on_its_own_base():
    shipped = cd.fit_argv(48)
    assert shipped[0] == f"params=[{','.join(cd.FIT)}]"
    assert not any(a.startswith("calibrate.base=") for a in shipped)
    argv = cd.fit_argv(16, "exp2", "mixed_formation")
    assert argv[0] == f"params=[{','.join(cd.FIT + cd.MIXED)}]"
    assert "calibrate.base=[noise=paper,robot.saturation=formation]" in argv
    assert "holdout=exp2" in argv and "calibrate.generations=16" in argv
