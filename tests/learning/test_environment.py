"""The functional environment API against a NumPy inverse CDF and the true dynamics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from ppl_imitation.learning import domains, environment


@pytest.fixture(scope="module", params=domains.DOMAIN_NAMES)
def domain(request):
    return domains.make_domain(request.param)


def _numpy_slot(probs_row: np.ndarray, u: float) -> int:
    """The slot of the inverse CDF of `probs_row [T]` at `u`, never past the last positive one."""
    last = np.flatnonzero(probs_row > 0)[-1]
    return min(int(np.searchsorted(np.cumsum(probs_row), u, side="right")), last)


def test_transition_is_the_inverse_cdf_of_the_true_dynamics(domain):
    params = environment.make_params(domain)
    num_states, num_actions, _ = domain.probs.shape
    # Midpoints of 32 bins, 0, and the largest float32 below 1 (where rounding of the CDF
    # could otherwise land on a padding slot).
    u = np.concatenate([(np.arange(32) + 0.5) / 32, [0.0, np.nextafter(np.float32(1), 0)]])
    # The reference is unambiguous: no CDF value lies within float32 rounding of a draw.
    cdf = np.cumsum(domain.probs, axis=-1)
    assert np.abs(cdf[..., None] - u[:-2]).min() > 1e-5
    s, a, k = (x.ravel() for x in np.meshgrid(*map(np.arange, (num_states, num_actions, len(u)))))
    step = jax.jit(jax.vmap(environment.transition, in_axes=(0, 0, 0, None)))
    obs, state, reward, done, info = jax.tree.map(
        np.asarray,
        step(jnp.asarray(u[k], params.cdf.dtype), environment.EnvState(s), a, params),
    )
    expected = np.array(
        [_numpy_slot(domain.probs[i, j], u[m]) for i, j, m in zip(s, a, k, strict=True)]
    )
    np.testing.assert_array_equal(info["slot"], expected)
    np.testing.assert_array_equal(obs, domain.succ[s, expected])
    np.testing.assert_array_equal(state.s, obs)
    np.testing.assert_allclose(reward, domain.reward[s, expected], rtol=1e-6)
    np.testing.assert_array_equal(info["valid"], ~domain.reset[s])
    assert not done.any()
    assert (domain.probs[s, a, info["slot"]] > 0).all()


def test_step_draws_successors_with_the_true_probabilities(domain):
    params = environment.make_params(domain)
    # The (state, action) with the most possible successors.
    s, a = np.unravel_index(np.argmax((domain.probs > 0).sum(-1)), domain.probs.shape[:2])
    probs = domain.probs[s, a]
    num_draws = 20_000
    keys = jax.random.split(jax.random.key(0), num_draws)
    step = jax.jit(jax.vmap(environment.step, in_axes=(0, None, None, None)))
    _, _, _, _, info = step(keys, environment.EnvState(jnp.int32(s)), jnp.int32(a), params)
    counts = np.bincount(np.asarray(info["slot"]), minlength=len(probs))
    assert counts[probs == 0].sum() == 0
    # Chi-square goodness of fit (fails by chance with p = 1e-4), slots expecting fewer than
    # 5 draws pooled into one bin so that the chi-square approximation holds.
    expected = num_draws * probs
    small = expected < 5
    observed = np.append(counts[~small], counts[small].sum())
    expected = np.append(expected[~small], expected[small].sum())
    observed, expected = observed[expected > 0], expected[expected > 0]
    if len(expected) > 1:
        statistic = stats.chisquare(observed, expected).statistic
        assert statistic < stats.chi2.ppf(1 - 1e-4, len(expected) - 1), (counts, probs)


def test_step_is_the_transition_of_one_uniform_draw():
    domain = domains.make_domain("flagworld")
    params = environment.make_params(domain)
    key, state, action = jax.random.key(3), environment.EnvState(jnp.int32(0)), jnp.int32(2)
    u = jax.random.uniform(key, (), params.cdf.dtype)
    got = jax.tree.map(np.asarray, environment.step(key, state, action, params))
    expected = jax.tree.map(np.asarray, environment.transition(u, state, action, params))
    jax.tree.map(np.testing.assert_array_equal, got, expected)


def test_reset_starts_at_the_start_and_reset_states_go_back_there():
    domain = domains.make_domain("flagworld")
    params = environment.make_params(domain)
    obs, state = environment.reset(jax.random.key(0), params)
    assert int(obs) == int(state.s) == domain.start
    for s in np.flatnonzero(domain.reset):
        for u in (0.0, 0.5, 0.999):
            t, _, r, _, info = environment.transition(
                jnp.float32(u), environment.EnvState(jnp.int32(s)), jnp.int32(1), params
            )
            start_slot = np.flatnonzero(domain.succ[s] == domain.start)[0]
            assert int(t) == domain.start and not bool(info["valid"])
            assert float(r) == pytest.approx(domain.reward[s, start_slot])


def test_vmap_over_params_runs_each_domain_as_its_own():
    learners = [domains.make_domain(n) for n in ("flagworld", "flagworld-moved-goal")]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *map(environment.make_params, learners))
    key = jax.random.key(1)
    state = environment.EnvState(jnp.full((2,), 17, jnp.int32))
    both = jax.vmap(environment.step, in_axes=(None, 0, None, 0))(key, state, 1, stacked)
    for i, learner in enumerate(learners):
        params = environment.make_params(learner)
        alone = environment.step(key, environment.EnvState(jnp.int32(17)), 1, params)
        jax.tree.map(
            lambda b, a, i=i: np.testing.assert_array_equal(np.asarray(b)[i], np.asarray(a)),
            both,
            alone,
        )


def test_environment_object_has_gymnax_attributes_of_its_domain(domain):
    env = environment.Environment(domain)
    num_states, num_actions, _ = domain.probs.shape
    assert env.name == domain.name and env.domain is domain
    jax.tree.map(np.testing.assert_array_equal, env.default_params, environment.make_params(domain))
    assert env.num_actions == num_actions
    assert env.action_space(env.default_params) == environment.Discrete(num_actions)
    assert env.action_space().n == num_actions
    assert env.observation_space(env.default_params).n == num_states
    by_name = environment.Environment(domain.name)
    jax.tree.map(np.testing.assert_array_equal, by_name.default_params, env.default_params)


def test_environment_by_name_takes_the_domain_parameters():
    env = environment.Environment("flagworld", slip=0.1)
    expected = environment.make_params(domains.make_domain("flagworld", slip=0.1))
    jax.tree.map(np.testing.assert_array_equal, env.default_params, expected)
    with pytest.raises(ValueError, match="only with a domain name"):
        environment.Environment(domains.make_domain("flagworld"), slip=0.1)


def test_action_space_samples_every_action_and_only_valid_ones():
    env = environment.Environment("flagworld")
    space = env.action_space(env.default_params)
    samples = np.asarray(jax.jit(jax.vmap(space.sample))(jax.random.split(jax.random.key(0), 400)))
    assert samples.dtype == np.int32 and samples.shape == (400,)
    np.testing.assert_array_equal(np.unique(samples), np.arange(4))
    assert bool(jax.vmap(space.contains)(samples).all())
    for bad in (4, 5, -1, 1.0):
        assert not bool(space.contains(bad))
    assert bool(space.contains(np.int64(3)))
    assert int(env.observation_space().sample(jax.random.key(1))) in range(264)


def test_environment_step_is_the_module_step_and_the_numpy_inverse_cdf():
    domain = domains.make_domain("flagworld")
    env = environment.Environment(domain)
    params = env.default_params
    step = environment.raising(jax.jit(env.step))
    obs, state = env.reset(jax.random.key(0))
    assert int(obs) == int(state.s) == domain.start
    keys = jax.random.split(jax.random.key(5), 50)
    s, rng = domain.start, np.random.default_rng(0)
    for key in keys:
        a = int(rng.integers(4))
        got = jax.tree.map(np.asarray, step(key, state, a, params))
        alone = jax.tree.map(np.asarray, environment.step(key, state, a, params))
        jax.tree.map(np.testing.assert_array_equal, got, alone)
        # The independent answer: the NumPy inverse CDF of the same uniform.
        u = float(jax.random.uniform(key, (), params.cdf.dtype))
        slot = _numpy_slot(domain.probs[s, a], u)
        obs, state, reward, done, info = got
        assert int(info["slot"]) == slot and int(obs) == int(state.s) == domain.succ[s, slot]
        assert float(reward) == pytest.approx(domain.reward[s, slot])
        assert not bool(done) and bool(info["valid"]) == (not domain.reset[s])
        s = int(obs)
    # Eager (unjitted) calls and the default params give the same step.
    key = jax.random.key(9)
    eager = jax.tree.map(np.asarray, env.step(key, state, 2))
    jax.tree.map(np.testing.assert_array_equal, eager, step(key, state, 2, params))


@pytest.mark.parametrize("action", [5, -1, 4])
def test_environment_step_raises_for_an_action_out_of_range(action):
    env = environment.Environment("flagworld")
    _, state = env.reset(jax.random.key(0))
    key = jax.random.key(1)
    message = rf"step: action must be in \[0, 4\), got {action}$"
    with pytest.raises(ValueError, match=message):
        environment.raising(jax.jit(env.step))(key, state, action)
    with pytest.raises(ValueError, match=message):
        environment.raising(jax.jit(env.step))(key, state, jnp.int32(action), env.default_params)
    with pytest.raises(ValueError, match=message):
        env.step(key, state, action)  # eagerly, without raising
    # Batched: the bad action among good ones is reported.
    batched = environment.raising(jax.jit(jax.vmap(env.step, in_axes=(0, None, 0))))
    keys = jax.random.split(key, 3)
    with pytest.raises(ValueError, match=message):
        batched(keys, state, jnp.array([0, action, 3]))
    batched(keys, state, jnp.array([0, 2, 3]))  # all valid: no error


def test_environment_step_raises_for_a_bad_state_or_a_non_integer_action():
    env = environment.Environment("flagworld")
    key, state = jax.random.key(0), environment.EnvState(jnp.int32(1))
    step = environment.raising(jax.jit(env.step))
    with pytest.raises(ValueError, match=r"step: state.s must be in \[0, 264\), got 264$"):
        step(key, environment.EnvState(jnp.int32(264)), 0)
    with pytest.raises(ValueError, match=r"step: action must be a scalar integer, got float32"):
        step(key, state, jnp.float32(1.0))
    with pytest.raises(ValueError, match=r"step: action must be a scalar integer, got int32\[2\]"):
        step(key, state, jnp.array([1, 2]))
    # Without raising, jit refuses to stage the checks instead of stepping silently.
    with pytest.raises(ValueError, match="checkify"):
        jax.jit(env.step)(key, state, 1)


def test_module_step_is_unchecked_and_indexes_as_jax_does():
    """The documented behaviour of the unchecked module functions: 5 clamps to action 3, -1
    counts from the end (action 3)."""
    params = environment.make_params(domains.make_domain("flagworld"))
    keys = jax.random.split(jax.random.key(2), 200)
    step = jax.jit(jax.vmap(environment.step, in_axes=(0, None, None, None)))
    state = environment.EnvState(jnp.int32(100))
    last = np.asarray(step(keys, state, 3, params)[0])
    for action in (5, -1):
        np.testing.assert_array_equal(np.asarray(step(keys, state, action, params)[0]), last)
