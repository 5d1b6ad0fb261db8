"""PSRL and PSBI (`agents/posterior_sampling.py`): lockstep with the NumPy reference, a posterior
on the true MDP acts like the Oracle, the sample is held between redraws, PSBI without mentor
observations is PSRL, the registry's settings."""

import jax
import numpy as np
import pytest

from ppl_imitation.learning import agents, domains, harness, planning
from tests.learning.agents.lockstep import check_lockstep

# A prior this strong puts the posterior on the true dynamics: the Dirichlet draws are within
# about sqrt(p (1 - p) / CONCENTRATED) ≈ 4e-4 of the true probabilities.
CONCENTRATED = 1e6


def _concentrated(domain: domains.Domain) -> domains.Domain:
    """The domain with the prior `CONCENTRATED × true probabilities` (same support or less)."""
    return domain._replace(prior=CONCENTRATED * domain.probs)


def _oracle_action_gap(domain: domains.Domain) -> float:
    """Smallest gap between the best and second-best Q-values of the Oracle over all states,
    ignoring exact ties (actions with the same row of dynamics)."""
    _, q = planning.value_iteration(domain.probs, domain.reward, domain.succ, domain.gamma)
    q = np.sort(np.asarray(q), axis=-1)
    gap = q[:, -1] - q[:, -2]
    return float(gap[gap > 1e-4].min())


@pytest.mark.parametrize(
    "agent_name, domain_name, settings",
    [
        ("PSRL", "chain", {}),
        ("PSBI", "loop", {"mentor_likelihood": "exact", "resample_every": 40}),
    ],
)
def test_agent_matches_numpy_reference_in_lockstep(agent_name, domain_name, settings):
    check_lockstep(agent_name, domain_name, settings)


@pytest.mark.parametrize("domain_name", ["chain", "loop"])
def test_psrl_with_a_posterior_on_the_true_mdp_acts_like_the_oracle(domain_name):
    """Paired seeds: the same environment draws and tie-breaking noise, so equal actions
    mean equal runs, step for step."""
    learner = _concentrated(domains.make_domain(domain_name))
    # Meaningful: the Oracle's action gaps are far larger than the sampling error (~4e-4
    # of the values), and the learner without the concentrated prior does act differently.
    assert _oracle_action_gap(learner) > 0.05
    key = jax.random.key(0)
    steps = 400  # 40 redraws of PSRL (every 10 steps)
    oracle = harness.rollout(key, agents.make_agent("Oracle", learner), learner, None, steps)[1]
    psrl = harness.rollout(key, agents.make_agent("PSRL", learner), learner, None, steps)[1]
    np.testing.assert_array_equal(psrl.obs.a, oracle.obs.a)
    np.testing.assert_array_equal(psrl.r, oracle.r)
    plain = domains.make_domain(domain_name)
    naive = harness.rollout(key, agents.make_agent("PSRL", plain), plain, None, steps)[1]
    assert np.any(np.asarray(naive.obs.a) != np.asarray(oracle.obs.a))


def test_psrl_with_a_posterior_on_the_true_mdp_earns_the_oracles_reward_on_nosouth():
    """Reward over the run within Monte Carlo error of the Oracle's (paired runs); where
    actions tie exactly in the true MDP, the sampled one breaks the tie its own way, so the
    runs may part. With the default prior PSRL is clearly below (the check can fail)."""
    nosouth = domains.make_domain("nosouth")
    runs, steps = 8, 600
    key = jax.random.key(1)

    def total(name, learner, **settings):
        agent = agents.make_agent(name, learner, **settings)
        return harness.run_many(key, agent, learner, None, num_runs=runs, num_steps=steps).sum(1)

    oracle = total("Oracle", nosouth)
    # γ = 0.99: 2000 sweeps from V = 0 bring the first draw's values within 0.99^2000 ≈ 2e-9.
    concentrated = total("PSRL", _concentrated(nosouth), redraw_sweeps=2000)
    naive = total("PSRL", nosouth)
    diff = concentrated - oracle
    se = diff.std(ddof=1) / np.sqrt(runs)
    assert abs(diff.mean()) <= 4 * se + 1e-9, (concentrated, oracle)
    gap = oracle - naive
    assert gap.mean() > 4 * gap.std(ddof=1) / np.sqrt(runs), (naive, oracle)


def test_psrl_holds_its_sample_between_redraws():
    chain = domains.make_domain("chain")
    psrl = agents.make_agent("PSRL", chain, resample_every=30)
    carry_29 = harness.rollout(jax.random.key(2), psrl, chain, None, 29)[0]
    carry_30 = harness.rollout(jax.random.key(2), psrl, chain, None, 30)[0]
    init = psrl.init(jax.random.split(jax.random.split(jax.random.key(2), 3)[2], 3)[0],
                     agents.make_knowledge(chain))  # fmt: skip
    np.testing.assert_array_equal(carry_29.agent_state.model, init.model)
    assert np.abs(carry_30.agent_state.model - init.model).max() > 1e-3
    assert carry_29.agent_state.posterior.observer_counts.sum() == 29  # still counting
    assert isinstance(psrl, agents.PosteriorSampling)


def test_psbi_without_mentor_observations_is_psrl():
    """Same seed, same actions, samples and values: with `mentor_valid` all False and with
    no mentor at all."""
    chain = domains.make_domain("chain")
    never_valid = chain._replace(reset=np.ones_like(chain.reset))
    psrl = agents.make_agent("PSRL", chain)
    psbi = agents.make_agent("PSBI", chain)
    key, steps = jax.random.key(0), 300
    psrl_carry, psrl_trajectory = harness.rollout(key, psrl, chain, never_valid, steps)
    for mentor in (never_valid, None):
        carry, trajectory = harness.rollout(key, psbi, chain, mentor, steps)
        np.testing.assert_array_equal(trajectory.obs.a, psrl_trajectory.obs.a)
        np.testing.assert_array_equal(carry.agent_state.model, psrl_carry.agent_state.model)
        np.testing.assert_array_equal(
            carry.agent_state.sweep.values, psrl_carry.agent_state.sweep.values
        )
    assert len(set(np.asarray(psrl_trajectory.obs.a))) == 2  # both actions tried


def test_posterior_sampling_agents_in_the_registry():
    chain = domains.make_domain("chain")
    assert agents.default_settings("PSRL") == {
        "resample_every": 10,
        "redraw_sweeps": 500,
        "ps_backups": 10,
        "ps_threshold": 1e-3,
        "prior_strength": 1.0,
    }
    psbi = agents.make_agent("PSBI", chain, mentor_likelihood="exact", resample_every=7)
    assert isinstance(psbi, agents.PosteriorSampling)
    assert (psbi.name, psbi.resample_every) == ("PSBI", 7)
    assert psbi.posterior == agents.DynamicsPosterior(
        num_mentors=1, mentor_likelihood="exact", num_likelihood_samples=10, coupled=True
    )
    assert agents.make_agent("PSRL", chain).posterior == agents.DynamicsPosterior()
    weak = agents.make_agent("PSRL", chain, prior_strength=0.5).posterior
    assert weak == agents.DynamicsPosterior(prior_strength=0.5)
    with pytest.raises(ValueError, match="resample_every must be an integer >= 1"):
        agents.make_agent("PSRL", chain, resample_every=0)
    with pytest.raises(ValueError, match="valid choices: resample_every"):
        agents.make_agent("PSRL", chain, num_mdps=5)
