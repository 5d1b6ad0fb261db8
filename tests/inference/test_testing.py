"""Tests of `ppl_imitation.inference.testing`, the test-oracle kit.

The exact answers themselves (`ppl_imitation.inference.exact`) are tested in
`tests/inference/test_exact.py`;
here the exact statistics of the draws are checked with a plain NumPy sampler of the
mixture, and the kit's checks must pass the project's functions and that sampler, and fail
four deliberately wrong implementations with messages that name the problem and the entry.
Problems are small and mostly of fixed sizes, so each jitted function compiles a few times.
"""

import functools
import itertools
import re
import subprocess
import sys
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from hypothesis import HealthCheck, given, settings

from ppl_imitation.inference import exact, posterior, testing

ONE_MENTOR = ("homogeneous", "none", "sparse", "extreme")
SIZES = (2, 3, 4)


@pytest.fixture(scope="module")
def one_mentor():
    """Eight one-mentor problems, two of each kind, at fixed sizes."""
    return testing.problem_set(8, kinds=ONE_MENTOR, sizes=SIZES)


@pytest.fixture(scope="module")
def several():
    """Four problems with several mentors: J = 2 and 3, with ⊥ and with action priors."""
    return testing.problem_set(4, kinds=("mentors",), seed=111)


# ---------------------------------------------------------------- problems


def candidate_support(problem):
    """[S, A', T]: the slots each candidate supports."""
    support = problem.prior > 0
    if problem.none_prior is None:
        return support
    return np.concatenate([support, problem.none_prior[:, None] > 0], 1)


@pytest.mark.parametrize("kind", testing.KINDS)
def test_random_problems_are_consistent_and_of_their_kind(kind):
    for seed in range(30):
        problem = testing.random_problem(seed, kind)
        again = testing.random_problem(seed, kind, sizes=problem.prior.shape)
        for x, y in zip(problem, again, strict=True):
            np.testing.assert_array_equal(x, y)  # sizes=(its own sizes) makes it again
        num_mentors, num_states, num_slots = problem.mentor_counts.shape
        num_actions = problem.prior.shape[1]
        assert (
            problem.prior.shape
            == problem.observer_counts.shape
            == (
                num_states,
                num_actions,
                num_slots,
            )
        )
        support = problem.prior > 0
        assert np.all(support.any(-1)) and np.all(problem.observer_counts[~support] == 0)
        assert np.all(problem.mentor_counts >= 0) and np.all(problem.observer_counts >= 0)
        # Some candidate with positive prior probability supports each mentor's successors.
        covers = ~np.any((problem.mentor_counts[:, :, None] > 0) & ~candidate_support(problem), -1)
        if problem.action_prior is not None:
            assert np.all(problem.action_prior > 0)
            np.testing.assert_allclose(problem.action_prior.sum(-1), 1)
        assert np.all(covers.any(-1))
        assert (num_mentors in (2, 3)) == (kind == "mentors")
        assert (problem.none_prior is not None) == (kind == "none") or kind == "mentors"
        if kind == "sparse":
            assert np.any(~support) and np.any(support.sum(-1) == 1)
        if kind == "extreme":
            totals = problem.mentor_counts.sum(-1)
            assert np.all((totals == 0) | ((totals >= 1e4 - 1) & (totals <= 1e6 + 1)))
    extreme = [testing.random_problem(seed, "extreme").mentor_counts.sum(-1) for seed in range(30)]
    assert np.any(np.concatenate(extreme, None) == 0) and np.any(
        np.concatenate(extreme, None) > 1e5
    )


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="^kind:"):
        testing.random_problem(0, "heterogeneous")
    with pytest.raises(ValueError, match="^seed:"):
        testing.random_problem(-1)
    with pytest.raises(ValueError, match="^sizes:"):
        testing.random_problem(0, sizes=(2, 0, 3))
    with pytest.raises(ValueError, match="^kinds:"):
        testing.problems(kinds=("nothing",))
    several = [testing.random_problem(0, "mentors")]
    for check in (testing.check_mentor_weights, testing.check_posterior_moments):
        with pytest.raises(ValueError, match="^problems: problem 0 .* several mentors.*joint=True"):
            check(posterior.mentor_action_posterior, several)
    with pytest.raises(ValueError, match="^problems: problem 0 .* several mentors.*joint=True"):
        testing.check_transition_draws(posterior.sample_dynamics, several, key=jax.random.key(0))
    with pytest.raises(ValueError, match="^false_alarm_rate:"):
        testing.check_transition_draws(
            posterior.sample_dynamics, key=jax.random.key(0), false_alarm_rate=1.0
        )


