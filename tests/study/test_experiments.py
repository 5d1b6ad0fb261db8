"""The registries of experiments and settings (`ppl_imitation.study.experiments`): every experiment
names registered domains and agents (or its own variants) that build with their settings and
mentors the learner can watch; every setting is run on registered experiments and changes
registered agents, and `under_setting` turns an experiment into the run under it, changing
only the agents and parameters the setting names.

The registry checks take their entries from `EXPERIMENTS` and `SETTINGS`, so a new entry is
checked without a line here (`tests/test_extending.py` adds one through the registry alone).
"""

import json

import numpy as np
import pytest

from ppl_imitation.learning import agents
from ppl_imitation.learning.agents import AGENT_NAMES
from ppl_imitation.learning.domains import DOMAIN_NAMES, check_mentor
from ppl_imitation.study import experiments, reproduce
from ppl_imitation.study.experiments import EXPERIMENTS, SETTINGS, get_setting, under_setting


@pytest.mark.parametrize("experiment", EXPERIMENTS.values(), ids=list(EXPERIMENTS))
def test_every_experiment_builds_its_agents_domains_and_mentors(experiment):
    """Its id is its key; its learner and mentor domains are registered; its agents are
    registry agents or its own variants (each of a registry agent, under a label no registry
    agent has), once each; its settings are for agents it can run; its presets are positive,
    the testing one no larger than the default; every agent builds with its settings (tuned ε
    included) on the learner of its domain parameters, and every mentor can be watched."""
    assert EXPERIMENTS[experiment.name] is experiment
    assert experiment.domain in DOMAIN_NAMES
    mentors = experiments.mentor_domains(experiment)
    assert mentors and set(mentors) <= set(DOMAIN_NAMES)
    reproduce.check_agents(experiment.agents, experiment)  # known, and none twice
    for label, variant in experiment.variants.items():
        assert label not in AGENT_NAMES and variant.agent in AGENT_NAMES, label
    assert set(experiment.settings) <= set(AGENT_NAMES) | set(experiment.variants)
    assert experiment.default.runs >= 1 and experiment.default.steps >= 1
    assert 1 <= experiment.testing.runs <= experiment.default.runs
    assert 1 <= experiment.testing.steps <= experiment.default.steps
    for label in experiment.agents:
        resolved = experiments.resolve(experiment, label)
        agent, learner, mentor_domains = resolved.build()
        assert agent.name == resolved.agent == experiments.registry_agent(experiment, label)
        assert learner.name == experiment.domain
        assert [m.name for m in mentor_domains] == list(mentors)
        for mentor in mentor_domains:
            check_mentor(learner, mentor)


@pytest.mark.parametrize("setting", SETTINGS.values(), ids=list(SETTINGS))
def test_every_setting_is_run_on_registered_experiments_with_registered_agents(setting):
    """Its id is its key; it is run on registered experiments, runs agents it changes, and
    changes registry agents only; on each of its experiments `under_setting` runs its agents,
    records its name, and every agent builds with its settings and domain parameters."""
    assert SETTINGS[setting.name] is setting and setting.choice
    assert setting.experiments and set(setting.experiments) <= set(EXPERIMENTS)
    assert setting.agents and set(setting.agents) <= set(setting.changes) <= set(AGENT_NAMES)
    assert len(set(setting.agents)) == len(setting.agents)
    for name in setting.experiments:
        under = under_setting(EXPERIMENTS[name], setting.name)
        assert (under.agents, under.setting) == (setting.agents, setting.name)
        assert reproduce.experiment_id(under) == f"{name}@{setting.name}"
        for label in under.agents:
            resolved = experiments.resolve(under, label)
            assert resolved.settings.items() >= setting.settings.items(), label
            agent, learner, _ = resolved.build()
            assert agent.name == label and learner.name == EXPERIMENTS[name].domain


