"""The Gymnasium environments: the API checker, the harness's trajectories, the Oracle's figures."""

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import gymnasium
import jax
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import stats

import ppl_imitation.learning.gym
from ppl_imitation.learning import agents, domains, environment, harness, planning
from ppl_imitation.learning.agents import base

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs" / "environments.md"
DOC_EXAMPLES = re.findall(r"```python\n(.*?)```", DOCS.read_text(), re.S)


def env_id(name: str) -> str:
    return f"ppl_imitation/{name}-v0"


def test_import_registers_every_domain_without_importing_jax():
    code = (
        "import sys, gymnasium, ppl_imitation\n"
        "assert 'jax' not in sys.modules\n"
        "print(' '.join(i for i in gymnasium.registry if i.startswith('ppl_imitation/')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert sorted(out.stdout.split()) == sorted(map(env_id, domains.DOMAIN_NAMES))


def test_the_environment_runs_without_jax():
    code = (
        "import sys, gymnasium, ppl_imitation\n"
        "env = gymnasium.make('ppl_imitation/flagworld-v0', mentor=True)\n"
        "env.reset(seed=0)\n"
        "for a in range(8):\n"
        "    env.step(a % 4)\n"
        "assert 'jax' not in sys.modules, 'jax was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


ASYNC = """
import gymnasium, numpy as np
import ppl_imitation
envs = gymnasium.make_vec(
    "ppl_imitation/chain-v0", num_envs=2, vectorization_mode="async", mentor=True
)
obs, info = envs.reset(seed=0)
assert obs.tolist() == [0, 0] and info["mentor_s"].tolist() == [[0], [0]], (obs, info)
for _ in range(5):
    obs, reward, terminated, truncated, info = envs.step(np.array([0, 1]))
assert obs.shape == reward.shape == (2,) and info["mentor_t"].shape == (2, 1), info
assert not terminated.any() and not truncated.any()
envs.close()
print("ok")
"""


def test_async_vector_envs_work_with_the_default_start_method():
    # The default start method (fork on Linux before Python 3.14): JAX deadlocks in a forked
    # child once the parent has run it, so this hung when the environment stepped in JAX.
    process = subprocess.Popen(
        [sys.executable, "-c", ASYNC],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = process.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)  # the script and its workers: its own session
        process.communicate()
        pytest.fail("make_vec(..., vectorization_mode='async') hung for 120 s")
    assert process.returncode == 0 and out.split() == ["ok"], err


def test_reset_info_holds_the_mentors_start_states():
    mentors = ("flagworld", "flagworld-moved-goal")
    env = gymnasium.make(env_id("flagworld"), mentor=mentors)
    _, info = env.reset(seed=0)
    starts = [domains.make_domain(name).start for name in mentors]
    assert list(info) == ["mentor_s"]
    np.testing.assert_array_equal(info["mentor_s"], starts)
    np.testing.assert_array_equal(env.step(0)[-1]["mentor_s"], starts)
    assert gymnasium.make(env_id("flagworld")).reset(seed=0)[1] == {}


@pytest.mark.parametrize("name", domains.DOMAIN_NAMES)
def test_the_mentors_choose_among_the_oracles_actions(name):
    # The JAX Oracle (`agents.Oracle`, as the harness runs it) picks uniformly among the
    # actions within TIE_RTOL of its best Q value; the NumPy mentor among `oracle_actions`.
    domain = domains.make_domain(name)
    knowledge = agents.make_knowledge(domain)
    q = np.asarray(agents.make_agent("Oracle", domain).init(jax.random.key(0), knowledge).q)
    best = q.max(axis=1, keepdims=True)
    assert ppl_imitation.learning.gym.TIE_RTOL == base.TIE_RTOL
    np.testing.assert_array_equal(
        ppl_imitation.learning.gym.oracle_actions(domain), q >= best - base.TIE_RTOL * np.abs(best)
    )


def _chi_square_rows(counts: np.ndarray, probs: np.ndarray) -> tuple[float, int]:
    """Pearson's statistic and its degrees of freedom over the rows [..., T] of `counts`.

    No draw may land where `probs` is 0. In each row, the possible cells expected to hold
    fewer than 5 draws are pooled into one bin, itself joined to the row's smallest other bin
    when the pool expects fewer than 5; rows without a cell expecting 5 are left out.
    """
    assert counts[probs == 0].sum() == 0
    counts, probs = counts.reshape(-1, counts.shape[-1]), probs.reshape(-1, probs.shape[-1])
    statistic, dof = 0.0, 0
    for observed, p in zip(counts, probs, strict=True):
        expected = observed.sum() * p
        big = expected >= 5
        if not big.any():
            continue
        bins_observed, bins_expected = list(observed[big]), list(expected[big])
        small = (p > 0) & ~big
        if small.any():
            pool_observed, pool_expected = observed[small].sum(), expected[small].sum()
            if pool_expected >= 5:
                bins_observed.append(pool_observed)
                bins_expected.append(pool_expected)
            else:
                smallest = int(np.argmin(bins_expected))
                bins_observed[smallest] += pool_observed
                bins_expected[smallest] += pool_expected
        bins_observed, bins_expected = np.array(bins_observed), np.array(bins_expected)
        statistic += ((bins_observed - bins_expected) ** 2 / bins_expected).sum()
        dof += len(bins_expected) - 1
    return statistic, dof


@pytest.mark.parametrize("name", ["flagworld", "tutoring"])
def test_transitions_are_drawn_with_the_true_probabilities(name):
    # Random actions for 30,000 steps; the learner's slots against `domain.probs`, the
    # mentor's against the Oracle's: the mean of its domain's rows over its tied best actions
    # (the JAX Oracle's Q values, as in the harness; Tutoring's mentor meets ties that lead
    # apart in thousands of steps).
    env = gymnasium.make(env_id(name), mentor=True)
    domain, (mentor,) = env.unwrapped.domain, env.unwrapped.mentor_domains
    q = agents.make_agent("Oracle", mentor).init(jax.random.key(0), agents.make_knowledge(mentor))
    q = np.asarray(q.q)
    best = q.max(axis=1, keepdims=True)
    tied = q >= best - base.TIE_RTOL * np.abs(best)  # [S, A]
    mentor_probs = np.einsum("sa,sat->st", tied / tied.sum(axis=1, keepdims=True), mentor.probs)
    np.testing.assert_array_equal(mentor.succ, domain.succ)  # slots of the mentor = learner's
    num_states, num_actions, num_slots = domain.probs.shape
    own = np.zeros(domain.probs.shape)
    seen = np.zeros((num_states, num_slots))
    rng = np.random.default_rng(1)
    s, _ = env.reset(seed=2)
    for a in rng.integers(num_actions, size=30_000):
        t, _, _, _, info = env.step(int(a))
        own[s, a, info["slot"]] += 1
        assert t == domain.succ[s, info["slot"]]
        m_s, m_slot = info["mentor_s"][0], info["mentor_slot"][0]
        if info["mentor_valid"][0]:
            seen[m_s, m_slot] += 1
        s = t
    for counts, probs in ((own, domain.probs), (seen, mentor_probs)):
        statistic, dof = _chi_square_rows(counts, probs)
        print(name, statistic, dof)
        assert dof >= 50
        # Fails by chance with p = 1e-4.
        assert statistic < stats.chi2.ppf(1 - 1e-4, dof), (statistic, dof)


@pytest.mark.parametrize("mentor", [False, True])
@pytest.mark.parametrize("name", domains.DOMAIN_NAMES)
def test_every_domain_passes_the_gymnasium_checker(name, mentor):
    env = gymnasium.make(env_id(name), mentor=mentor)
    check_env(env.unwrapped)  # its warnings are errors here (pytest's filterwarnings)
    domain = domains.make_domain(name)
    assert env.observation_space == gymnasium.spaces.Discrete(domain.succ.shape[0])
    assert env.action_space == gymnasium.spaces.Discrete(domain.probs.shape[1])


def test_draws_do_not_depend_on_how_many_are_made():
    # The Gymnasium env draws a run's uniforms and keys in growing prefixes.
    key = jax.random.key(5)
    np.testing.assert_array_equal(
        jax.random.uniform(key, (1000,))[:37], jax.random.uniform(key, (37,))
    )
    np.testing.assert_array_equal(
        jax.random.key_data(jax.random.split(key, 1000)[:37]),
        jax.random.key_data(jax.random.split(key, 37)),
    )


@pytest.mark.parametrize(
    "name, mentor",
    [("flagworld-moved-goal", True), ("chain", ("chain", "chain")), ("loop", False)],
)
def test_same_trajectory_as_the_harness_and_the_functional_api(name, mentor, monkeypatch):
    # Draws for 64 steps at reset, then 128 and 256: the run crosses two redraws.
    monkeypatch.setattr(ppl_imitation.learning.gym, "FIRST_DRAWS", 64)
    num_steps = 200
    env = gymnasium.make(env_id(name), mentor=mentor)
    learner, mentors = env.unwrapped.domain, env.unwrapped.mentor_domains
    if mentor is True:
        assert [m.name for m in mentors] == [domains.mentor_domain(name)]
    # The harness's run, with an agent that varies its actions.
    agent = agents.make_agent("EGBS", learner, epsilon=0.5)
    run_key = jax.random.key(3)
    _, trajectory = harness.rollout(run_key, agent, learner, mentors, num_steps)
    expected = jax.tree.map(np.asarray, trajectory.obs)
    # The same actions through the Gymnasium env.
    obs, _ = env.reset(options={"run_key": run_key})
    steps = []
    for a in expected.a:
        s = obs
        obs, r, terminated, truncated, info = env.step(int(a))
        assert not terminated and not truncated
        steps.append({"s": s, "t": obs, "r": r} | info)
    got = {k: np.array([step[k] for step in steps]) for k in steps[0]}
    np.testing.assert_array_equal(got["s"], expected.s)
    np.testing.assert_array_equal(got["t"], expected.t)
    np.testing.assert_array_equal(got["slot"], expected.slot)
    np.testing.assert_array_equal(got["valid"], expected.observer_valid)
    np.testing.assert_array_equal(got["r"], np.asarray(trajectory.r, np.float64))
    for field in ("mentor_s", "mentor_t", "mentor_slot", "mentor_valid"):
        if mentors:
            np.testing.assert_array_equal(got[field], getattr(expected, field))
        else:
            assert field not in got
    # The same actions through the functional API, with the harness's draws.
    params = environment.make_params(learner)
    key_env, _, _ = jax.random.split(run_key, 3)
    u = jax.random.uniform(key_env, (num_steps,), params.cdf.dtype)

    def step(state, xs):
        u_i, a = xs
        t, state, r, _, info = environment.transition(u_i, state, a, params)
        return state, (t, r, info["slot"])

    _, (t, r, slot) = jax.lax.scan(
        step, environment.reset(jax.random.key(0), params)[1], (u, expected.a)
    )
    np.testing.assert_array_equal(t, expected.t)
    np.testing.assert_array_equal(slot, expected.slot)
    np.testing.assert_array_equal(r, trajectory.r)


def test_seeds_repeat_runs_and_a_time_limit_truncates():
    env = gymnasium.make(env_id("flagworld"), max_episode_steps=50)
    rng = np.random.default_rng(0)
    actions = rng.integers(4, size=50)

    def states(seed):
        env.reset(seed=seed)
        visited = []
        for i, a in enumerate(actions):
            obs, _, terminated, truncated, _ = env.step(int(a))
            visited.append(obs)
            assert not terminated and truncated == (i == len(actions) - 1)
        return visited

    assert states(1) == states(1) != states(2)


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="unknown domain"):
        gymnasium.make(env_id("flagworld"), mentor="flagland")
    with pytest.raises(ValueError, match="mentor: expected"):
        gymnasium.make(env_id("flagworld"), mentor=3)
    with pytest.raises(ValueError, match="unknown parameter"):
        gymnasium.make(env_id("flagworld"), slipp=0.1)
    with pytest.raises(ValueError, match="share the learner's states"):
        gymnasium.make(env_id("chain"), mentor="flagworld")
    env = gymnasium.make(env_id("chain")).unwrapped
    with pytest.raises(ValueError, match="unknown options"):
        env.reset(options={"seed": 1})
    with pytest.raises(ValueError, match="run_key must be"):
        env.reset(options={"run_key": jax.random.PRNGKey(0)})  # a raw key, not a typed one
    env.reset(seed=0)
    for action in (2, -1, 0.0):
        with pytest.raises(ValueError, match="action must be"):
            env.step(action)


def _oracle_policy(domain: domains.Domain) -> np.ndarray:
    """The Oracle's greedy policy [S] (first of tied actions) from value iteration."""
    _, q = planning.value_iteration(
        domain.probs, domain.reward, domain.succ, domain.gamma, tol=1e-7
    )
    return np.asarray(q).argmax(axis=1)


@pytest.mark.parametrize(
    "name",
    [
        "flagworld",
        *(
            pytest.param(n, marks=pytest.mark.slow)
            for n in domains.DOMAIN_NAMES
            if n != "flagworld"
        ),
    ],
)
def test_oracle_long_run_reward_matches_the_exact_figure(name):
    env = gymnasium.make(env_id(name))
    domain = env.unwrapped.domain
    policy = _oracle_policy(domain)
    exact = 200 * planning.average_reward_per_step(domain, policy)
    burn_in, batch, num_batches = 1000, 1000, 19
    obs, _ = env.reset(seed=0)
    rewards = []
    for _ in range(burn_in + batch * num_batches):
        obs, r, *_ = env.step(int(policy[obs]))
        rewards.append(r)
    # Reward per 200 steps of each batch; batches of 1000 steps are about independent (the
    # policy's chain forgets its state within tens of steps: an episode).
    per_batch = 200 * np.reshape(rewards[burn_in:], (num_batches, batch)).mean(axis=1)
    se = per_batch.std(ddof=1) / np.sqrt(num_batches)
    # Four standard errors (t with 18 df: fails by chance with p < 1e-3); loop is
    # deterministic (period 5 divides the batch), so its se is 0.
    assert abs(per_batch.mean() - exact) <= 4 * se + 1e-9, (per_batch.mean(), exact, se)


@pytest.mark.parametrize(
    "index", [pytest.param(0, marks=pytest.mark.slow), *range(1, len(DOC_EXAMPLES))]
)
def test_the_examples_of_the_docs_run(index):
    # Each in a fresh Python, as a user runs it (the async example forks its workers).
    assert len(DOC_EXAMPLES) == 4  # the agent (slow: two runs of 3,000 steps), async, keys, API
    out = subprocess.run(
        [sys.executable, "-c", DOC_EXAMPLES[index]],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0 and out.stdout, f"example {index} of {DOCS}:\n{out.stderr}"