def test_the_exact_answers_are_those_of_ppl_imitation_exact():
    assert testing.exact_weights is exact.exact_weights
    assert testing.exact_moments is exact.exact_moments
    assert {"exact_weights", "exact_moments"} <= set(testing.__all__)


# ---------------------------------------------------------------- the exact statistics of the draws


def numpy_sampler(
    key, prior, observer_counts, mentor_counts, weights, *, num_samples, coupled=True
):
    """A plain NumPy sampler of the mixture, an outside implementation for the kit."""
    rng = np.random.default_rng(np.asarray(jax.random.key_data(key)))
    alpha = prior + observer_counts
    counts = mentor_counts if mentor_counts.ndim == 3 else mentor_counts[None]
    num_mentors, (num_states, num_actions, _) = len(counts), alpha.shape
    table = np.array(list(itertools.product(range(weights.shape[-1]), repeat=num_mentors)))
    flat = weights.reshape(num_states, -1)
    draws = np.zeros((num_samples,) + alpha.shape)
    for n, s in itertools.product(range(num_samples), range(num_states)):
        k = rng.choice(len(table), p=flat[s] / flat[s].sum(), size=1 if coupled else num_actions)
        for a in range(num_actions):
            assignment = table[k[0] if coupled else k[a]]
            row = alpha[s, a] + sum(counts[j, s] for j in range(num_mentors) if assignment[j] == a)
            on = alpha[s, a] > 0
            draws[n, s, a, on] = rng.dirichlet(row[on]) if on.sum() > 1 else 1.0
    return draws


@pytest.mark.parametrize("coupled", [True, False])
def test_a_numpy_sampler_passes_and_fails_the_other_joint(several, coupled):
    # Checks the kit's exact statistics (E[D], E[D²], E[D^a D^b], coupled or factored) with a
    # sampler that shares no code with it or with ppl_imitation.inference.posterior.
    # Problems where the two joints differ most (the product of the rows' weights and of their
    # mean shifts is large): the effect is 0.23-0.25 standard deviations of one draw.
    problems = [testing.random_problem(11, "homogeneous", sizes=SIZES)]
    problems += [testing.random_problem(seed, "mentors") for seed in (1, 11)]
    sampler = functools.partial(numpy_sampler, coupled=coupled)
    check = functools.partial(
        testing.check_transition_draws, sampler, problems, key=jax.random.key(1), joint=True
    )
    check(num_draws=3000, coupled=coupled)
    with pytest.raises(AssertionError, match=r"D\[state \d, action \d, slot \d\]·D\["):
        check(num_draws=3000, coupled=not coupled)


# ---------------------------------------------------------------- the project's functions pass


def test_project_weights_and_moments_pass(one_mentor, several):
    # One mentor by default ([S, T] counts); joint=True passes [J, S, T] counts, J = 1 too.
    testing.check_mentor_weights(posterior.mentor_action_posterior, one_mentor)
    testing.check_mentor_weights(posterior.joint_mentor_posterior, one_mentor + several, joint=True)
    testing.check_posterior_moments(posterior.posterior_moments, one_mentor)
    testing.check_posterior_moments(posterior.posterior_moments, one_mentor + several, joint=True)


