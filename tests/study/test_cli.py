"""The command line: listing, rendering, bad input (one line, exit 2), reproduce end to end."""

import json
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from ppl_imitation.study import cli
from ppl_imitation.study.experiments import EXPERIMENTS


def _cli(*args):
    """Run the installed console script's module in a subprocess (as a user would)."""
    return subprocess.run(
        [sys.executable, "-m", "ppl_imitation.study.cli", *args],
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


def test_list_columns_align(capsys):
    """In each section of `list` the second column starts at one place, past the longest name
    (the experiments' domain and horizon columns too)."""
    assert cli.main(["list"]) == 0
    sections, lines = [], capsys.readouterr().out.splitlines()
    for line in lines:
        if line.startswith("  "):
            sections[-1].append(line)
        else:
            sections.append([])
    assert len([s for s in sections if s]) == 4  # experiments, agents, ε, settings
    for section in sections:
        starts = {re.match(r"  \S*\s+", line).end() for line in section}
        assert len(starts) <= 1, section
        names = [line.split()[0] for line in section if not line.startswith("   ")]
        assert all(start > 2 + max(map(len, names)) for start in starts)
    experiments = [line for line in sections[0] if " domain " in line]
    assert len(experiments) == len(EXPERIMENTS)
    for column in (" domain ", " default "):
        assert len({line.index(column) for line in experiments}) == 1


def _help(capsys, *command):
    assert cli.main([*command, "--help"]) == 0
    return capsys.readouterr().out


def test_help_describes_every_argument_and_the_defaults_of_out(capsys):
    """Every argument of every command has a help text, and `--out` shows its default."""
    parser = cli._parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for name, command in commands.items():
        for action in command._actions:
            assert action.help, f"{name} {action.dest}"
        if any(a.dest == "out" for a in command._actions):
            assert "(default results)" in " ".join(_help(capsys, name).split()), name
    assert "experiment id" in _help(capsys, "tune")
    assert "base seed" in _help(capsys, "tune")
    assert "grid domain" in _help(capsys, "render")


def test_render_flagworld_shows_the_map(capsys):
    assert cli.main(["render", "flagworld"]) == 0
    out = capsys.readouterr().out
    assert "#" in out and "S" in out and "G" in out


def _check_outputs(result, folder, experiment, agent_names):
    assert result.returncode == 0, result.stderr
    with xr.open_dataset(folder / "results.nc", engine="h5netcdf") as ds:
        assert dict(ds.sizes) == {
            "agent": len(agent_names),
            "run": experiment.testing.runs,
            "step": experiment.testing.steps,
        }
        assert list(ds["agent"].values) == list(agent_names)
        assert ds.attrs["experiment"] == experiment.name
    assert (folder / "curves.png").stat().st_size > 10_000
    summary = (folder / "summary.txt").read_text()
    assert all(agent in summary for agent in agent_names)
    assert "Oracle" in result.stdout  # the summary is printed


def test_reproduce_flagworld_testing_preset_with_every_agent(tmp_path):
    experiment = EXPERIMENTS["flagworld"]
    result = _cli("reproduce", "flagworld", "--testing", "--out", str(tmp_path))
    _check_outputs(result, tmp_path / "flagworld", experiment, experiment.agents)


# Every experiment with two agents (one Bayesian imitator) keeps the default suite fast;
# the slow variant runs every agent on every experiment. The ablations are tested through
# one of them (their agents are variants, below).
@pytest.mark.parametrize(
    "name", [n for n in EXPERIMENTS if n != "flagworld" and "ablation" not in n]
)
def test_reproduce_testing_preset_writes_all_outputs(name, tmp_path):
    names = ("Oracle", "BEBI")
    result = _cli("reproduce", name, "--testing", "--agents", *names, "--out", str(tmp_path))
    _check_outputs(result, tmp_path / name, EXPERIMENTS[name], names)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_reproduce_testing_preset_with_every_agent(name, tmp_path):
    experiment = EXPERIMENTS[name]
    result = _cli("reproduce", name, "--testing", "--out", str(tmp_path))
    _check_outputs(result, tmp_path / name, experiment, experiment.agents)


def _git_status():
    return subprocess.run(
        ["git", "status", "--porcelain"], capture_output=True, text=True, check=True
    ).stdout


def test_tune_testing_preset_picks_the_best_epsilon_and_changes_no_tracked_file(
    monkeypatch, capsys, tmp_path
):
    """`tune --testing` end to end: one choice per ε-greedy agent, from the grid, the
    argmax of the scores it prints, written to its output file; `git status` unchanged."""
    from ppl_imitation.study import experiments

    monkeypatch.setenv("PPL_IMITATION_CACHE", "")  # keep the test session's compile cache
    before, status = experiments.TUNED_EPSILONS_PATH.read_bytes(), _git_status()
    args = ["tune", "loop", "--testing", "--agents", "EGPS", "EGNBI", "--out", str(tmp_path)]
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert experiments.TUNED_EPSILONS_PATH.read_bytes() == before
    assert _git_status() == status
    written = json.loads((tmp_path / "loop" / "tuned_epsilons.json").read_text())
    for name in ("EGPS", "EGNBI"):
        line = next(x for x in out.splitlines() if x.startswith(f"{name}: ε = "))
        chosen = float(line.split("ε = ")[1].split()[0])
        scores = dict(
            (float(e), float(v))
            for e, v in (pair.split(": ") for pair in line.split("step ")[1][:-1].split(", "))
        )
        assert set(scores) == set(experiments.EPSILON_GRID)
        assert scores[chosen] == max(scores.values())
        assert written["epsilons"]["loop"][name] == chosen
    assert "use-epsilons" in out  # the explicit step is printed
    assert written["testing"] is True  # which `use-epsilons` refuses unless forced


def test_tune_checks_every_argument_before_making_its_folder(tmp_path, capsys):
    assert cli.main(["tune", "chain", "--grid", "-1", "--out", str(tmp_path / "out")]) == 2
    assert "grid: expected distinct ε values" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_sigterm_stops_as_ctrl_c_does_with_status_143(tmp_path):
    """SIGTERM (what batch schedulers send) while an agent runs: one line saying what was
    kept, exit status 143 (128 + 15), and the finished agent kept for `--resume`."""
    process = subprocess.Popen(
        [sys.executable, "-m", "ppl_imitation.study.cli", "reproduce", "chain", "--testing"]
        + ["--out", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    part = tmp_path / "chain" / "parts" / "Oracle.nc"
    try:
        assert process.stdout.readline().startswith("chain: 7 agents")
        while not part.exists():  # the first agent is kept, the second is running
            assert process.poll() is None, process.stderr.read()
            time.sleep(0.05)
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 143, err
    err = err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ppl-imitation: interrupted during EGBS"), err
    assert f"kept Oracle in {part.parent}" in err[0] and "Traceback" not in out
    assert part.exists() and not (tmp_path / "chain" / "results.nc").exists()


def test_reproduce_runs_variants_with_their_settings(tmp_path):
    """Variant labels are agents of their experiment: `--agents` accepts them, their
    settings (the prior's strength is the agent's) are recorded, and other experiments reject
    them."""
    name, names = "nosouth-ablation-prior", ("Oracle", "BEBI-prior-10", "PSRL")
    result = _cli("reproduce", name, "--testing", "--agents", *names, "--out", str(tmp_path))
    _check_outputs(result, tmp_path / name, EXPERIMENTS[name], names)
    with xr.open_dataset(tmp_path / name / "results.nc", engine="h5netcdf") as ds:
        config = json.loads(ds.attrs["config"])
    assert config["agents"]["BEBI-prior-10"]["prior_strength"] == 10.0
    assert config["registry_agents"]["BEBI-prior-10"] == "BEBI"
    assert config["agents"]["PSRL"]["prior_strength"] == 1.0
    assert config["domain_params"] == {} and "learner_params" not in config
    assert cli.main(["reproduce", "nosouth", "--agents", "BEBI-prior-10"]) == 2


def test_reproduce_draws_where_the_none_weight_goes(tmp_path):
    name, names = "flagworld-diagonal", ("Oracle", "BEBI-none")
    result = _cli("reproduce", name, "--testing", "--agents", *names, "--out", str(tmp_path))
    _check_outputs(result, tmp_path / name, EXPERIMENTS[name], names)
    assert (tmp_path / name / "none_map_BEBI-none.png").stat().st_size > 10_000


def test_merge_of_agent_by_agent_runs_equals_one_run_with_all(tmp_path):
    """Paired seeds: running agents in separate processes and merging gives the same
    results as one reproduce with all of them."""
    names = ("Oracle", "EGPS", "BEBI")
    for folder, agents in (("all", names), ("a", names[:1]), ("b", names[1:])):
        result = _cli(
            "reproduce", "chain", "--testing", "--agents", *agents, "--out", str(tmp_path / folder)
        )
        assert result.returncode == 0, result.stderr
    parts = [str(tmp_path / f / "chain" / "results.nc") for f in ("b", "a")]  # out of order
    result = _cli("merge", *parts, "--out", str(tmp_path / "merged"))
    _check_outputs(result, tmp_path / "merged" / "chain", EXPERIMENTS["chain"], names)
    with (
        xr.open_dataset(tmp_path / "merged" / "chain" / "results.nc", engine="h5netcdf") as got,
        xr.open_dataset(tmp_path / "all" / "chain" / "results.nc", engine="h5netcdf") as want,
    ):
        np.testing.assert_array_equal(got["reward"].values, want["reward"].values)
        want_reward = want["reward"].values
        assert json.loads(got.attrs["config"]) == json.loads(want.attrs["config"])
    summary = (tmp_path / "merged" / "chain" / "summary.txt").read_text()
    assert summary == (tmp_path / "all" / "chain" / "summary.txt").read_text()
    result = _cli("merge", parts[0], parts[0], "--out", str(tmp_path / "twice"))
    assert result.returncode == 2 and "more than one dataset" in result.stderr
    result = _cli("merge", *parts, "--agents", "BEBI", "Oracle", "--out", str(tmp_path / "some"))
    with xr.open_dataset(tmp_path / "some" / "chain" / "results.nc", engine="h5netcdf") as got:
        assert list(got["agent"].values) == ["BEBI", "Oracle"]
        np.testing.assert_array_equal(
            got["reward"].values, want_reward[[names.index("BEBI"), names.index("Oracle")]]
        )
    result = _cli("merge", *parts, "--agents", "EGBS", "--out", str(tmp_path / "none"))
    assert result.returncode == 2 and "'EGBS'" in result.stderr
