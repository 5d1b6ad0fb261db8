"""ε tuning (`tuning.py`): the choice is the argmax of the scores, and `use-epsilons` merges it
into the table that runs read."""

import json

from ppl_imitation import cli, experiments, reproduce, tuning
from ppl_imitation.experiments import EXPERIMENTS


def test_tune_choice_and_use_epsilons_update_the_table_agents_read(monkeypatch, tmp_path):
    """`tune` picks the argmax of the scores (recomputed here with `run_agent`); its output
    file, passed to `use-epsilons`, is merged into the table (other entries kept) and
    `agent_settings` then uses it."""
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
            experiment,
            experiments.tuning_key(3),
            "EGBS",
            runs=2,
            steps=60,
            settings={"epsilon": e},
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
    assert cli.main(["use-epsilons", str(record)]) == 0
    assert experiments.tuned_epsilons() == {"chain": {"EGBS": 0.05}, "loop": chosen}
    assert experiments.agent_settings(experiment, "EGBS") == {"epsilon": chosen["EGBS"]}
    command = json.loads(table.read_text())["commands"]["loop"]["EGBS"]
    assert command == "ppl-imitation tune loop --agents EGBS --runs 2 --steps 60 --seed 3"
    record.write_text('{"epsilons": {"loop": {"BE": 0.1}}, "commands": {"loop": {"BE": ""}}}')
    assert cli.main(["use-epsilons", str(record)]) == 2
    assert cli.main(["use-epsilons", str(tmp_path / "missing.json")]) == 2
    assert experiments.tuned_epsilons() == {"chain": {"EGBS": 0.05}, "loop": chosen}
