"""Tests of `ppl_imitation.inference.posterior`: the sampled weights of the Eq. 5 estimator,
the posterior's moments and draws, and the cases they reduce to, against the independent
answers of `tests/inference/test_posterior.py` (its NumPy references, problems and
tolerances). Rerun in float64 by `tests/inference/test_posterior.py::test_module_passes_in_float64`
(all but its `FLOAT32_ONLY`).
"""

import functools

import jax
import numpy as np
import pytest
import scipy.stats

from ppl_imitation.inference import posterior
from tests.inference import test_posterior
from tests.inference.test_posterior import (
    ATOL,
    RTOL,
    X64,
    assert_moments_within_se,
    make_problem,
    np_components,
    np_dirichlet_moments,
    np_log_beta,
    np_mixture_moments,
    two_mentor_problem,
)

problem = test_posterior.problem  # the fixture: the 3-state problem of `make_problem`


# ---------------------------------------------------------------- 1. the Eq. 5 estimator


def sampled_weights(keys, *args, num_samples):
    draw = functools.partial(
        posterior.mentor_action_posterior, method="sampled", num_samples=num_samples
    )
    return np.asarray(jax.vmap(lambda key: draw(*args, key=key))(keys), float)


def test_sampled_weights_converge_to_exact():
    prior = np.ones((2, 3))
    observer_counts = np.array([[0.0, 0.0, 0.0], [3.0, 2.0, 1.0]])
    mentor_counts = np.array([12.0, 8.0, 4.0])
    exact = np.asarray(posterior.mentor_action_posterior(prior, observer_counts, mentor_counts))
    # Delta method: L̂_a has relative variance r_a² / K, r_a² = B(α+2c) B(α) / B(α+c)² - 1.
    alpha = prior + observer_counts
    r2 = (
        np.exp(
            np_log_beta(alpha + 2 * mentor_counts)
            + np_log_beta(alpha)
            - 2 * np_log_beta(alpha + mentor_counts)
        )
        - 1
    )
    errors = {}
    for num_samples, num_keys in [(10, 400), (10_000, 20)]:
        keys = jax.random.split(jax.random.key(0), num_keys)
        w = sampled_weights(keys, prior, observer_counts, mentor_counts, num_samples=num_samples)
        errors[num_samples] = np.abs(w - exact).mean()
    sd = exact * np.sqrt(((1 - exact) ** 2 * r2 + exact[::-1] ** 2 * r2[::-1]) / 10_000)
    assert np.all(np.abs(w - exact) < 4 * sd), (w.mean(0), exact, sd)
    # error ∝ K^-1/2: 10 -> 10^4 should shrink it about 30-fold.
    assert errors[10] > 10 * errors[10_000], errors


def test_sampled_weights_are_biased_in_log_space_at_ten_samples():
    # A diffuse action against one whose observer data match the mentor: Jensen makes
    # E[log L̂] < log L, far more for the diffuse action, so the log-odds are pulled down.
    prior = np.ones((2, 3))
    observer_counts = np.array([[0.0, 0.0, 0.0], [30.0, 20.0, 10.0]])
    mentor_counts = np.array([60.0, 40.0, 20.0])
    exact = np.asarray(posterior.mentor_action_posterior(prior, observer_counts, mentor_counts))
    keys = jax.random.split(jax.random.key(1), 400)
    w = sampled_weights(keys, prior, observer_counts, mentor_counts, num_samples=10)
    log_odds_error = np.log(w[:, 0] / w[:, 1]) - np.log(exact[0] / exact[1])
    bias, se = log_odds_error.mean(), log_odds_error.std() / np.sqrt(len(keys))
    assert bias + 4 * se < 0, (bias, se)  # measured: about -4 ± 0.3


def test_sampled_weights_need_no_data_to_be_exact(problem):
    prior, observer_counts, _ = problem
    no_data = np.zeros(prior.shape[:-2] + prior.shape[-1:])
    action_prior = np.array([0.5, 0.2, 0.3])
    weights = posterior.mentor_action_posterior(
        prior,
        observer_counts,
        no_data,
        action_prior=action_prior,
        method="sampled",
        key=jax.random.key(0),
    )
    np.testing.assert_allclose(weights, np.broadcast_to(action_prior, weights.shape), rtol=RTOL)


