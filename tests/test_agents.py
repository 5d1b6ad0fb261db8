"""Agents: lockstep with the NumPy reference, action choice, the registry."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ppl_imitation import agents, domains, harness
from ppl_imitation.agents.base import TIE_RTOL
from tests import reference_agents

LOCKSTEP_STEPS = 300


def _values(state) -> np.ndarray:
    return np.asarray(state.values if isinstance(state, agents.OracleState) else state.sweep.values)


@pytest.mark.parametrize("domain_name", ["chain", "loop", "flagworld"])
@pytest.mark.parametrize("agent_name", ["Oracle", "EGBS", "EGPS"])
def test_agent_matches_numpy_reference_in_lockstep(domain_name, agent_name):
    learner = domains.make_domain(domain_name)
    mentor = domains.make_domain(domains.mentor_domain(domain_name))
    agent = agents.make_agent(agent_name, learner)
    key = jax.random.key(0)
    carry, trajectory = harness.rollout(key, agent, learner, mentor, LOCKSTEP_STEPS)
    ref = reference_agents.run_reference(key, agent, learner, mentor, num_steps=LOCKSTEP_STEPS)

    np.testing.assert_array_equal(trajectory.obs.s, ref.s)
    np.testing.assert_array_equal(trajectory.obs.a, ref.a)
    np.testing.assert_array_equal(trajectory.obs.slot, ref.slot)
    np.testing.assert_array_equal(trajectory.r, ref.r)
    np.testing.assert_array_equal(trajectory.obs.mentor_s, ref.mentor_s)
    # float32 JAX against float64 NumPy (the Oracle's: value iteration against the exact
    # policy-iteration solution, about 4e-6 relative at tol 1e-7).
    np.testing.assert_allclose(_values(carry.agent_state), ref.agent.values, rtol=1e-5, atol=1e-5)
    if agent_name != "Oracle":
        np.testing.assert_array_equal(carry.agent_state.posterior.observer_counts, ref.agent.counts)
    # Not a vacuous comparison: the run earned reward and its values moved off 0.
    assert ref.r.sum() > 0 and np.abs(ref.agent.values).max() > 0


def test_random_argmax_breaks_ties_uniformly():
    scores = jnp.array([1.0, 3.0, 3.0 * (1 - TIE_RTOL / 2), 3.0 * (1 - 2 * TIE_RTOL)])
    num = 4000
    picks = jax.vmap(agents.random_argmax, in_axes=(0, None))(
        jax.random.split(jax.random.key(1), num), scores
    )
    counts = np.bincount(np.asarray(picks), minlength=4)
    assert counts[0] == 0 and counts[3] == 0  # below the best, beyond the tie tolerance
    se = np.sqrt(num * 0.5 * 0.5)  # binomial SE of each tied action's count
    assert abs(counts[1] - num / 2) < 4 * se


@pytest.mark.parametrize("epsilon", [0.0, 0.2, 1.0])
def test_epsilon_greedy_explores_with_probability_epsilon(epsilon):
    q_s = jnp.array([0.0, 2.0, 1.0, -1.0, 0.5])
    num = 4000
    picks = jax.vmap(agents.epsilon_greedy, in_axes=(0, None, None))(
        jax.random.split(jax.random.key(2), num), q_s, epsilon
    )
    counts = np.bincount(np.asarray(picks), minlength=5)
    p_other = epsilon / 5  # each non-greedy action: explored, then drawn uniformly
    expected = np.full(5, p_other * num)
    expected[1] = (1 - epsilon + p_other) * num
    se = np.sqrt(num * p_other * (1 - p_other))
    np.testing.assert_allclose(counts, expected, atol=4 * se + 1e-9)


def test_registry_builds_every_agent_with_its_default_settings():
    learner = domains.make_domain("chain")
    assert agents.AGENT_NAMES == (
        "Oracle", "EGBS", "EGPS", "BE", "BEBI", "EGBI", "EGNBI", "PSRL", "PSBI"
    )  # fmt: skip
    assert agents.agent_settings("EGBS") == {"epsilon": 0.1}
    assert agents.agent_settings("EGPS") == {
        "epsilon": 0.1,
        "ps_backups": 10,
        "ps_threshold": 1e-3,
    }
    egps = agents.make_agent("EGPS", learner, epsilon=0.05, ps_backups=3)
    assert egps.epsilon == 0.05 and egps.planner == agents.PrioritizedSweep(3, 1e-3)
    for name in agents.AGENT_NAMES:
        assert agents.make_agent(name, learner).name == name
        assert agents.describe_agent(name)


@pytest.mark.parametrize(
    "name, settings, message",
    [
        ("Nobody", {}, "valid choices: Oracle, EGBS, EGPS, BE, BEBI, EGBI, EGNBI, PSRL, PSBI"),
        ("EGBS", {"ps_backups": 3}, "valid choices: epsilon"),
        ("Oracle", {"epsilon": 0.1}, "valid choices: none"),
        ("EGPS", {"epsilon": 1.5}, "epsilon must lie in [0, 1]"),
        ("EGPS", {"ps_backups": 2.5}, "ps_backups must be an integer"),
        ("EGPS", {"ps_threshold": -1.0}, "ps_threshold must be >= 0"),
    ],
)
def test_registry_rejects_bad_names_and_settings(name, settings, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[")):
        agents.make_agent(name, domains.make_domain("chain"), **settings)
