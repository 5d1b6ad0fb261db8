"""The registry of the agents (`agents/__init__.py`): names, settings and their defaults, checks
of the settings."""

import pytest

from ppl_imitation.learning import agents, domains
from ppl_imitation.study import experiments


def test_registry_builds_every_agent_with_its_default_settings():
    learner = domains.make_domain("chain")
    # The registry's names, the paper's agents first and then the posterior-sampling ones,
    # in the order `list` shows them; the ε-greedy agents are those with an ε.
    assert agents.AGENT_NAMES == tuple(agents.AGENTS)
    named = experiments.PAPER_AGENTS + experiments.SAMPLING_AGENTS
    assert [name for name in agents.AGENT_NAMES if name in named] == list(named)
    assert agents.EPSILON_GREEDY_AGENTS == tuple(
        name for name in agents.AGENT_NAMES if "epsilon" in agents.default_settings(name)
    )
    assert agents.default_settings("EGBS") == {"epsilon": 0.1, "prior_strength": 1.0}
    assert agents.default_settings("EGPS") == {
        "epsilon": 0.1,
        "ps_backups": 10,
        "ps_threshold": 1e-3,
        "prior_strength": 1.0,
    }
    # every agent of the paper but the Oracle (which knows D) has a prior, its own
    assert [n for n in named if "prior_strength" not in agents.default_settings(n)] == ["Oracle"]
    egps = agents.make_agent("EGPS", learner, epsilon=0.05, ps_backups=3)
    assert egps.epsilon == 0.05 and egps.planner == agents.PrioritizedSweep(3, 1e-3)
    for name in agents.AGENT_NAMES:
        assert agents.make_agent(name, learner).name == name
        assert agents.describe_agent(name)


@pytest.mark.parametrize(
    "name, settings, message",
    [
        ("Nobody", {}, f"valid choices: {', '.join(agents.AGENT_NAMES)}$"),
        ("EGBS", {"ps_backups": 3}, "valid choices: epsilon, prior_strength$"),
        ("Oracle", {"prior_strength": 1.0}, "valid choices: none"),
        ("BE", {"prior_strength": 0.0}, "prior_strength must be a finite number > 0"),
        ("EGNBI", {"prior_strength": float("inf")}, "prior_strength must be a finite number"),
        ("PSRL", {"prior_strength": True}, "prior_strength must be a finite number"),
        ("Oracle", {"epsilon": 0.1}, "valid choices: none"),
        ("EGPS", {"epsilon": 1.5}, "epsilon must lie in [0, 1]"),
        ("EGPS", {"ps_backups": 2.5}, "ps_backups must be an integer"),
        ("EGPS", {"ps_threshold": -1.0}, "ps_threshold must be >= 0"),
    ],
)
def test_registry_rejects_bad_names_and_settings(name, settings, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[")):
        agents.make_agent(name, domains.make_domain("chain"), **settings)


@pytest.mark.parametrize(
    "name, settings, message",
    [
        ("BE", {"num_mdps": 0}, "num_mdps must be an integer >= 1"),
        ("BE", {"resample_every": 2.5}, "resample_every must be an integer >= 1"),
        ("BE", {"mentor_likelihood": "exact"}, "valid choices: num_mdps, resample_every"),
        ("BEBI", {"mentor_likelihood": "guess"}, "mentor_likelihood must be one of exact, sampled"),
        ("BEBI", {"num_likelihood_samples": 0}, "num_likelihood_samples must be an integer"),
        ("EGBI", {"coupled": "yes"}, "coupled must be True or False"),
        ("EGBI", {"epsilon": -0.1}, "epsilon must lie in"),
        ("EGNBI", {"confidence_z": -1.0}, "confidence_z must be >= 0"),
        ("EGNBI", {"num_mdps": 5}, "valid choices: epsilon, ps_backups, ps_threshold"),
    ],
)
def test_registry_rejects_bad_settings_of_the_bayesian_agents(name, settings, message):
    with pytest.raises(ValueError, match=message):
        agents.make_agent(name, domains.make_domain("chain"), **settings)


def test_registry_settings_reach_the_agents():
    chain = domains.make_domain("chain")
    bebi = agents.make_agent(
        "BEBI", chain, num_mdps=3, mentor_likelihood="exact", coupled=False, ps_backups=4
    )
    assert (bebi.num_mdps, bebi.planner.num_backups) == (3, 4)
    assert bebi.posterior == agents.DynamicsPosterior(
        num_mentors=1, mentor_likelihood="exact", num_likelihood_samples=10, coupled=False
    )
    assert agents.make_agent("BE", chain).posterior == agents.DynamicsPosterior()
    egbi = agents.make_agent("EGBI", chain, epsilon=0.05)
    assert egbi.epsilon == 0.05 and egbi.posterior.num_mentors == 1
    assert agents.make_agent("EGNBI", chain, confidence_z=1.0).confidence_z == 1.0
    for name in ("BE", "BEBI", "EGBI", "EGNBI"):
        assert agents.make_agent(name, chain).name == name
