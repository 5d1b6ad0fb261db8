"""The agents' posterior over the dynamics (`agents/dynamics.py`): after a run its weights are
the closed form with several mentors and ⊥ (docs/model.md §1.3, 1.4), ⊥ takes a diagonal mentor's
weight, and its mentor settings are checked."""

import jax
import numpy as np
import pytest

from ppl_imitation.learning import agents, domains, harness
from tests.inference.test_posterior import np_joint, np_weights


def _counts_from(trajectory, learner: domains.Domain, num_mentors: int):
    """Observer counts [S, A, T] and mentor counts [J, S, T] recounted from a trajectory."""
    obs = jax.tree.map(np.asarray, trajectory.obs)
    observer = np.zeros(learner.prior.shape)
    np.add.at(observer, (obs.s, obs.a, obs.slot), obs.observer_valid)
    mentors = np.zeros((num_mentors, *learner.succ.shape))
    for j in range(num_mentors):
        np.add.at(mentors[j], (obs.mentor_s[:, j], obs.mentor_slot[:, j]), obs.mentor_valid[:, j])
    return observer, mentors


@pytest.mark.parametrize(
    "num_mentors, none_of_the_above", [(2, False), (1, True), (2, True)], ids=str
)
def test_imitation_posterior_weights_are_the_closed_form_after_a_run(
    num_mentors, none_of_the_above
):
    """After a BEBI run on Chain with two mentors, the agent's counts are the trajectory's and
    its weights at every state are the brute-force NumPy posterior (docs/model.md §1.3, 1.4) of the
    final counts (weights are recomputed at every change of the counts at a state)."""
    chain = domains.make_domain("chain")
    bebi = agents.make_agent(
        "BEBI",
        chain,
        mentor_likelihood="exact",
        num_mentors=num_mentors,
        none_of_the_above=none_of_the_above,
    )
    carry, trajectory = harness.rollout(jax.random.key(4), bebi, chain, [chain, chain], 200)
    state = carry.agent_state.posterior
    observer, mentors = _counts_from(trajectory, chain, 2)
    mentors = mentors[:num_mentors]
    np.testing.assert_array_equal(state.observer_counts, observer)
    np.testing.assert_array_equal(state.mentor_counts, mentors)
    num_choices = chain.prior.shape[1] + none_of_the_above
    assert state.weights.shape == (chain.prior.shape[0],) + (num_choices,) * num_mentors
    for s in range(chain.prior.shape[0]):
        none_prior = chain.prior[s].max(0) if none_of_the_above else None
        action_prior = np.full((num_mentors, num_choices), 1 / num_choices)
        expected = np_joint(chain.prior[s], observer[s], mentors[:, s], action_prior, none_prior)
        np.testing.assert_allclose(state.weights[s], expected, rtol=1e-4, atol=1e-6)
    assert mentors.sum() == 200 * num_mentors  # every mentor step watched (Chain never resets)


def _one_state_posterior(posterior, learner, s, observer_counts, mentor_counts):
    """`posterior.observe` once on a state holding these counts at `s`, with one more mentor
    transition at `s` to its most frequent slot (so that `w_s` is recomputed)."""
    knowledge = agents.make_knowledge(learner)
    state = posterior.init(knowledge)
    state = state._replace(
        observer_counts=state.observer_counts.at[s].set(observer_counts),
        mentor_counts=state.mentor_counts.at[0, s].set(mentor_counts),
    )
    slot = int(np.argmax(mentor_counts))
    obs = agents.Observation(
        *map(np.int32, (s, 0, learner.succ[s, 0], 0)),
        observer_valid=np.bool_(False),
        mentor_s=np.array([s], np.int32),
        mentor_t=learner.succ[s, slot][None].astype(np.int32),
        mentor_slot=np.array([slot], np.int32),
        mentor_valid=np.array([True]),
        step=np.int32(0),
    )
    state, _, _ = posterior.observe(jax.random.key(0), state, knowledge, obs)
    return state, knowledge


