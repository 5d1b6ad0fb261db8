"""Beyond the paper: posterior sampling (PSRL, PSBI), several mentors (docs/model.md
§1.4), heterogeneous actions (docs/model.md §1.3)."""

import jax
import numpy as np
import pytest

from ppl_imitation import agents, domains, harness, planning, plots
from tests.test_posterior import np_joint, np_weights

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
    assert agents.agent_settings("PSRL") == {
        "resample_every": 10,
        "redraw_sweeps": 500,
        "ps_backups": 10,
        "ps_threshold": 1e-3,
    }
    psbi = agents.make_agent("PSBI", chain, mentor_likelihood="exact", resample_every=7)
    assert isinstance(psbi, agents.PosteriorSampling)
    assert (psbi.name, psbi.resample_every) == ("PSBI", 7)
    assert psbi.posterior == agents.DynamicsPosterior(
        imitation=True, mentor_likelihood="exact", num_likelihood_samples=10, coupled=True
    )
    assert agents.make_agent("PSRL", chain).posterior == agents.DynamicsPosterior()
    with pytest.raises(ValueError, match="resample_every must be an integer >= 1"):
        agents.make_agent("PSRL", chain, resample_every=0)
    with pytest.raises(ValueError, match="valid choices: resample_every"):
        agents.make_agent("PSRL", chain, num_mdps=5)


# ---------------------------------------------------------------- several mentors, ⊥ (agents)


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
    np.testing.assert_array_equal(state.mentor_counts, mentors[0] if num_mentors == 1 else mentors)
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
        mentor_counts=state.mentor_counts.at[s].set(mentor_counts),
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
        agents.DynamicsPosterior(imitation=True, mentor_likelihood="exact", none_of_the_above=b)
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
            np.asarray(state.mentor_counts[s], float),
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


def test_diagonal_mentor_moves_diagonally_and_shares_the_learners_slots():
    flagworld = domains.make_domain("flagworld")
    diagonal = domains.make_domain("flagworld-diagonal")
    assert diagonal.probs.shape == (264, 8, 9)
    np.testing.assert_array_equal(diagonal.succ, flagworld.succ)
    np.testing.assert_array_equal(diagonal.probs[:, :4], flagworld.probs)
    # From (2, 2) NE reaches (3, 1) w.p. 0.9, else N (2, 1) or E (3, 2) w.p. 0.05 each.
    s = int(
        np.flatnonzero((flagworld.grid.cell == [2, 2]).all(-1) & (flagworld.grid.flags == 0))[0]
    )
    reached = {
        tuple(int(v) for v in flagworld.grid.cell[t]): p
        for t, p in zip(diagonal.succ[s], diagonal.probs[s, 4], strict=True)
        if p
    }
    assert reached == pytest.approx({(3, 1): 0.9, (2, 1): 0.05, (3, 2): 0.05})
    # The learner's actions never move diagonally: that slot has true probability 0 for all.
    slot = list(diagonal.succ[s]).index(
        int(np.flatnonzero((flagworld.grid.cell == [3, 1]).all(-1))[0])
    )
    assert flagworld.probs[s, :, slot].max() == 0 and flagworld.prior[s, :, slot].min() > 0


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


def test_cell_map_averages_each_cells_states_by_weight():
    flagworld = domains.make_domain("flagworld")
    no_flags = (flagworld.grid.flags == 0).astype(float)  # 1 of each cell's 8 states
    walls = flagworld.grid.walls
    uniform = plots.cell_map(flagworld, no_flags, np.ones(264))
    np.testing.assert_allclose(uniform[~walls], 1 / 8)
    assert np.isnan(uniform[walls]).all()
    weighted = plots.cell_map(flagworld, no_flags, 1 + 6 * no_flags)  # 7 : 7 x 1
    np.testing.assert_allclose(weighted[~walls], 0.5)
    assert np.isnan(plots.cell_map(flagworld, no_flags, np.zeros(264))).all()
