"""ε tuning (`tuning.py`): the choice is the argmax of the scores, and `use-epsilons` merges it
into the table that runs read."""

import json

import pytest

from ppl_imitation.study import cli, experiments, reproduce, tuning
from ppl_imitation.study.experiments import EXPERIMENTS


def test_tune_choice_and_use_epsilons_update_the_table_agents_read(monkeypatch, tmp_path, capsys):
    """`tune` picks the argmax of the scores (recomputed here with `run_agent`); its output
    file, passed to `use-epsilons`, is merged into the table (other entries kept) and
    `experiments.resolve` then uses it."""
    table = tmp_path / "tuned_epsilons.json"
    table.write_text('{"epsilons": {"chain": {"EGBS": 0.05}}, "commands": {"chain": {}}}')
    monkeypatch.setattr(experiments, "TUNED_EPSILONS_PATH", table)
    experiment = EXPERIMENTS["loop"]
    quiet = reproduce.Progress(quiet=True)
    chosen = tuning.tune(
        experiment, runs=2, steps=60, agent_names=("EGBS",), seed=3, progress=quiet
    )
    scores = {
        e: reproduce.run_agent(
            experiments.resolve(experiment, "EGBS", {"epsilon": e}),
            experiments.tuning_key(3),
            runs=2,
            steps=60,
            progress=quiet,
        ).mean()
        for e in experiments.EPSILON_GRID
    }
    assert chosen == {"EGBS": max(scores, key=scores.get)}
    record = tmp_path / "record.json"
    record.write_text(
        json.dumps(tuning.tuning_record(experiment, chosen, runs=2, steps=60, seed=3))
    )
    assert experiments.tuned_epsilons() == {"chain": {"EGBS": 0.05}}  # not before use-epsilons
    # Untuned: an error naming the missing entry (no silent default), one line from the CLI.
    with pytest.raises(ValueError, match="no tuned ε of EGBS on 'loop' in tuned_epsilons.json"):
        experiments.resolve(experiment, "EGBS")
    out = tmp_path / "out"
    argv = ["reproduce", "loop", "--agents", "EGBS", "--testing", "--out", str(out)]
    assert cli.main(argv) == 2 and not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "epsilon: no tuned ε of EGBS on 'loop'" in err[0]
    assert cli.main(["use-epsilons", str(record)]) == 0
    assert experiments.tuned_epsilons() == {"chain": {"EGBS": 0.05}, "loop": chosen}
    assert experiments.resolve(experiment, "EGBS").given == {"epsilon": chosen["EGBS"]}
    command = json.loads(table.read_text())["commands"]["loop"]["EGBS"]
    assert command == "ppl-imitation tune loop --agents EGBS --runs 2 --steps 60 --seed 3"
    record.write_text('{"epsilons": {"loop": {"BE": 0.1}}, "commands": {"loop": {"BE": ""}}}')
    assert cli.main(["use-epsilons", str(record)]) == 2
    assert cli.main(["use-epsilons", str(tmp_path / "missing.json")]) == 2
    assert experiments.tuned_epsilons() == {"chain": {"EGBS": 0.05}, "loop": chosen}


def test_tune_grid_from_0_and_the_settings_table(monkeypatch, tmp_path):
    """A grid other than the protocol's is recorded in the command and is installed into the
    `epsilon-from-0` setting's own table only (ε = 0 is not on the protocol's grid)."""
    for bad in ([], [0.1, 0.1], [-0.1, 0.2], [1.5]):
        try:
            tuning.check_grid(bad)
        except ValueError as error:
            assert str(error).startswith("grid: expected distinct ε values in [0, 1]")
        else:
            raise AssertionError(f"accepted {bad}")
    shipped, own = tmp_path / "shipped.json", tmp_path / "from_0.json"
    monkeypatch.setattr(experiments, "TUNED_EPSILONS_PATH", shipped)
    setting = experiments.SETTINGS["epsilon-from-0"]._replace(epsilons=own)
    monkeypatch.setitem(experiments.SETTINGS, "epsilon-from-0", setting)
    record = tuning.tuning_record(
        EXPERIMENTS["loop"], {"EGBS": 0.0}, runs=10, steps=2000, seed=0,
        grid=experiments.EPSILON_GRID_FROM_0,
    )  # fmt: skip
    assert record["commands"]["loop"]["EGBS"].endswith(
        "--seed 0 --grid 0 0.005 0.01 0.02 0.05 0.1 0.2"
    )
    path = tmp_path / "record.json"
    path.write_text(json.dumps(record))
    assert cli.main(["use-epsilons", str(path)]) == 2  # 0 is not on the protocol's grid
    assert not shipped.exists()
    assert cli.main(["use-epsilons", str(path), "--setting", "epsilon-from-0"]) == 0
    assert experiments.tuned_epsilons(own) == {"loop": {"EGBS": 0.0}} and not shipped.exists()
    assert cli.main(["use-epsilons", str(path), "--setting", "prior-0.1"]) == 2


def test_use_epsilons_refuses_a_testing_tuning_unless_forced(monkeypatch, tmp_path, capsys):
    """A tuning with the testing preset (4 runs x 400 steps) is one line and exit 2, the
    table unchanged; with `--force` it is adopted, with a warning line."""
    table = tmp_path / "tuned_epsilons.json"
    monkeypatch.setattr(experiments, "TUNED_EPSILONS_PATH", table)
    record = tuning.tuning_record(
        EXPERIMENTS["loop"], {"EGBS": 0.05}, runs=4, steps=400, seed=0, testing=True
    )
    path = tmp_path / "record.json"
    path.write_text(json.dumps(record))
    assert cli.main(["use-epsilons", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ppl-imitation: error: epsilons: ")
    assert "testing preset" in err[0] and "--force" in err[0] and not table.exists()
    assert cli.main(["use-epsilons", str(path), "--force"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ppl-imitation: warning: ")
    assert "testing preset" in err[0]
    assert experiments.tuned_epsilons() == {"loop": {"EGBS": 0.05}}
