"""The command line: listing, rendering, bad input (one line, exit 2), reproduce end to end."""

import subprocess
import sys

import pytest
import xarray as xr

from ppl_imitation import cli
from ppl_imitation.experiments import EXPERIMENTS


def _cli(*args):
    """Run the installed console script's module in a subprocess (as a user would)."""
    return subprocess.run(
        [sys.executable, "-m", "ppl_imitation.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.parametrize(
    "args, expected",
    [
        (["reproduce", "nowhere"], "flagworld"),
        (["reproduce", "flagworld", "--agents", "Nobody"], "BEBI"),
        (["render", "atlantis"], "nosouth"),
        (["tune", "nowhere"], "chain"),
    ],
)
def test_bad_names_give_one_line_and_exit_2(args, expected, capsys):
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ppl-imitation: error:")
    assert expected in err[0]  # the valid choices are listed


def test_bad_values_exit_2():
    result = _cli("reproduce", "flagworld", "--runs", "0")
    assert result.returncode == 2
    assert "positive integer" in result.stderr
    assert "Traceback" not in result.stderr


def test_list_names_every_experiment(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for name in EXPERIMENTS:
        assert name in out


def test_render_flagworld_shows_the_map(capsys):
    assert cli.main(["render", "flagworld"]) == 0
    out = capsys.readouterr().out
    assert "#" in out and "S" in out and "G" in out


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_reproduce_testing_preset_writes_all_outputs(name, tmp_path):
    result = _cli("reproduce", name, "--testing", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    folder = tmp_path / name
    with xr.open_dataset(folder / "results.nc", engine="h5netcdf") as ds:
        experiment = EXPERIMENTS[name]
        assert dict(ds.sizes) == {
            "agent": len(experiment.agents),
            "run": experiment.testing.runs,
            "step": experiment.testing.steps,
        }
        assert ds.attrs["experiment"] == name
    assert (folder / "curves.png").stat().st_size > 10_000
    summary = (folder / "summary.txt").read_text()
    assert all(agent in summary for agent in experiment.agents)
    assert "Oracle" in result.stdout  # the summary is printed
