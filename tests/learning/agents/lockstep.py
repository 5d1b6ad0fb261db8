"""An agent run beside its NumPy reference (`tests/reference_agents.py`), step for step.

`check_lockstep` is the body of `test_agent_matches_numpy_reference_in_lockstep` in the test
file of every agent module.
"""

import jax
import numpy as np

from ppl_imitation.learning import agents, domains, harness
from tests import reference_agents

LOCKSTEP_STEPS = 300  # past the first full redraw (every 200 steps) of BE and BEBI
# The runs may part where float rounding decides a tie (`agreed_steps`), but not before this.
MIN_AGREED_STEPS = 250
# Agents planning on a single model (the true one, or the posterior mean), without imitation.
PLANNERS = ("Oracle", "EGBS", "EGPS")


def values(state) -> np.ndarray:
    """The values the agent acts on: [S], or [M, S] for the sampled MDPs of BE and BEBI."""
    if isinstance(state, agents.OracleState):
        return np.asarray(state.values)
    return np.asarray(state.sweep.values)


def mentor_counts(agent_or_state) -> np.ndarray:
    """The one mentor's counts [S, T]: EGNBI keeps them itself, the Bayesian imitators in
    their posterior (the JAX agents' `[J, S, T]` with J = 1, the references' `[S, T]`)."""
    if hasattr(agent_or_state, "mentor_counts"):
        return np.asarray(agent_or_state.mentor_counts)
    counts = np.asarray(agent_or_state.posterior.mentor_counts)
    return counts.reshape(counts.shape[-2:])


def agreed_steps(actions: np.ndarray, ref: reference_agents.ReferenceRun) -> int:
    """How many steps the JAX run (its `actions [N]`) and its reference agree on: all N, or
    those before the first action on which they part. That action must be one whose choice
    was a close call for the reference (`reference_agents.Decision`: float32 and float64 can
    decide its tie either way), taken after at least `MIN_AGREED_STEPS` steps."""
    parted = np.flatnonzero(np.asarray(actions) != ref.a)
    if parted.size == 0:
        return len(ref.a)
    step = int(parted[0])
    assert ref.close_call[step], f"the runs part at step {step}, not at a close call"
    assert step >= MIN_AGREED_STEPS, f"the runs part at a close call at step {step}, too soon"
    return step


def check_lockstep(agent_name: str, domain_name: str, settings: dict) -> None:
    """The JAX agent and its NumPy reference, on the same key, take the same actions, get the
    same rewards and end with the same counts, weights and values: over `LOCKSTEP_STEPS`, or
    up to the close call where float rounding parts them (`agreed_steps`), both run again to
    there."""
    learner = domains.make_domain(domain_name)
    mentor = domains.make_domain(domains.mentor_domain(domain_name))
    agent = agents.make_agent(agent_name, learner, **settings)
    key = jax.random.key(0)
    carry, trajectory = harness.rollout(key, agent, learner, mentor, LOCKSTEP_STEPS)
    ref = reference_agents.run_reference(key, agent, learner, mentor, num_steps=LOCKSTEP_STEPS)
    num_steps = agreed_steps(trajectory.obs.a, ref)
    if num_steps < LOCKSTEP_STEPS:  # the keys of a shorter run are the first ones of this one
        carry, trajectory = harness.rollout(key, agent, learner, mentor, num_steps)
        ref = reference_agents.run_reference(key, agent, learner, mentor, num_steps=num_steps)

    np.testing.assert_array_equal(trajectory.obs.s, ref.s)
    np.testing.assert_array_equal(trajectory.obs.a, ref.a)
    np.testing.assert_array_equal(trajectory.r, ref.r)
    state = carry.agent_state
    if agent_name in PLANNERS:
        np.testing.assert_array_equal(trajectory.obs.slot, ref.slot)
        np.testing.assert_array_equal(trajectory.obs.mentor_s, ref.mentor_s)
    # float32 JAX against float64 NumPy, on the same float32 Dirichlet draws (the Oracle's:
    # value iteration against the exact policy-iteration solution, about 4e-6 relative at tol
    # 1e-7).
    got = values(state).reshape(ref.agent.values.shape)  # PSRL, PSBI: [S]
    np.testing.assert_allclose(got, ref.agent.values, rtol=1e-5, atol=1e-5)
    if agent_name != "Oracle":
        np.testing.assert_array_equal(state.posterior.observer_counts, ref.agent.counts)
    if agent_name not in PLANNERS + ("BE", "PSRL"):
        counts = mentor_counts(state)
        np.testing.assert_array_equal(counts, mentor_counts(ref.agent))
        assert np.sum(counts) > num_steps / 2  # the mentor was watched
    if agent_name in ("BEBI", "EGBI", "PSBI"):
        weights = ref.agent.posterior.weights
        np.testing.assert_allclose(state.posterior.weights, weights, rtol=1e-4, atol=1e-6)
        assert np.abs(weights - 1 / weights.shape[1]).max() > 0.1  # w moved off uniform
    # Not a vacuous comparison: the values moved off 0, and the run earned reward (the Oracle,
    # EGBS and EGPS on Chain, Loop and FlagWorld; the others wherever the goal is within reach
    # of 250 steps, which is not No-South's).
    assert np.abs(ref.agent.values).max() > 0
    assert ref.r.sum() > 0 or (agent_name not in PLANNERS and domain_name == "nosouth")