def test_a_setting_changes_only_its_agents_and_parameters():
    flagworld = EXPERIMENTS["flagworld"]
    prior = under_setting(flagworld, "prior-0.1")
    assert prior.agents == ("EGBS", "EGPS", "BE", "BEBI", "EGBI", "EGNBI")  # not the Oracle
    assert prior.setting == "prior-0.1" and reproduce.experiment_id(prior) == "flagworld@prior-0.1"
    # The prior is the agent's: it changes every agent with a prior (PSRL and PSBI too), by
    # their settings, and leaves the domains alone.
    assert get_setting("prior-0.1").changes == tuple(
        a for a in AGENT_NAMES if "prior_strength" in agents.default_settings(a)
    )
    assert {"PSRL", "PSBI"} < set(get_setting("prior-0.1").changes)
    be, learner, (mentor,) = experiments.resolve(prior, "BE").build()
    assert be.posterior.prior_strength == 0.1 and prior.domain_params == {}
    _, default, _ = experiments.resolve(flagworld, "BE").build()
    np.testing.assert_array_equal(learner.prior, default.prior)
    assert get_setting("redraw-1").changes == ("PSRL", "PSBI")  # not BE's resample_every
    assert get_setting("reward-on-arrival").changes == AGENT_NAMES
    epsilon = under_setting(flagworld, "epsilon-0.1")
    assert experiments.resolve(epsilon, "EGBI").given == {"epsilon": 0.1}
    tuned = experiments.tuned_epsilons()["flagworld"]["EGBI"]
    assert experiments.resolve(flagworld, "EGBI").given == {"epsilon": tuned}
    # The reward on arrival is the learner's and the mentor's (the mentor's moves must be
    # moves between the learner's slots).
    arrival = under_setting(flagworld, "reward-on-arrival")
    _, learner, (mentor,) = experiments.resolve(arrival, "Oracle").build()
    np.testing.assert_array_equal(learner.succ, mentor.succ)
    assert not np.array_equal(learner.succ, default.succ)
    redraw = under_setting(flagworld, "redraw-1")
    assert redraw.agents == ("PSRL", "PSBI")
    assert experiments.resolve(redraw, "PSBI").settings["resample_every"] == 1
    resolved = [experiments.resolve(redraw, a) for a in redraw.agents]
    config = reproduce.experiment_config(redraw, resolved, runs=2, steps=10)
    assert config["setting"] == "redraw-1" and config["agents"]["PSRL"]["resample_every"] == 1


def test_a_label_resolves_to_its_settings_and_where_each_came_from():
    """Registry defaults, then the variant's, the experiment's, the caller's and the tuned ε,
    each recorded with its source; the learner's and the mentors' domain parameters the
    experiment's (a variant's prior strength is a setting)."""
    two = EXPERIMENTS["flagworld-two-mentors"]
    one = experiments.resolve(two, "BEBI-1-mentor")
    assert (one.agent, one.label, one.experiment) == ("BEBI", "BEBI-1-mentor", two.name)
    assert one.settings == agents.default_settings("BEBI") | {"num_mentors": 1,
        "mentor_likelihood": "exact"}  # fmt: skip
    assert one.sources["num_mentors"] == "variant" and one.sources["num_mdps"] == "registry"
    assert one.given == {"num_mentors": 1, "mentor_likelihood": "exact"}
    assert one.mentors == ("flagworld", "flagworld-moved-goal")
    given = experiments.resolve(two, "BEBI-1-mentor", {"num_mdps": 3})
    assert given.settings["num_mdps"] == 3 and given.sources["num_mdps"] == "given"
    egbi = experiments.resolve(EXPERIMENTS["flagworld"], "EGBI")
    assert egbi.sources["epsilon"] == "tuned"
    assert egbi.settings["epsilon"] == experiments.tuned_epsilons()["flagworld"]["EGBI"]
    ablation = EXPERIMENTS["flagworld-ablation-prior"]
    variant = experiments.resolve(ablation, "BE-prior-0.1")
    assert variant.settings["prior_strength"] == 0.1 and variant.domain_params == {}
    assert variant.sources["prior_strength"] == "variant"
    arrival = under_setting(EXPERIMENTS["flagworld"], "reward-on-arrival")
    be = experiments.resolve(arrival, "BE")
    assert be.domain_params == arrival.domain_params == {"reward_on_arrival": True}
    prior = experiments.resolve(under_setting(EXPERIMENTS["flagworld"], "prior-0.1"), "EGNBI")
    assert prior.settings["prior_strength"] == 0.1 and prior.sources["prior_strength"] == (
        "experiment"
    )
    with pytest.raises(ValueError, match="unknown setting 'nope' for agent 'BE'"):
        experiments.resolve(EXPERIMENTS["flagworld"], "BE", {"nope": 1}).build()


def test_epsilon_from_0_reads_its_own_table(monkeypatch, tmp_path):
    table = tmp_path / "from_0.json"
    chosen = {"EGBS": 0.0, "EGPS": 0.005, "EGBI": 0.01, "EGNBI": 0.2}
    table.write_text(json.dumps({"epsilons": {"loop": chosen, "chain": {"EGBS": 0.0}}}))
    monkeypatch.setitem(SETTINGS, "epsilon-from-0", SETTINGS["epsilon-from-0"]._replace(
        epsilons=table))  # fmt: skip
    loop = under_setting(EXPERIMENTS["loop"], "epsilon-from-0")
    assert {a: experiments.resolve(loop, a).settings["epsilon"] for a in chosen} == chosen
    with pytest.raises(ValueError, match="has no ε of EGPS, EGBI, EGNBI on 'chain'"):
        under_setting(EXPERIMENTS["chain"], "epsilon-from-0")


def test_setting_errors():
    with pytest.raises(ValueError, match="setting: unknown name 'prior'; expected one of"):
        under_setting(EXPERIMENTS["loop"], "prior")
    with pytest.raises(ValueError, match="'redraw-1' is run on flagworld, tutoring, not on"):
        under_setting(EXPERIMENTS["loop"], "redraw-1")
    twice = under_setting(EXPERIMENTS["flagworld"], "prior-0.1")
    with pytest.raises(ValueError, match="setting"):
        under_setting(twice, "epsilon-0.1")
