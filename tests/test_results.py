"""Results: the dataset and the summary, against plain computations."""

import json

import numpy as np
import pytest

from ppl_imitation import results


def _dataset(rewards):
    return results.make_dataset(
        rewards, experiment="toy", domain="chain", seed=3, config={"runs": 4}
    )


def test_dataset_layout_and_attributes(tmp_path):
    rng = np.random.default_rng(1)
    ds = _dataset({"Oracle": rng.random((4, 300)), "EGPS": rng.random((4, 300))})
    assert ds["reward"].dims == ("agent", "run", "step")
    assert list(ds["agent"].values) == ["Oracle", "EGPS"]
    assert json.loads(ds.attrs["config"]) == {"runs": 4}
    assert "jax" in json.loads(ds.attrs["versions"])
    path = tmp_path / "r.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as back:
        np.testing.assert_array_equal(back["reward"].values, ds["reward"].values)


def test_summary_matches_hand_computation():
    steps, runs = 400, 4
    oracle = np.ones((runs, steps))
    learner = np.zeros((runs, steps))
    learner[:, 250:] = 1.0  # windowed reaches 180 (90% of 200) at step 250 + 179
    learner[0, -1] = 0.0  # one run slightly worse at the end
    rows = {r.agent: r for r in results.summarize(_dataset({"Oracle": oracle, "L": learner}))}
    assert rows["Oracle"].final_mean == pytest.approx(200.0)
    assert rows["Oracle"].final_ci == pytest.approx(0.0)
    assert rows["Oracle"].steps_to_90 == 179
    final = np.array([149.0, 150.0, 150.0, 150.0])
    assert rows["L"].final_mean == pytest.approx(final.mean())
    assert rows["L"].final_ci == pytest.approx(1.959964 * final.std(ddof=1) / 2, rel=1e-5)
    assert rows["L"].auc == pytest.approx(learner.sum(-1).mean())
    assert rows["L"].steps_to_90 is None  # never reaches 180
    assert "never" in results.format_summary(list(rows.values()))
