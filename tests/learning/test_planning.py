"""Planners against exact answers (`numpy.linalg.solve`, policy iteration) and the reference."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ppl_imitation.learning.agents.base import epsilon_greedy_probabilities
from ppl_imitation.learning.agents.oracle import oracle_rewards
from ppl_imitation.learning.domains import DOMAIN_NAMES, dense_transitions, make_domain
from ppl_imitation.learning.domains.base import slot_domain
from ppl_imitation.learning.planning import (
    SweepState,
    average_reward_per_step,
    bellman_sweep,
    expected_rewards,
    greedy_backup,
    highest_priority,
    predecessors,
    prioritized_sweeping,
    q_values,
    value_iteration,
)
from tests import reference as ref

TOL = 1e-6  # value_iteration's default relative tolerance
FLOAT32_ROUNDING = 1e-5  # relative error of float32 sweeps accumulated over 1 / (1 − γ) steps


def oracle(domain):
    """V [S] and the greedy policy [S] of value iteration on the true dynamics."""
    values, q = value_iteration(domain.probs, domain.reward, domain.succ, domain.gamma)
    return np.asarray(values), np.asarray(q).argmax(axis=1)


def value_error_bound(domain, values):
    """|V − V*| after value iteration stops with |ΔV| <= TOL · max(1, |V|)."""
    scale = max(1.0, np.abs(values).max())
    return (domain.gamma / (1 - domain.gamma) * TOL + FLOAT32_ROUNDING) * scale


@pytest.fixture(scope="module", params=DOMAIN_NAMES)
def domain(request):
    return make_domain(request.param)


@pytest.fixture(scope="module")
def solved(domain):
    return oracle(domain)


def test_value_iteration_solves_the_oracle_linear_system(domain, solved):
    values, policy = solved
    dense = dense_transitions(domain)
    s = np.arange(len(values))
    chain_probs = dense[s, policy]  # P_π [S, S]
    expected_reward = (domain.probs[s, policy] * domain.reward).sum(axis=1)  # r_π [S]
    exact = np.linalg.solve(np.eye(len(values)) - domain.gamma * chain_probs, expected_reward)
    np.testing.assert_allclose(values, exact, atol=2 * value_error_bound(domain, values))
    optimal, _ = ref.policy_iteration(dense, ref.DOMAINS[domain.name]().reward, domain.gamma)
    np.testing.assert_allclose(exact, optimal, atol=1e-9)  # the greedy policy is optimal
    np.testing.assert_allclose(values, optimal, atol=value_error_bound(domain, values))


# docs/domains.md §2.8: the Oracle's reward per 200 steps, to the precision it was stated to.
# chain: the stated "about 3664 per 1000 steps" is the expected total of the first 1000 steps
# from the start (checked below); the long-run rate is exactly 200 · 3.6768 = 735.36.
STATED_PER_200 = {
    "loop": (80.0, 1e-9),
    "chain": (735.36, 1e-9),
    "flagworld": (18.25, 0.05),
    "flagworld-moved-goal": (21.3, 0.05),
    "tutoring": (12.9, 0.05),
    "nosouth": (9.8, 0.05),
}


def test_oracle_long_run_reward_matches_the_stated_figure(domain, solved):
    if domain.name not in STATED_PER_200:
        pytest.skip(f"docs/domains.md §2.8 states no Oracle figure for {domain.name}")
    _, policy = solved
    expected, tolerance = STATED_PER_200[domain.name]
    assert 200 * average_reward_per_step(domain, policy) == pytest.approx(expected, abs=tolerance)


def test_diagonal_mentor_does_at_least_as_well_as_the_four_move_oracle():
    """`flagworld-diagonal` only adds actions to FlagWorld, so its optimum cannot be lower."""
    rates = {}
    for name in ("flagworld", "flagworld-diagonal"):
        d = make_domain(name)
        _, q = value_iteration(d.probs, d.reward, d.succ, d.gamma)
        rates[name] = average_reward_per_step(d, np.asarray(q).argmax(1))
    assert rates["flagworld-diagonal"] >= rates["flagworld"] - 1e-9


def test_chain_oracle_first_1000_steps_match_spec():
    domain = make_domain("chain")
    _, policy = oracle(domain)
    chain_probs = dense_transitions(domain)[np.arange(5), policy]
    expected_reward = (domain.probs[np.arange(5), policy] * domain.reward).sum(axis=1)
    occupancy, total = np.eye(5)[domain.start], 0.0
    for _ in range(1000):
        total += occupancy @ expected_reward
        occupancy = occupancy @ chain_probs
    assert total == pytest.approx(3664, abs=0.5)


def test_secondary_stated_figures():
    """docs/domains.md §2.8: always teaching the weakest concept ≈ 10.2; FlagWorld at γ = 0.95 ≈
    12.7."""
    tutoring = make_domain("tutoring")
    levels = np.array([[s // 3**n % 3 for n in range(5)] for s in range(243)])
    weakest = levels.argmin(axis=1)
    assert 200 * average_reward_per_step(tutoring, weakest) == pytest.approx(10.2, abs=0.05)
    myopic = make_domain("flagworld", gamma=0.95)
    _, policy = oracle(myopic)
    assert 200 * average_reward_per_step(myopic, policy) == pytest.approx(12.7, abs=0.05)


# The long-run reward per 200 steps of the Oracle acting ε-greedily at ε = 0, 0.01, 0.1, as an
# outside referee computed it from the chain of the ε-mixed policy (to the stated 2 decimals).
REFEREE_EPSILON_ORACLE = {
    "loop": (80.00, 79.08, 71.08),
    "chain": (735.36, 724.36, 633.36),
    "flagworld": (18.27, 18.08, 16.42),
}


@pytest.mark.parametrize("name", sorted(REFEREE_EPSILON_ORACLE))
def test_epsilon_greedy_oracle_matches_the_referees_figures(name):
    domain = make_domain(name)
    _, q = value_iteration(domain.probs, domain.reward, domain.succ, domain.gamma, tol=1e-7)
    for epsilon, stated in zip((0.0, 0.01, 0.1), REFEREE_EPSILON_ORACLE[name], strict=True):
        policy = epsilon_greedy_probabilities(np.asarray(q), epsilon)
        rate = 200 * average_reward_per_step(domain, policy)
        assert rate == pytest.approx(stated, abs=0.005 + 1e-9)
        # The step-by-step curve settles on the stationary rate.
        assert oracle_rewards(domain, epsilon, 20_000)[-200:].sum() == pytest.approx(rate, abs=1e-6)


def test_epsilon_greedy_probabilities_hand_computed():
    q = np.array([[1.0, 3.0, 3.0, 0.0], [2.0, 1.0, 0.0, -1.0]])
    np.testing.assert_allclose(
        epsilon_greedy_probabilities(q, 0.2),
        [[0.05, 0.45, 0.45, 0.05], [0.85, 0.05, 0.05, 0.05]],
    )


def test_expected_rewards_match_a_simulation():
    """FlagWorld's ε = 0.1 Oracle, 4,000 simulated runs of 300 steps (NumPy, its own chain):
    the mean reward of every block of 50 steps within 4 standard errors of the exact one."""
    domain = make_domain("flagworld")
    _, q = value_iteration(domain.probs, domain.reward, domain.succ, domain.gamma, tol=1e-7)
    policy = epsilon_greedy_probabilities(np.asarray(q), 0.1)
    exact = expected_rewards(domain, policy, 300)
    np.testing.assert_allclose(exact, oracle_rewards(domain, 0.1, 300))
    rng = np.random.default_rng(0)
    runs = 4000
    s = np.full(runs, domain.start)
    rewards = np.empty((runs, 300))
    for t in range(300):
        a = (rng.random((runs, 1)) > policy[s].cumsum(-1)).sum(-1)
        j = (rng.random((runs, 1)) > domain.probs[s, a].cumsum(-1)).sum(-1)
        rewards[:, t] = domain.reward[s, j]
        s = domain.succ[s, j]
    blocks = rewards.reshape(runs, 6, 50).sum(-1)
    se = blocks.std(0, ddof=1) / np.sqrt(runs)
    assert np.all(np.abs(blocks.mean(0) - exact.reshape(6, 50).sum(-1)) < 4 * se + 1e-12)


def test_policy_errors():
    loop = make_domain("loop")
    with pytest.raises(ValueError, match="policy: expected actions"):
        expected_rewards(loop, np.full((9, 2), 0.3), 5)
    with pytest.raises(ValueError, match="epsilon must lie"):
        oracle_rewards(loop, 1.5, 5)


def test_average_reward_hand_computed():
    loop = make_domain("loop")
    assert average_reward_per_step(loop, np.zeros(9, int)) == pytest.approx(1 / 5)  # a loop
    assert average_reward_per_step(loop, np.ones(9, int)) == pytest.approx(2 / 5)  # b loop
    # chain, always a: stationary μ = (0.2, 0.16, 0.128, 0.1024, 0.4096); r = 8.4 at 4, else 0.4
    chain = make_domain("chain")
    assert average_reward_per_step(chain, np.zeros(5, int)) == pytest.approx(3.6768)


def test_average_reward_rejects_several_recurrent_classes():
    probs = np.zeros((3, 1, 3))
    probs[0, 0, 1:] = 0.5  # 0 -> 1 or 2, both absorbing
    probs[1, 0, 1] = probs[2, 0, 2] = 1.0
    split = slot_domain(
        "split", [range(3)] * 3, probs, np.zeros((3, 3)), np.zeros(3, bool), 0, 0.9, 1.0
    )
    with pytest.raises(ValueError, match="several recurrent classes"):
        average_reward_per_step(split, np.zeros(3, int))


def random_model(domain, seed):
    """A posterior-mean-like model on the domain's slots: Dirichlet rows, random reward."""
    rng = np.random.default_rng(seed)
    supported = domain.prior > 0
    probs = np.where(supported, rng.gamma(1.0, size=supported.shape), 0.0)
    probs /= probs.sum(axis=-1, keepdims=True)
    reward = np.where(supported[:, 0], rng.normal(size=domain.reward.shape), 0.0)
    values = rng.normal(size=domain.succ.shape[0])
    return probs.astype(np.float32), reward.astype(np.float32), values.astype(np.float32)