def test_none_of_the_above_takes_a_diagonal_mentors_weight_and_leaves_the_observer_alone():
    """docs/model.md §1.3. At FlagWorld cell (2, 2), no flags: observer counts `N P(s, a, ·)` for
    each of N/E/S/W and mentor counts `N P_m(s, NE, ·)` (the diagonal mentor's move, which no
    observer action makes). As `N` grows the ⊥ weight goes to 1 (as the NumPy closed form
    says) and the posterior-mean rows at `s` approach the observer-only Dirichlet mean;
    without ⊥ the mentor's diagonal counts are pushed into an observer action's row."""
    flagworld = domains.make_domain("flagworld")
    diagonal = domains.make_domain("flagworld-diagonal")
    s = int(
        np.flatnonzero((flagworld.grid.cell == [2, 2]).all(-1) & (flagworld.grid.flags == 0))[0]
    )
    north_east = 4
    with_none, without = (
        agents.DynamicsPosterior(num_mentors=1, mentor_likelihood="exact", none_of_the_above=b)
        for b in (True, False)
    )
    none_weights, gaps, gaps_without = [], [], []
    for n in (1, 3, 10, 30, 300):
        observer_counts = n * flagworld.probs[s]
        mentor_counts = n * diagonal.probs[s, north_east]
        state, knowledge = _one_state_posterior(
            with_none, flagworld, s, observer_counts, mentor_counts
        )
        expected = np_weights(
            flagworld.prior[s],
            np.asarray(state.observer_counts[s], float),
            np.asarray(state.mentor_counts[0, s], float),
            none_prior=flagworld.prior[s].max(0),
        )
        np.testing.assert_allclose(state.weights[s], expected, rtol=1e-4, atol=1e-6)
        none_weights.append(float(state.weights[s, -1]))
        observer_only = (flagworld.prior[s] + observer_counts) / (
            flagworld.prior[s] + observer_counts
        ).sum(-1, keepdims=True)
        mean = np.asarray(with_none.mean(state, knowledge, np.array([s]))[0])
        gaps.append(np.abs(mean - observer_only).max())
        state, _ = _one_state_posterior(without, flagworld, s, observer_counts, mentor_counts)
        mean = np.asarray(without.mean(state, knowledge, np.array([s]))[0])
        gaps_without.append(np.abs(mean - observer_only).max())
    # float32: w_⊥ rounds to 1 from N = 30 on, and the gap to the rounding of the means.
    assert np.all(np.diff(none_weights) >= 0) and none_weights[0] < 0.9, none_weights
    assert none_weights[-1] > 1 - 1e-6, none_weights
    assert max(gaps[:2]) > 0.01 and max(gaps[-2:]) < 1e-5, gaps
    # Without ⊥ the diagonal moves land in some action's row, the more so as N grows.
    assert np.all(np.diff(gaps_without) > 0) and gaps_without[-1] > 0.2, gaps_without


def test_imitation_posterior_rejects_bad_mentor_settings():
    chain = domains.make_domain("chain")
    with pytest.raises(ValueError, match="mentor_likelihood must be 'exact' with num_mentors"):
        agents.make_agent("BEBI", chain, num_mentors=2)
    with pytest.raises(ValueError, match="num_mentors must be an integer >= 1"):
        agents.make_agent("PSBI", chain, num_mentors=0)
    with pytest.raises(ValueError, match="none_of_the_above must be True or False"):
        agents.make_agent("EGBI", chain, none_of_the_above="yes")
    bebi = agents.make_agent("BEBI", chain, mentor_likelihood="exact", num_mentors=2)
    with pytest.raises(ValueError, match="num_mentors: the posterior models 2 mentors"):
        harness.run(jax.random.key(0), bebi, chain, chain, 5)


@pytest.mark.parametrize("name", ["BEBI", "EGBI", "PSBI"])
def test_the_prior_is_the_agents_own_strength_times_the_domains_unit_prior(name):
    """An agent's `prior_strength` is its prior: on Chain (its unit prior is 1 on every
    slot) its weights after one mentor step at a state with counts are the NumPy Eq. 4 of
    `strength x prior`, and its observer-only mean is `(strength + c) / (k strength + n)`."""
    chain, s, strength = domains.make_domain("chain"), 3, 2.5
    posterior = agents.make_agent(
        name, chain, prior_strength=strength, mentor_likelihood="exact"
    ).posterior
    observer = np.zeros(chain.prior.shape[1:])
    observer[:, :2] = [[3.0, 1.0], [0.0, 4.0]]
    mentor = np.array([2.0, 5.0] + [0.0] * (chain.prior.shape[2] - 2))
    state, knowledge = _one_state_posterior(posterior, chain, s, observer, mentor)
    expected = np_weights(strength * chain.prior[s], observer, mentor + np.eye(len(mentor))[1])
    np.testing.assert_allclose(state.weights[s], expected, rtol=1e-5, atol=1e-7)
    observer_only = agents.make_agent("BE", chain, prior_strength=strength).posterior
    alone = observer_only.init(knowledge)
    alone = alone._replace(observer_counts=alone.observer_counts.at[s].set(observer))
    mean = observer_only.mean(alone, knowledge, np.array([s]))[0]
    alpha = strength * chain.prior[s] + observer
    np.testing.assert_allclose(mean, alpha / alpha.sum(-1, keepdims=True), rtol=1e-6)
    assert np.all(chain.prior == 1.0)  # the domain's prior: unit strength, every slot
