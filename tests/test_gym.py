"""The Gymnasium environments: the API checker, the harness's trajectories, the Oracle's figures."""

import re
import subprocess
import sys
from pathlib import Path

import gymnasium
import jax
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ppl_imitation.gym
from ppl_imitation import agents, domains, environment, harness, planning

ROOT = Path(__file__).resolve().parents[1]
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
    monkeypatch.setattr(ppl_imitation.gym, "FIRST_DRAWS", 64)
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
def test_the_examples_of_the_docs_run(index, capsys):
    assert len(DOC_EXAMPLES) == 3  # the agent (slow: two runs of 3,000 steps), keys, the API
    exec(compile(DOC_EXAMPLES[index], f"{DOCS}, example {index}", "exec"), {"__name__": "doc"})
    assert capsys.readouterr().out