@pytest.mark.parametrize("name", ["chain", "flagworld", "tutoring"])
def test_bellman_sweep_and_q_values_match_reference(name):
    domain = make_domain(name)
    probs, reward, values = random_model(domain, seed=0)
    q = q_values(probs, reward, domain.succ, values, domain.gamma)
    expected = ref.q_values(probs, reward, domain.succ, values, domain.gamma)
    np.testing.assert_allclose(q, expected, atol=1e-5)
    swept = bellman_sweep(probs, reward, domain.succ, values, domain.gamma)
    np.testing.assert_allclose(swept, expected.max(axis=1), atol=1e-5)


def test_predecessors_list_every_supported_move_once(domain):
    preds = predecessors(domain.succ)
    supported = domain.prior[:, 0, :] > 0
    expected = {(int(p), int(j)) for p, j in zip(*np.nonzero(supported), strict=True)}
    listed = set()
    for s in range(domain.succ.shape[0]):
        pairs = list(
            zip(preds.state[s][preds.valid[s]], preds.slot[s][preds.valid[s]], strict=True)
        )
        assert all(domain.succ[p, j] == s for p, j in pairs)
        assert len({p for p, _ in pairs}) == len(pairs)
        listed |= {(int(p), int(j)) for p, j in pairs}
    assert expected <= listed  # padding slots only add a state as its own predecessor
    assert all(not supported[p, j] and domain.succ[p, j] == p for p, j in listed - expected)