@pytest.mark.parametrize("coupled", [True, False])
def test_project_draws_pass(one_mentor, several, coupled):
    sampler = functools.partial(posterior.sample_dynamics, coupled=coupled)
    testing.check_transition_draws(
        sampler, one_mentor + several, key=jax.random.key(2), joint=True, coupled=coupled
    )


@settings(
    max_examples=12, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(testing.problems(kinds=ONE_MENTOR, sizes=SIZES))
def test_project_weights_pass_on_hypothesis_problems(problem):
    testing.check_mentor_weights(posterior.mentor_action_posterior, [problem])
    testing.check_posterior_moments(posterior.posterior_moments, [problem])


def test_float32_weights_fail_extreme_counts_and_pass_the_agents_counts():
    """docs/testing.md: at about 2 x 10^5 mentor moves at a state float32 weights miss the
    tolerance and float64 meets it; at the few thousand moves per state that agents see,
    float32 meets it (extreme problems with each state's mentor counts scaled to 5,000)."""
    found = testing.random_problem(31107, kind="extreme", sizes=(1, 4, 3))
    with pytest.raises(AssertionError, match="weights"):
        testing.check_mentor_weights(posterior.mentor_action_posterior, [found])
    with jax.enable_x64(True):
        testing.check_mentor_weights(posterior.mentor_action_posterior, [found])
    scaled = []
    for problem in testing.problem_set(12, kinds=("extreme",), seed=7):
        totals = problem.mentor_counts.sum(-1, keepdims=True)
        counts = np.floor(problem.mentor_counts * 5000 / np.maximum(totals, 1))
        scaled.append(problem._replace(mentor_counts=counts))
    assert max(p.mentor_counts.sum(-1).max() for p in scaled) > 4000
    testing.check_mentor_weights(posterior.mentor_action_posterior, scaled)


# ---------------------------------------------------------------- the false-alarm rate


def test_false_alarm_rate_is_at_most_the_stated_one():
    # 200 checks of the correct sampler at a stated rate of 0.2: under the claim, the number
    # of alarms is at most Binomial(200, 0.2), which exceeds 69 with probability < 1e-6
    # (Bernstein and Bonferroni are conservative, so far fewer are expected).
    problems = testing.problem_set(3, kinds=("homogeneous", "none", "sparse"), sizes=SIZES)
    rate, repetitions = 0.2, 200
    limit = scipy.stats.binom.isf(1e-6, repetitions, rate)
    alarms = 0
    for r in range(repetitions):
        try:
            testing.check_transition_draws(
                posterior.sample_dynamics,
                problems,
                key=jax.random.key(1000 + r),
                num_draws=400,
                false_alarm_rate=rate,
            )
        except AssertionError:
            alarms += 1
    assert alarms <= limit, alarms  # measured: see the report


# ---------------------------------------------------------------- wrong implementations fail


def wrong_beta_term(prior, observer_counts, mentor_counts, *, action_prior=None, none_prior=None):
    """Eq. 4 with log L(a) = log B(alpha_a + c) only: the prior's log B(alpha_a) is dropped."""
    alpha = prior + observer_counts
    if none_prior is not None:
        alpha = jnp.concatenate([alpha, none_prior[:, None]], 1)
    support = alpha > 0
    x = jnp.where(support, alpha + mentor_counts[:, None], 1.0)
    log_b = jnp.sum(jnp.where(support, jax.scipy.special.gammaln(x), 0), -1)
    log_b -= jax.scipy.special.gammaln(jnp.sum(jnp.where(support, x, 0), -1))
    log_prior = 0.0 if action_prior is None else jnp.log(action_prior)
    return jax.nn.softmax(log_b + log_prior, -1)


def none_ignored(prior, observer_counts, mentor_counts, *, action_prior=None, none_prior=None):
    """Weights over the observer's actions only, with 0 for ⊥ (as if it were not there)."""
    if action_prior is not None and none_prior is not None:
        action_prior = action_prior[..., :-1] / action_prior[..., :-1].sum(-1, keepdims=True)
    weights = posterior.mentor_action_posterior(
        prior, observer_counts, mentor_counts, action_prior=action_prior
    )
    if none_prior is None:
        return weights
    return jnp.concatenate([weights, jnp.zeros(weights.shape[:-1] + (1,))], -1)


def within_variance_only(prior, observer_counts, mentor_counts, weights):
    """Eq. 3 moments whose variance leaves out the spread of the component means."""
    mean, _ = posterior.posterior_moments(prior, observer_counts, mentor_counts, weights)
    alpha = prior + observer_counts
    w = weights[:, : alpha.shape[1], None]
    var = 0.0
    for p, c in [(w, jnp.where(alpha > 0, alpha + mentor_counts[:, None], 0)), (1 - w, alpha)]:
        m = c / c.sum(-1, keepdims=True)
        var += p * m * (1 - m) / (c.sum(-1, keepdims=True) + 1)
    return mean, var


def assert_names_what_a_user_needs(error, name, entry):
    message = str(error.value)
    assert message.startswith(f"{name}: ")
    assert "problems fail; problem " in message and "kind=" in message and "seed=" in message
    assert entry in message and "expected " in message and ", got " in message
    assert "make it again: ppl_imitation.testing.random_problem(" in message
    call = message.rsplit("make it again: ppl_imitation.testing.", 1)[1]
    problem = eval(call, {"random_problem": testing.random_problem})
    assert isinstance(problem, testing.Problem)  # the line makes the problem again


def test_a_wrong_beta_term_fails(one_mentor):
    with pytest.raises(AssertionError) as error:
        testing.check_mentor_weights(wrong_beta_term, one_mentor)
    assert_names_what_a_user_needs(error, "check_mentor_weights", "weights[state ")


def test_ignoring_none_of_the_above_fails(one_mentor):
    with pytest.raises(AssertionError) as error:
        testing.check_mentor_weights(none_ignored, one_mentor)
    assert_names_what_a_user_needs(error, "check_mentor_weights", ", action ⊥]: expected ")
    assert "kind='none'" in str(error.value) and "with ⊥" in str(error.value)


def test_factored_draws_fail_where_the_coupled_joint_is_asked_for(one_mentor):
    factored = functools.partial(posterior.sample_dynamics, coupled=False)
    with pytest.raises(AssertionError) as error:
        testing.check_transition_draws(factored, one_mentor, key=jax.random.key(3))
    assert_names_what_a_user_needs(error, "check_transition_draws (coupled joint)", "]·D[state ")
    assert "standard errors; alarm beyond ±" in str(error.value)


def test_a_variance_without_the_mixture_spread_fails(one_mentor):
    with pytest.raises(AssertionError) as error:
        testing.check_posterior_moments(
            within_variance_only, [p for p in one_mentor if p.kind == "homogeneous"]
        )
    assert_names_what_a_user_needs(error, "check_posterior_moments", "var[state ")


def test_errors_and_shapes_of_the_function_are_reported(one_mentor):
    def raises(prior, observer_counts, mentor_counts):
        raise RuntimeError("not implemented")

    with pytest.raises(
        AssertionError,
        match=r"problem 0 \(kind='homogeneous'.*raises raised RuntimeError: not implemented",
    ):
        testing.check_mentor_weights(raises, one_mentor)
    with pytest.raises(AssertionError, match=r"weights: expected shape \(2, 3\), got \(2, 2\)"):
        testing.check_mentor_weights(lambda p, o, m, **_: np.full((2, 2), 0.5), one_mentor[:1])
    with pytest.raises(
        AssertionError, match=r"draws: expected rows summing to 1; draw 0 at state 0, action 0"
    ):
        testing.check_transition_draws(
            lambda key, p, *_, num_samples: np.full((num_samples,) + p.shape, 0.1),
            one_mentor[:1],
            key=jax.random.key(0),
        )


def normalised_over_the_states(prior, observer_counts, mentor_counts, **options):
    """Eq. 4 weights normalised over the wrong axis (the states, not the candidates)."""
    weights = posterior.mentor_action_posterior(prior, observer_counts, mentor_counts, **options)
    return weights / weights.sum(0, keepdims=True)


def test_weights_that_are_not_a_distribution_are_reported_first():
    # On one state, every weight normalised over the states is 1 (the sum is the number of
    # candidates, 3 here) or 0 / 0 where the candidate cannot have produced the counts.
    one_state = testing.random_problem(0, "homogeneous", sizes=(1, 3, 4))
    with pytest.raises(AssertionError) as error:
        testing.check_mentor_weights(normalised_over_the_states, [one_state])
    lines = str(error.value).splitlines()
    assert lines[0].startswith("check_mentor_weights: 1 of 1 problems fail; problem 0 (kind=")
    assert lines[1] == (
        "  weights: expected finite, non-negative entries summing to 1 over the candidates at "
        "every state (to 1e-05); 1 of 1 states are not, first state 0: they sum to 3"
    )
    sparse = testing.problem_set(40, kinds=("sparse",), sizes=(1, 3, 4))
    impossible = next(  # a candidate that does not support the mentor's counts
        p for p in sparse if np.any((p.mentor_counts[0][:, None] > 0) & ~candidate_support(p))
    )
    with pytest.raises(AssertionError) as error:
        testing.check_mentor_weights(normalised_over_the_states, [impossible])
    assert "they sum to nan, with weights[state 0, action " in str(error.value)
    assert "] = nan" in str(error.value)
    with pytest.raises(
        AssertionError, match=r"they sum to 1, with weights\[state 0, action 0\] = -0.5\n"
    ):
        testing.check_mentor_weights(lambda *_, **__: np.array([[-0.5, 1.0, 0.5]]), [one_state])


def test_the_message_says_how_entries_are_ordered_and_shows_the_largest_error():
    # Two moments off: the mean by more, the variance by more tolerances; the variance comes
    # first and the header gives the mean's error as the largest.
    problem = testing.random_problem(0, "homogeneous", sizes=SIZES)
    mean, var = testing.exact_moments(problem)
    rtol, atol = 1e-4, 1e-9  # the check's defaults
    m, v = (0, 0, 0), (1, 2, 3)
    mean_error, var_error = 10 * (atol + rtol * mean[m]), 100 * (atol + rtol * var[v])
    assert var_error < mean_error  # a precondition of the test

    def off(prior, observer_counts, mentor_counts, weights):
        got_mean, got_var = mean.copy(), var.copy()
        got_mean[m] += mean_error
        got_var[v] += var_error
        return got_mean, got_var

    with pytest.raises(AssertionError) as error:
        testing.check_posterior_moments(off, [problem])
    lines = str(error.value).splitlines()
    assert lines[0].endswith(
        f", 2 entries off, the largest absolute error {mean_error:.2g}; "
        "worst first by |got - expected| / tolerance:"
    )
    assert lines[1].startswith("  var[state 1, action 2, slot 3]: expected ")
    assert lines[2].startswith("  mean[state 0, action 0, slot 0]: expected ")


# ---------------------------------------------------------------- the docs example

MY_POSTERIOR = '''"""One mentor's Eq. 3-4 in plain NumPy, as an outsider writes them (no code of the
kit or of ppl_imitation.inference.posterior)."""

import jax
import numpy as np
from scipy.special import gammaln, logsumexp


def weights(prior, observer_counts, mentor_counts, *, none_prior=None, action_prior=None):
    alpha = prior + observer_counts  # [S, A, T]
    if none_prior is not None:
        alpha = np.concatenate([alpha, none_prior[:, None]], 1)
    c, on = mentor_counts[:, None], alpha > 0
    a = np.where(on, alpha, 1.0)
    log_l = np.sum(np.where(on, gammaln(a + c) - gammaln(a), 0.0), -1)
    log_l -= gammaln(alpha.sum(-1) + c.sum(-1)) - gammaln(alpha.sum(-1))
    log_l = np.where(np.any((c > 0) & ~on, -1), -np.inf, log_l)
    if action_prior is not None:
        log_l = log_l + np.log(action_prior)
    return np.exp(log_l - logsumexp(log_l, -1, keepdims=True))


def _dirichlet_moments(concentration):
    total = concentration.sum(-1, keepdims=True)
    mean = concentration / total
    return mean, mean * (1 - mean) / (total + 1)


def moments(prior, observer_counts, mentor_counts, weights):
    alpha = prior + observer_counts
    w = weights[:, : alpha.shape[1], None]  # the ⊥ column gives no row the counts
    m1, v1 = _dirichlet_moments(np.where(alpha > 0, alpha + mentor_counts[:, None], 0.0))
    m0, v0 = _dirichlet_moments(alpha)
    mean = w * m1 + (1 - w) * m0
    return mean, w * v1 + (1 - w) * v0 + w * (1 - w) * (m1 - m0) ** 2


def sample(key, prior, observer_counts, mentor_counts, weights, *, num_samples):
    rng = np.random.default_rng(np.asarray(jax.random.key_data(key)))
    alpha = prior + observer_counts
    draws = np.zeros((num_samples,) + alpha.shape)
    for s, a in np.ndindex(alpha.shape[:2]):
        if a == 0:  # one mentor action per state, shared by its rows
            k = rng.choice(weights.shape[-1], num_samples, p=weights[s] / weights[s].sum())
        on = alpha[s, a] > 0
        if on.sum() == 1:
            draws[:, s, a, on] = 1.0
            continue
        given = rng.dirichlet(alpha[s, a, on] + mentor_counts[s, on], num_samples)
        alone = rng.dirichlet(alpha[s, a, on], num_samples)
        draws[:, s, a, on] = np.where((k == a)[:, None], given, alone)
    return draws
'''


def docs_test_file():
    """The fenced python block after "This is the whole test file:" in docs/testing.md."""
    text = (Path(__file__).parents[2] / "docs" / "testing.md").read_text()
    found = re.search(r"This is the whole test file:\n\n```python\n(.*?)```", text, re.S)
    assert found, "docs/testing.md: no python block after 'This is the whole test file:'"
    return found.group(1)


def test_the_docs_test_file_passes_a_numpy_one_mentor_implementation(tmp_path):
    # The docs' file as a user runs it (pytest, from their folder), on the plain NumPy
    # one-mentor functions above. Hypothesis's built-in "ci" profile (derandomize=True)
    # fixes the examples here and on a CI machine alike, where it is loaded by itself and
    # a --hypothesis-seed would be a warning, an error under -W error.
    (tmp_path / "my_posterior.py").write_text(MY_POSTERIOR)
    (tmp_path / "test_my_posterior.py").write_text(docs_test_file())
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-W", "error"]
    command += ["--hypothesis-profile=ci", "test_my_posterior.py"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert "2 passed" in result.stdout


@pytest.mark.slow
def test_the_docs_example_passes_the_project_functions(monkeypatch):
    # docs/testing.md's pytest file, run on the project's functions as `my_posterior`.
    module = types.ModuleType("my_posterior")
    module.weights = posterior.mentor_action_posterior
    module.moments = posterior.posterior_moments
    module.sample = posterior.sample_dynamics
    monkeypatch.setitem(sys.modules, "my_posterior", module)
    namespace = {}
    exec(docs_test_file(), namespace)
    tests = [f for name, f in namespace.items() if name.startswith("test_")]
    assert len(tests) == 2
    for test in tests:
        test()
