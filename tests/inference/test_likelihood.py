"""Tests of `ppl_imitation.inference.likelihood`, the mentor's likelihood of Eq. 4, exact and by the
Eq. 5 estimator, against independent answers (a Monte Carlo integral, scipy's
Dirichlet-multinomial, NumPy Dirichlet draws). Rerun in float64 by
`tests/inference/test_posterior.py::test_module_passes_in_float64`.
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from scipy.special import gammaln, logsumexp

from ppl_imitation.inference import likelihood
from tests.inference.test_posterior import ATOL, RTOL, make_problem, np_log_beta


@pytest.fixture(scope="module")
def problem():
    return make_problem()


def test_log_marginal_likelihood_matches_monte_carlo_integral():
    rng = np.random.default_rng(1)
    alpha = np.array([1.5, 0.7, 2.0, 0.0])
    counts = np.array([2.0, 1.0, 3.0, 0.0])
    num_draws = 400_000
    theta = rng.dirichlet(alpha[:3], num_draws)
    integrand = np.prod(theta ** counts[:3], -1)
    estimate, se = integrand.mean(), integrand.std() / np.sqrt(num_draws)
    exact = np.exp(float(likelihood.log_marginal_likelihood(alpha, counts)))
    assert abs(exact - estimate) < 4 * se, (exact, estimate, se)


def test_log_marginal_likelihood_matches_dirichlet_multinomial(problem):
    prior, observer_counts, mentor_counts = problem
    alpha = prior + observer_counts
    counts = mentor_counts[:, None, :] * (alpha > 0)
    log_l = np.asarray(likelihood.log_marginal_likelihood(alpha, counts), float)
    # scipy's pmf of the count vector = L times the multinomial coefficient.
    supported = alpha > 0
    for index in np.ndindex(alpha.shape[:-1]):
        s = supported[index]
        log_pmf = scipy.stats.dirichlet_multinomial.logpmf(
            counts[index][s], alpha[index][s], counts[index].sum()
        )
        n = counts[index][s]
        log_coefficient = gammaln(n.sum() + 1) - gammaln(n + 1).sum()
        np.testing.assert_allclose(log_l[index], log_pmf - log_coefficient, rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(
        likelihood.log_marginal_likelihood(alpha, mentor_counts[:, None, :])[0, 1], -np.inf
    )


def test_wide_rows_eq5_estimator_has_the_per_slot_distribution():
    # Rows wider than EQ5_CHUNK draw θ only at the mentor's slots, in chunks, plus one Gamma
    # for the rest of the row. Its log L̂ must have the law of the per-slot estimator
    # (NumPy Dirichlet draws), and L̂ is unbiased for L.
    num_slots, num_samples, reps = 40, 10, 3000
    assert num_slots > likelihood.EQ5_CHUNK
    rng = np.random.default_rng(0)
    alpha = np.zeros((2, 3, num_slots))
    alpha[:, 0, :30] = 1
    alpha[:, 1] = rng.integers(1, 5, (2, num_slots))
    alpha[:, 2, 5:] = 0.5  # slot 0 unsupported: ruled out where the mentor reached it
    counts = np.zeros((2, num_slots))
    counts[0, np.r_[0, 3, 7:25]] = rng.integers(1, 4, 20)  # 20 slots: two chunks
    counts[1, [6, 10, 29]] = [2, 1, 5]  # one chunk, beside a state needing two
    draw = jax.jit(jax.vmap(lambda key: likelihood.log_likelihood_sampled(
        key, jnp.asarray(alpha, jnp.float32), jnp.asarray(counts, jnp.float32), num_samples
    )))  # fmt: skip
    got = np.asarray(draw(jax.random.split(jax.random.key(4), reps)), float)
    assert np.all(got[:, 0, 2] == -np.inf) and np.all(np.isfinite(np.delete(got, 2, -1)[:, 0]))
    for s, a in itertools.product(range(2), range(3)):
        if s == 0 and a == 2:
            continue
        support = alpha[s, a] > 0
        theta = rng.dirichlet(alpha[s, a, support], size=(reps, num_samples))
        log_terms = np.sum(counts[s, support] * np.log(theta), -1)
        expected = logsumexp(log_terms, -1) - np.log(num_samples)
        assert scipy.stats.ks_2samp(got[:, s, a], expected).pvalue > 1e-3, (s, a)
        log_l = np_log_beta(alpha[s, a] + counts[s]) - np_log_beta(alpha[s, a])
        ratio = np.exp(got[:, s, a] - log_l)
        assert abs(ratio.mean() - 1) < 4 * ratio.std() / np.sqrt(reps), (s, a, ratio.mean())