def sweep(domain, probs, reward, state, s, **budget):
    backup = greedy_backup(probs, reward, domain.succ, domain.gamma)
    preds = predecessors(domain.succ)
    return prioritized_sweeping(backup, probs, preds, state, s, **budget)


@pytest.mark.parametrize("name", ["chain", "flagworld", "nosouth"])
def test_prioritized_sweeping_unlimited_converges_to_value_iteration(name):
    domain = make_domain(name)
    values, _ = value_iteration(domain.probs, domain.reward, domain.succ, domain.gamma, tol=1e-7)
    num_states = domain.succ.shape[0]
    start = SweepState(jnp.zeros(num_states), jnp.ones(num_states))  # everything queued
    run = jax.jit(
        lambda state: sweep(
            domain,
            domain.probs,
            domain.reward,
            state,
            domain.start,
            num_backups=2000 * num_states,
            threshold=0.0,
        )
    )
    state, num_done = run(start)
    assert 0 < num_done < 2000 * num_states  # stopped because the queue emptied
    np.testing.assert_allclose(state.values, values, atol=value_error_bound(domain, values))


def test_prioritized_sweeping_respects_the_budget():
    domain = make_domain("flagworld")
    probs, reward, values = random_model(domain, seed=1)
    num_states = domain.succ.shape[0]
    state = SweepState(jnp.asarray(values), jnp.ones(num_states))
    for budget in (0, 1, 10, 50):
        new, num_done = sweep(domain, probs, reward, state, 5, num_backups=budget, threshold=1e-3)
        assert num_done == budget  # enough queued states, so it uses the whole budget
        assert int(jnp.sum(new.values != state.values)) <= budget + 1
    quiet = SweepState(jnp.asarray(values), jnp.zeros(num_states))
    _, num_done = sweep(domain, probs, reward, quiet, 5, num_backups=10, threshold=1e9)
    assert num_done == 0  # nothing above the threshold: no queued backups