# ---------------------------------------------------------------- 2. moments and sampling


def test_posterior_moments_match_numpy_mixture(problem):
    prior, observer_counts, mentor_counts = problem
    none_prior = np.full(mentor_counts.shape, 0.5)
    for kwargs in [{}, {"none_prior": none_prior}]:
        weights = posterior.mentor_action_posterior(prior, observer_counts, mentor_counts, **kwargs)
        mean, var = posterior.posterior_moments(prior, observer_counts, mentor_counts, weights)
        expected_mean, expected_var = np_mixture_moments(
            prior + observer_counts, mentor_counts, np.asarray(weights, float)
        )
        np.testing.assert_allclose(mean, expected_mean, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(var, expected_var, rtol=1e-8 if X64 else 1e-4, atol=ATOL)


def test_posterior_moments_with_two_mentors_match_enumeration():
    prior, observer_counts, mentors = two_mentor_problem()
    joint = posterior.joint_mentor_posterior(prior, observer_counts, mentors)
    mean, var = posterior.posterior_moments(prior, observer_counts, mentors, joint)
    p, means, variances = np_components(prior + observer_counts, mentors, np.asarray(joint))
    p = p[..., None, None]
    expected_mean = np.sum(p * means, -3)
    expected_var = np.sum(p * (variances + means**2), -3) - expected_mean**2
    np.testing.assert_allclose(mean, expected_mean, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(var, expected_var, rtol=1e-8 if X64 else 1e-4, atol=ATOL)


@functools.cache
def monte_carlo_case(case, coupled, num_samples=20_000, packed=False):
    """(prior, observer_counts, mentor_counts [J, S, T], weights, draws), drawn once."""
    if case == "two":
        prior, observer_counts, mentors = two_mentor_problem()
        weights = posterior.joint_mentor_posterior(prior, observer_counts, mentors)
    else:
        prior, observer_counts, mentors = make_problem()
        none_prior = np.full(mentors.shape, 0.5) if case == "none" else None
        weights = posterior.mentor_action_posterior(
            prior, observer_counts, mentors, none_prior=none_prior
        )
    draws = posterior.sample_dynamics(
        jax.random.key(2),
        prior,
        observer_counts,
        mentors,
        weights,
        num_samples=num_samples,
        coupled=coupled,
        support=posterior.supported_entries(prior) if packed else None,
    )
    assert draws.shape == (num_samples,) + prior.shape
    mentors = mentors if case == "two" else mentors[None]
    return prior, observer_counts, mentors, np.asarray(weights), np.asarray(draws, float)


CASES = ["one", "none", "two"]  # one mentor, one mentor with ⊥, two mentors


@pytest.mark.parametrize(
    "coupled, packed",
    [(True, False), (False, False), (True, True)],
    ids=["coupled", "factored", "packed"],
)
@pytest.mark.parametrize("case", CASES)
def test_sample_dynamics_moments_match_posterior_moments(case, coupled, packed):
    # packed: `support=` draws the Gammas at the supported entries alone, one sample at a
    # time; another random stream, the same distribution.
    prior, observer_counts, mentors, weights, draws = monte_carlo_case(case, coupled, packed=packed)
    mentor_counts = mentors if case == "two" else mentors[0]
    mean, var = posterior.posterior_moments(prior, observer_counts, mentor_counts, weights)
    assert_moments_within_se(draws, mean, var)
    np.testing.assert_array_equal(draws[..., prior == 0], 0.0)
    np.testing.assert_array_equal(draws[:, 2, 0], np.broadcast_to([0, 1, 0, 0], (len(draws), 4)))
    np.testing.assert_allclose(draws.sum(-1), 1.0, rtol=1e-12 if X64 else 1e-5)


@pytest.mark.parametrize("a, b", [(0.05, 0.3), (0.7, 2.5), (3.0, 1.0), (1e3, 2e3)])
def test_sampled_rows_follow_the_dirichlet(a, b):
    # With no data a two-slot row is Beta(a, b): the whole distribution, not only moments.
    prior = np.array([[a, b]])
    zeros = np.zeros_like(prior)
    draws = posterior.sample_dynamics(
        jax.random.key(3), prior, zeros, zeros[0], np.ones(1), num_samples=20_000
    )
    p_value = scipy.stats.kstest(np.asarray(draws[:, 0, 0], float), scipy.stats.beta(a, b).cdf)
    assert p_value.pvalue > 1e-3, p_value


def test_packed_draws_need_the_prior_support():
    prior, observer_counts, mentors = make_problem()
    weights = posterior.mentor_action_posterior(prior, observer_counts, mentors)
    draw = functools.partial(
        posterior.sample_dynamics, jax.random.key(0), prior, observer_counts, mentors, weights,
        num_samples=2,
    )  # fmt: skip
    with pytest.raises(ValueError, match="support: expected supported_entries"):
        draw(support=posterior.supported_entries(prior)[1:])
    with pytest.raises(ValueError, match="support: expected a 1-D integer array"):
        draw(support=np.ones(3))


# ---------------------------------------------------------------- 3. reduces-to cases


def test_no_mentor_data_reduces_to_dirichlet_posterior(problem):
    prior, observer_counts, _ = problem
    no_data = np.zeros(prior.shape[:-2] + prior.shape[-1:])
    action_prior = np.array([0.5, 0.2, 0.3])
    weights = posterior.mentor_action_posterior(
        prior, observer_counts, no_data, action_prior=action_prior
    )
    np.testing.assert_allclose(weights, np.broadcast_to(action_prior, weights.shape), rtol=RTOL)
    mean, var = posterior.posterior_moments(prior, observer_counts, no_data, weights)
    expected_mean, expected_var = np_dirichlet_moments(prior + observer_counts)
    np.testing.assert_allclose(mean, expected_mean, rtol=RTOL)
    np.testing.assert_allclose(var, expected_var, rtol=RTOL, atol=ATOL)


def test_single_action_reduces_to_full_pooling(problem):
    prior, observer_counts, mentor_counts = problem
    prior, observer_counts = prior[1:2, :1], observer_counts[1:2, :1]
    mentor_counts = mentor_counts[1:2]
    weights = posterior.mentor_action_posterior(prior, observer_counts, mentor_counts)
    np.testing.assert_array_equal(weights, 1.0)
    mean, var = posterior.posterior_moments(prior, observer_counts, mentor_counts, weights)
    pooled = prior + observer_counts + mentor_counts[:, None, :] * (prior > 0)
    expected_mean, expected_var = np_dirichlet_moments(pooled)
    np.testing.assert_allclose(mean, expected_mean, rtol=RTOL)
    np.testing.assert_allclose(var, expected_var, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("case", CASES)
def test_coupled_and_factored_share_marginals_but_not_joints(case):
    # The marginals are checked above. Given the assignment k, rows are independent, so
    # under the coupled draw Cov(D^a_t, D^b_t) = Σ_k p_k m_k^a m_k^b - m^a m^b for a != b at
    # one state; the factored draw makes every row independent.
    prior, observer_counts, mentors, weights, _ = monte_carlo_case(case, True)
    p, means, _ = np_components(prior + observer_counts, mentors, weights)
    mean = np.einsum("sk,skat->sat", p, means)
    exact = np.einsum("sk,skat,skbt->sabt", p, means, means)
    exact -= np.einsum("sat,sbt->sabt", mean, mean)
    pairs = ~np.eye(prior.shape[-2], dtype=bool)[None, :, :, None]  # a != b
    for coupled, expected in [(True, exact), (False, 0.0)]:
        draws = monte_carlo_case(case, coupled)[-1]
        centred = draws - draws.mean(0)
        product = np.einsum("nsat,nsbt->nsabt", centred, centred)
        estimate, se = product.mean(0), product.std(0) / np.sqrt(len(draws))
        within = np.abs(estimate - expected) <= 4 * se + 1e-7
        assert np.all(within | ~pairs), (coupled, np.argwhere(~within & pairs))
        if coupled:
            assert np.max(np.abs(exact) * pairs / (se + 1e-12)) > 20  # clearly not independent
