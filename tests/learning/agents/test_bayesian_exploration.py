"""BE and BEBI (`agents/bayesian_exploration.py`): lockstep with the NumPy reference, VPI by
hand, BEBI without mentor observations is BE, imitation of an Oracle beats BE early."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ppl_imitation.learning import agents, domains, harness, planning
from ppl_imitation.learning.agents.dynamics import ModelState
from ppl_imitation.study import results
from tests import reference_agents
from tests.learning.agents.lockstep import LOCKSTEP_STEPS, check_lockstep, values


@pytest.mark.parametrize(
    "agent_name, domain_name, settings",
    [
        ("BE", "chain", {}),
        ("BEBI", "chain", {}),  # sampled w (Eq. 5), coupled draws
        ("BEBI", "loop", {"mentor_likelihood": "exact", "coupled": False}),
        # ⊥ (docs/model.md §1.3). With sampled w on Chain the runs part at step 273 over float32 vs
        # float64 prioritized sweeping (models and weights still equal to the bit).
        ("BEBI", "chain", {"none_of_the_above": True, "mentor_likelihood": "exact"}),
        pytest.param("BE", "loop", {}, marks=pytest.mark.slow),
        pytest.param("BEBI", "nosouth", {}, marks=pytest.mark.slow),
    ],
)
def test_agent_matches_numpy_reference_in_lockstep(agent_name, domain_name, settings):
    check_lockstep(agent_name, domain_name, settings)


# Hand-made Q samples [M, A]: the means tie at 2, so a1 = 0 and a2 = 1 (lower index first).
Q_TIED = np.array([[4.0, 1.0, 0.0], [0.0, 3.0, 1.0], [2.0, 2.0, 5.0], [2.0, 2.0, 2.0]])
# gain(a1 = 0) = max(2 - Q_i(0), 0) = [0, 2, 0, 0]; gain(a) = max(Q_i(a) - 2, 0) otherwise.
VPI_TIED = np.array([2.0 / 4, 1.0 / 4, 3.0 / 4])
# Means [4, 2, 3]: a1 = 0, a2 = 2; gain(0) = max(3 - Q_i(0), 0) = [0, 2, 0]; others none.
Q_SPREAD = np.array([[6.0, 1.0, 3.0], [1.0, 4.0, 2.0], [5.0, 1.0, 4.0]])
VPI_SPREAD = np.array([2.0 / 3, 0.0, 0.0])


def _one_state_knowledge(num_actions: int) -> agents.Knowledge:
    """One state whose three slots all return to it; slot 1 pays 8, so with values 0,
    `Q_i(0, a) = 8 P_i(0, a, 1)`."""
    succ = np.zeros((1, 3), np.int32)
    return agents.Knowledge(
        succ=jnp.asarray(succ),
        reward=jnp.array([[0.0, 8.0, 0.0]]),
        prior=jnp.ones((1, num_actions, 3)),
        reset=jnp.zeros(1, bool),
        start=jnp.zeros((), jnp.int32),
        gamma=jnp.asarray(0.9),
        preds=planning.Predecessors(*map(jnp.asarray, planning.predecessors(succ))),
        support=jnp.arange(num_actions * 3, dtype=jnp.int32),
    )


def _state_with_q(q: np.ndarray) -> ModelState:
    """A BE state on `_one_state_knowledge` whose sampled MDPs give the Q samples `q [M, A]`."""
    p = q / 8.0  # exact in binary for these integers
    models = np.stack([1 - p, p, np.zeros_like(p)], axis=-1)[:, None]  # [M, 1, A, 3]
    zeros = jnp.zeros((q.shape[0], 1))
    return ModelState(
        posterior=None,
        model=jnp.asarray(models, jnp.float32),
        sweep=planning.SweepState(values=zeros, priority=zeros),
    )


@pytest.mark.parametrize(
    "q, vpi, action", [(Q_TIED, VPI_TIED, 2), (Q_SPREAD, VPI_SPREAD, 0)], ids=["tied", "spread"]
)
def test_myopic_vpi_and_action_match_a_hand_computation(q, vpi, action):
    np.testing.assert_allclose(agents.myopic_vpi(jnp.asarray(q)), vpi, rtol=1e-6)
    np.testing.assert_allclose(reference_agents.myopic_vpi(q), vpi, rtol=1e-12)
    knowledge = _one_state_knowledge(q.shape[1])
    be = agents.make_agent("BE", domains.make_domain("chain"), num_mdps=q.shape[0])
    state = _state_with_q(q)
    np.testing.assert_allclose(be.q_samples(state, knowledge, 0), q, rtol=1e-6)
    # Tied means (2, 2, 2): VPI alone decides, without a random tie (scores 2.5, 2.25, 2.75).
    picks = [be.act(k, state, knowledge, 0) for k in jax.random.split(jax.random.key(0), 8)]
    assert picks == [action] * 8


def test_identical_samples_have_zero_vpi_and_be_acts_greedily():
    q = np.tile([[1.0, 5.0, 3.0]], (5, 1))  # every sampled MDP agrees
    np.testing.assert_array_equal(agents.myopic_vpi(jnp.asarray(q)), 0.0)
    knowledge = _one_state_knowledge(3)
    be = agents.make_agent("BE", domains.make_domain("chain"))
    picks = {int(be.act(k, _state_with_q(q), knowledge, 0)) for k in jax.random.split(
        jax.random.key(1), 16
    )}  # fmt: skip
    assert picks == {1}
    # With tied greedy actions and no disagreement, ties are broken at random.
    tied = np.tile([[5.0, 5.0, 3.0]], (5, 1))
    keys = jax.random.split(jax.random.key(2), 64)
    picks = np.array([be.act(k, _state_with_q(tied), knowledge, 0) for k in keys])
    assert set(picks) == {0, 1}


def test_bebi_without_mentor_observations_is_be():
    """Same seed, same actions and values: with `mentor_valid` all False (a mentor whose
    every state is a reset state) and with no mentor at all."""
    chain = domains.make_domain("chain")
    never_valid = chain._replace(reset=np.ones_like(chain.reset))
    be = agents.make_agent("BE", chain)
    bebi = agents.make_agent("BEBI", chain)
    key = jax.random.key(0)
    runs = {
        "BE": harness.rollout(key, be, chain, never_valid, LOCKSTEP_STEPS),
        "BEBI, mentor never valid": harness.rollout(key, bebi, chain, never_valid, LOCKSTEP_STEPS),
        "BEBI, no mentor": harness.rollout(key, bebi, chain, None, LOCKSTEP_STEPS),
    }
    (be_carry, be_trajectory), *others = runs.values()
    assert not np.asarray(runs["BEBI, mentor never valid"][1].obs.mentor_valid).any()
    for carry, trajectory in others:
        np.testing.assert_array_equal(trajectory.obs.a, be_trajectory.obs.a)
        np.testing.assert_array_equal(carry.agent_state.model, be_carry.agent_state.model)
        np.testing.assert_array_equal(values(carry.agent_state), values(be_carry.agent_state))
    assert len(set(np.asarray(be_trajectory.obs.a))) == 2  # both actions tried


# FlagWorld, the Oracle as mentor: windowed reward (last 200 steps) at an early step.
IMITATION_RUNS, IMITATION_STEPS = 8, 800


def test_bebi_imitating_an_oracle_beats_be_early_on_flagworld():
    flagworld = domains.make_domain("flagworld")
    key = jax.random.key(3)  # paired seeds: the same runs for both agents
    final = {
        name: results.windowed(
            harness.run_many(
                key,
                agents.make_agent(name, flagworld),
                flagworld,
                flagworld,
                num_runs=IMITATION_RUNS,
                num_steps=IMITATION_STEPS,
            )
        )[:, -1]
        for name in ("BE", "BEBI")
    }
    gain = final["BEBI"] - final["BE"]  # per run, paired
    se = gain.std(ddof=1) / np.sqrt(IMITATION_RUNS)
    # Measured on other seeds: gain about 4.5 per 200 steps, t = gain / se about 7.
    assert gain.mean() > 2 * se, (gain.mean(), se, final)
