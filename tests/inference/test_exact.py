"""Tests of `ppl_imitation.inference.exact`, the test-oracle kit's exact closed form.

The exact weights are checked against SciPy's Dirichlet-multinomial (one mentor) and the
chain rule of the marginal likelihood (several mentors), the exact moments against SciPy's
Dirichlet moments of the Eq. 3 mixture. The kit's checks built on them are tested in
`tests/inference/test_testing.py`, whose problems these tests share.
"""

import itertools

import numpy as np
import scipy.stats
from scipy.special import gammaln

from ppl_imitation.inference import exact, testing
from tests.inference import test_testing

one_mentor = test_testing.one_mentor  # the fixture: eight one-mentor problems, fixed sizes


def test_exact_weights_match_scipy_dirichlet_multinomial(one_mentor):
    # w(a) ∝ P(a) DirMult(c; alpha_a) over the slots alpha_a supports (the multinomial
    # coefficient of c is the same for every candidate), 0 when c falls outside them.
    for problem in one_mentor:
        alpha = problem.prior + problem.observer_counts
        candidates = (
            alpha
            if problem.none_prior is None
            else np.concatenate([alpha, problem.none_prior[:, None]], 1)
        )
        counts = problem.mentor_counts[0]
        for s in range(len(alpha)):
            log_w = []
            for row in candidates[s]:
                if np.any((counts[s] > 0) & (row == 0)):
                    log_w.append(-np.inf)
                    continue
                on = row > 0
                dist = scipy.stats.dirichlet_multinomial(row[on], counts[s, on].sum())
                log_w.append(dist.logpmf(counts[s, on]))
            log_w = np.array(log_w)
            if problem.action_prior is not None:
                log_w += np.log(problem.action_prior[0, s])
            expected = np.exp(log_w - log_w.max()) / np.exp(log_w - log_w.max()).sum()
            np.testing.assert_allclose(
                exact.exact_weights(problem)[s], expected, rtol=1e-9, atol=1e-300
            )


def log_sequence_likelihood(alpha, counts):
    """log P(one ordered sequence with these counts | Dir(alpha)), from SciPy's pmf."""
    if np.any((counts > 0) & (alpha == 0)):
        return -np.inf
    on = alpha > 0
    if counts.sum() == 0:
        return 0.0
    pmf = scipy.stats.dirichlet_multinomial(alpha[on], counts[on].sum()).logpmf(counts[on])
    return pmf - (gammaln(counts.sum() + 1) - gammaln(counts + 1).sum())


def test_exact_joint_weights_follow_the_chain_rule():
    # Two mentors on one action: L(c1 + c2 | alpha) = L(c1 | alpha) L(c2 | alpha + c1), the
    # second mentor's sequence predicted after the first's (pooling written another way).
    for seed in range(8):
        problem = testing.random_problem(seed, "mentors")
        alpha = problem.prior + problem.observer_counts
        counts = problem.mentor_counts
        num_mentors, num_actions = len(counts), alpha.shape[1]
        num_choices = num_actions + (problem.none_prior is not None)
        expected = np.zeros((len(alpha),) + (num_choices,) * num_mentors)
        for s, assignment in itertools.product(
            range(len(alpha)), itertools.product(range(num_choices), repeat=num_mentors)
        ):
            log_p, seen = 0.0, np.where(alpha[s] > 0, alpha[s], 0.0)
            for j, a in enumerate(assignment):
                if problem.action_prior is not None:
                    log_p += np.log(problem.action_prior[j, s, a])
                if a == num_actions:
                    log_p += log_sequence_likelihood(problem.none_prior[s], counts[j, s])
                else:
                    log_p += log_sequence_likelihood(seen[a], counts[j, s])
                    seen[a] = np.where(seen[a] > 0, seen[a] + counts[j, s], 0.0)
            expected[(s,) + assignment] = log_p
        flat = expected.reshape(len(alpha), -1)
        flat = np.exp(flat - flat.max(-1, keepdims=True))
        expected = (flat / flat.sum(-1, keepdims=True)).reshape(expected.shape)
        np.testing.assert_allclose(exact.exact_weights(problem), expected, rtol=1e-9, atol=1e-300)


def test_exact_moments_match_scipy_dirichlet_mixture(one_mentor):
    # Eq. 3 per row: w(a) Dir(alpha_a + c) + (1 - w(a)) Dir(alpha_a), on the supported slots.
    for problem in one_mentor:
        alpha = problem.prior + problem.observer_counts
        weights = exact.exact_weights(problem)
        mean, var = exact.exact_moments(problem)
        counts = problem.mentor_counts[0]
        for s, a in np.ndindex(alpha.shape[:2]):
            on = alpha[s, a] > 0
            assert np.all(mean[s, a, ~on] == 0) and np.all(var[s, a, ~on] == 0)
            if on.sum() == 1:
                np.testing.assert_allclose(mean[s, a, on], 1.0, rtol=1e-14)  # a point mass
                np.testing.assert_allclose(var[s, a, on], 0.0, atol=1e-15)
                continue
            moments = [
                (scipy.stats.dirichlet.mean(x), scipy.stats.dirichlet.var(x))
                for x in (alpha[s, a, on] + counts[s, on], alpha[s, a, on])
            ]
            p = (weights[s, a], 1 - weights[s, a])
            m = sum(pk * mk for pk, (mk, _) in zip(p, moments, strict=True))
            second = sum(pk * (vk + mk**2) for pk, (mk, vk) in zip(p, moments, strict=True))
            np.testing.assert_allclose(mean[s, a, on], m, rtol=1e-10)
            np.testing.assert_allclose(var[s, a, on], second - m**2, rtol=1e-6, atol=1e-15)