@pytest.mark.parametrize("threshold", [1e-3, 0.3])  # 0.3 also exercises partial budgets
@pytest.mark.parametrize("name", ["loop", "flagworld", "nosouth"])
def test_prioritized_sweeping_lockstep_with_reference(name, threshold):
    domain = make_domain(name)
    probs, reward, values = random_model(domain, seed=2)
    num_states = domain.succ.shape[0]
    states = np.random.default_rng(3).integers(num_states, size=20)
    run = jax.jit(
        lambda state, s: sweep(domain, probs, reward, state, s, num_backups=10, threshold=threshold)
    )
    state = SweepState(jnp.asarray(values), jnp.zeros(num_states))
    expected_values, expected_priority = values.astype(np.float64), np.zeros(num_states)
    backup = ref.greedy_backup(
        probs.astype(np.float64), reward.astype(np.float64), domain.succ, domain.gamma
    )
    for s in states:
        state, num_done = run(state, s)
        expected_values, expected_priority, expected_done = ref.prioritized_sweeping(
            backup, probs, domain.succ, expected_values, expected_priority, s, 10, threshold
        )
        assert int(num_done) == expected_done
        np.testing.assert_allclose(state.values, expected_values, atol=1e-5)
        np.testing.assert_allclose(state.priority, expected_priority, atol=1e-5)


def test_prioritized_sweeping_vmaps_over_sampled_models():
    domain = make_domain("flagworld")
    models = [random_model(domain, seed) for seed in range(3)]
    probs, reward, values = (jnp.stack(x) for x in zip(*models, strict=True))
    num_states = domain.succ.shape[0]
    states = SweepState(values, jnp.zeros((3, num_states)))

    def one(probs, reward, state):
        return sweep(domain, probs, reward, state, 7, num_backups=10, threshold=1e-3)

    batched, batched_done = jax.jit(jax.vmap(one))(probs, reward, states)
    for i in range(3):
        single, done = one(probs[i], reward[i], SweepState(values[i], states.priority[i]))
        np.testing.assert_allclose(batched.values[i], single.values, atol=1e-6)
        np.testing.assert_allclose(batched.priority[i], single.priority, atol=1e-6)
        assert batched_done[i] == done


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_highest_priority_is_the_first_maximum(dtype):
    """NumPy's `argmax` (the first maximum) on non-negative queues with many ties, zeros,
    a single entry, and the float extremes, in both widths."""
    rng = np.random.default_rng(4)
    queues = [rng.choice([0.0, 1e-3, 0.5, 2.0], size=n) for n in (1, 2, 7, 100, 300)]
    queues += [rng.exponential(size=50), np.zeros(9), np.array([0.0, np.finfo(dtype).max, 0.0])]
    queues += [np.array([np.finfo(dtype).tiny, 0.0, np.finfo(dtype).tiny]), np.full(4, np.inf)]
    with jax.enable_x64(dtype == np.float64):
        top = jax.jit(highest_priority)
        for queue in queues:
            queue = queue.astype(dtype)
            assert int(top(jnp.asarray(queue))) == int(np.argmax(queue)), queue
