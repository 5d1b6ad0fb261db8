"""Results: the dataset and the summary, against plain computations."""

import json

import numpy as np
import pytest

from ppl_imitation.study import results
from tests.study.test_sensitivity import _dataset as _setting_results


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


def test_combined_summary_has_one_row_per_experiment_and_agent(tmp_path):
    first = _dataset({"Oracle": np.ones((4, 300)), "L": np.zeros((4, 300))})
    second = results.make_dataset(
        {"Oracle": np.ones((2, 300)), "BEBI-prior-10": np.full((2, 300), 0.5)},
        experiment="other",
        domain="chain",
        seed=0,
        config={},
    )
    lines = results.format_combined([first, second]).splitlines()
    assert lines[0].startswith("experiment") and "agent" in lines[0]
    assert len(lines) == 2 + 4
    assert lines[2].startswith("toy (4x300)") and lines[5].startswith("other (2x300)")
    # Final window 0.5 x 200; total 0.5 x 300; never 90% of the Oracle's 200.
    assert lines[5].split()[2:] == ["BEBI-prior-10", "100.00", "±", "0.00", "150.0", "never"]
    for path, ds in ((tmp_path / "a.nc", first), (tmp_path / "b.nc", second)):
        ds.to_netcdf(path, engine="h5netcdf")
    from ppl_imitation.study import cli

    assert cli.main(["summarize", str(tmp_path / "a.nc"), str(tmp_path / "b.nc")]) == 0
    assert cli.main(["summarize", str(tmp_path / "missing.nc")]) == 2


def test_merge_joins_agents_and_their_settings():
    rng = np.random.default_rng(2)
    a, b, c = (rng.random((4, 300)) for _ in range(3))

    def config(names):
        return {"runs": 4, "agents": {n: {"epsilon": 0.1} for n in names}}

    def part(rewards):
        return results.make_dataset(
            rewards, experiment="toy", domain="chain", seed=3, config=config(rewards)
        )

    merged = results.merge([part({"Oracle": a}), part({"EGPS": b, "BE": c})])
    whole = part({"Oracle": a, "EGPS": b, "BE": c})
    assert list(merged["agent"].values) == ["Oracle", "EGPS", "BE"]
    np.testing.assert_array_equal(merged["reward"].values, whole["reward"].values)
    np.testing.assert_array_equal(merged["windowed"].values, whole["windowed"].values)
    assert json.loads(merged.attrs["config"]) == config(["Oracle", "EGPS", "BE"])
    assert merged.attrs["seed"] == 3 and merged.attrs["experiment"] == "toy"
    some = results.select(merged, ["BE", "Oracle"])
    np.testing.assert_array_equal(some["reward"].values, np.stack([c, a]).astype(np.float32))
    assert json.loads(some.attrs["config"]) == config(["BE", "Oracle"])
    with pytest.raises(ValueError, match="agents: \\['EGBS'\\] not in the results"):
        results.select(merged, ["EGBS"])


@pytest.mark.parametrize(
    "change, match",
    [
        ({"seed": 4}, "seed differs"),
        ({"experiment": "other"}, "experiment differs"),
        ({"runs": 5}, r"do not make runs 0-3 \(extra: 4\)"),
        ({"agent": "Oracle"}, "more than one dataset"),
        ({"config": {"runs": 5}}, "config 'runs' differs"),
    ],
)
def test_merge_refuses_results_that_do_not_belong_together(change, match):
    rng = np.random.default_rng(3)
    first = _dataset({"Oracle": rng.random((4, 300))})
    second = results.make_dataset(
        {change.get("agent", "BE"): rng.random((change.get("runs", 4), 300))},
        experiment=change.get("experiment", "toy"),
        domain="chain",
        seed=change.get("seed", 3),
        config=change.get("config", {"runs": 4}),
    )
    with pytest.raises(ValueError, match=match):
        results.merge([first, second])
    with pytest.raises(ValueError, match="at least two"):
        results.merge([first])


def test_results_describe_themselves(tmp_path):
    """Units and long names, the provenance (UTC time, command, commit) and compression."""
    import datetime
    import subprocess

    import h5py

    ds = _dataset({"Oracle": np.ones((4, 300))})
    for name in ("reward", "windowed"):
        assert {"long_name", "units", "description"} <= set(ds[name].attrs)
    assert "200" in ds["windowed"].attrs["long_name"]
    created = datetime.datetime.fromisoformat(ds.attrs["created"])
    assert created.utcoffset() == datetime.timedelta(0)
    assert abs(datetime.datetime.now(datetime.UTC) - created) < datetime.timedelta(minutes=5)
    assert ds.attrs["command"].startswith("ppl-imitation")
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:
        assert ds.attrs["commit"].startswith(head.stdout.strip())
    path = tmp_path / "r.nc"
    results.save(ds, path)
    with h5py.File(path) as f:
        assert f["reward"].compression == "gzip" and f["windowed"].compression == "gzip"
    back = results.load(path)
    assert back["reward"].attrs["units"] == "reward"
    assert back.attrs["commit"] == ds.attrs["commit"]


def test_summary_csv_holds_the_table_values():
    import csv
    import io

    rng = np.random.default_rng(4)
    ds = _dataset({"Oracle": np.ones((4, 300)), "L": rng.random((4, 300))})
    rows = list(csv.DictReader(io.StringIO(results.format_csv([ds]))))
    assert list(rows[0]) == list(results.SUMMARY_COLUMNS)
    final = ds["windowed"].values[:, :, -1]
    for row, agent in zip(rows, ("Oracle", "L"), strict=True):
        i = ["Oracle", "L"].index(agent)
        assert row["agent"] == agent and row["experiment"] == "toy"
        assert (int(row["runs"]), int(row["steps"])) == (4, 300)
        assert float(row["final_mean"]) == pytest.approx(final[i].mean())
        half = 1.959964 * final[i].std(ddof=1) / 2
        assert float(row["final_ci95"]) == pytest.approx(half, rel=1e-5, abs=1e-9)
        assert float(row["total_reward"]) == pytest.approx(ds["reward"].values[i].sum(-1).mean())
    assert rows[0]["step_to_90_oracle"] == "179" and rows[1]["step_to_90_oracle"] == "never"


def test_one_run_and_no_oracle_say_what_cannot_be_told():
    import csv

    one = _dataset({"Oracle": np.ones((1, 300))})
    table = results.format_summary(results.summarize(one))
    assert "nan" not in table and "n/a" in table
    assert next(csv.DictReader(results.format_csv([one]).splitlines()))["final_ci95"] == ""
    rows = results.summarize(_dataset({"BE": np.ones((4, 300))}))
    assert rows[0].steps_to_90 is None and not rows[0].has_reference
    assert "n/a (no Oracle)" in results.format_summary(rows)
    assert "never" not in results.format_summary(rows)


def _slice(agent, runs, total=4, rewards=None):
    runs = np.asarray(runs)
    return results.make_dataset(
        {agent: rewards[runs] if rewards is not None else np.ones((len(runs), 300))},
        experiment="toy",
        domain="chain",
        seed=3,
        config={"runs": total},
        runs=runs,
    )


def test_merge_joins_run_slices_in_run_order_and_refuses_overlaps_and_gaps():
    rng = np.random.default_rng(5)
    a, b = rng.random((4, 300)), rng.random((4, 300))
    parts = [_slice("B", [2, 3], rewards=b), _slice("A", [0, 1], rewards=a),
             _slice("A", [2, 3], rewards=a), _slice("B", [0, 1], rewards=b)]  # fmt: skip
    merged = results.merge(parts)
    whole = _dataset({"B": b, "A": a})
    assert list(merged["agent"].values) == ["B", "A"] and list(merged["run"].values) == [0, 1, 2, 3]
    np.testing.assert_array_equal(merged["reward"].values, whole["reward"].values)
    np.testing.assert_array_equal(merged["windowed"].values, whole["windowed"].values)
    with pytest.raises(ValueError, match="runs 1 of A appear in more than one dataset"):
        results.merge([_slice("A", [0, 1]), _slice("A", [1, 2, 3])])
    with pytest.raises(ValueError, match="runs of A do not make runs 0-3 \\(missing: 2\\)"):
        results.merge([_slice("A", [0, 1]), _slice("A", [3])])
    # One slice's agents: the same runs, not all of them.
    both = results.merge([_slice("A", [2, 3]), _slice("B", [2, 3])], whole=False)
    assert list(both["run"].values) == [2, 3]
    with pytest.raises(ValueError, match="missing: 2"):
        results.merge([_slice("A", [2, 3]), _slice("B", [3])], whole=False)


def test_merge_messages_show_plain_values(tmp_path):
    for seed in (0, 1):
        ds = results.make_dataset(
            {f"A{seed}": np.ones((2, 300))}, experiment="toy", domain="chain", seed=seed, config={}
        )
        results.save(ds, tmp_path / f"{seed}.nc")
    loaded = [results.load(tmp_path / f"{seed}.nc") for seed in (0, 1)]
    with pytest.raises(ValueError) as error:
        results.merge(loaded)
    assert str(error.value) == "datasets: seed differs (0 vs 1)"


def test_windowed_sums_the_last_window_steps():
    rewards = np.array([[1.0, 0.0, 2.0, 3.0, 0.0, 1.0]])
    np.testing.assert_array_equal(results.windowed(rewards, 3), [[1.0, 1.0, 3.0, 5.0, 5.0, 4.0]])
    np.testing.assert_array_equal(results.windowed(rewards, 10), np.cumsum(rewards, axis=1))
    many = np.random.default_rng(0).integers(0, 3, (2, 3, 500)).astype(float)
    expected = [[np.convolve(row, np.ones(200))[:500] for row in run] for run in many]
    np.testing.assert_array_equal(results.windowed(many), expected)


def test_merge_refuses_results_of_different_settings():
    base = _setting_results({"BE": 1.0})
    other = _setting_results({"BEBI": 1.0}, setting="prior-0.1")
    with pytest.raises(ValueError, match="config 'setting' differs"):
        results.merge([base, other])
