"""`ppl_imitation.validation_metrics`: errors in MCSE units and the exact moments they use."""

import numpy as np
import pytest
import scipy.stats

from ppl_imitation import posterior
from ppl_imitation import validation_metrics as metrics
from tests.test_model import _with_none

MAX_MCSE = metrics.MAX_MCSE


def test_mcse_errors_on_independent_draws():
    """On i.i.d. normal draws the errors in MCSE units are N(0, 1) (max |z| of 200 < 4), signed."""
    draws = np.random.default_rng(6).normal(size=(2, 1000, 200))
    assert np.abs(metrics.mcse_errors(draws, np.zeros(200), "mean")).max() < MAX_MCSE
    for sd in (None, np.sqrt(2.0)):  # the sd of the squares of N(0, 1): sqrt(3 - 1)
        assert np.abs(metrics.mcse_errors(draws, np.ones(200), "var", sd=sd)).max() < MAX_MCSE
    indicators = draws > 0
    assert np.abs(metrics.mcse_errors(indicators, np.full(200, 0.5), "freq")).max() < MAX_MCSE
    assert metrics.mcse_errors(draws, np.full(200, 0.5), "mean").max() < -10  # too small: < 0
    assert metrics.mcse_errors(draws, np.full(200, 0.5), "var").min() > 10  # too large: > 0


def test_variance_errors_have_normal_tails_with_the_exact_moments():
    """4,000 i.i.d. Beta(1, 8) draws (2 chains) in 20,000 replicates: the variance's error in
    MCSE units, MCSE from the sample sd of the squares, has a heavy left tail; from the exact
    sd and skewness of the squares (`exact_moments` of the one-row problem) its tails are
    normal. Tolerance: 4 binomial standard errors of the tail frequency `P(z < -3)` of a
    normal."""
    prior = np.array([[[1.0, 8.0]]])  # one state, one action, slot 0 ~ Beta(1, 8)
    zeros, weights = np.zeros((1, 1, 2)), np.ones((1, 1))
    moments = metrics.exact_moments(prior, zeros, zeros[0], weights)
    sd, skewness = moments.var_sd[0, 0, 0], moments.var_skewness[0, 0, 0]
    var = 8 / (81 * 10)
    rng = np.random.default_rng(12)
    z = {"sample": [], "exact": []}
    for _ in range(10):
        draws = rng.beta(1.0, 8.0, size=(2, 2000, 2000))
        expected = np.full(2000, var)
        z["sample"].append(metrics.mcse_errors(draws, expected, "var"))
        z["exact"].append(metrics.mcse_errors(draws, expected, "var", sd=sd, skewness=skewness))
    z = {k: np.concatenate(v) for k, v in z.items()}
    p = scipy.stats.norm.cdf(-3.0)
    tolerance = 4 * np.sqrt(p * (1 - p) / z["exact"].size)
    assert abs(np.mean(z["exact"] < -3) - p) < tolerance
    assert abs(np.mean(z["exact"] > 3) - p) < tolerance
    assert np.mean(z["sample"] < -3) > p + tolerance  # the yardstick this replaces


def test_exact_moments_match_beta_moments():
    """Against an independent sum over the mentor's action (⊥ included) of the mixture's
    raw moments from scipy's Beta: sd and skewness of `D` and of `(D - E D)^2`."""
    problem = _with_none()
    prior, observer, mentor = problem["prior"], problem["observer_counts"], problem["mentor_counts"]
    weights = np.asarray(
        posterior.mentor_action_posterior(
            prior,
            observer,
            mentor[0],
            none_prior=np.ones((2, 3)),
            action_prior=problem["action_prior"],
        ),
        np.float64,
    )  # [S, A + 1]
    S, A, T = prior.shape
    expected = np.zeros((4, S, A, T))
    for s, a, t in np.ndindex(S, A, T):
        raw = np.zeros(7)
        for m in range(A + 1):  # the mentor's action; row a carries its counts iff m == a
            alpha = prior[s, a] + observer[s, a] + (m == a) * mentor[0, s]
            beta = scipy.stats.beta(alpha[t], alpha.sum() - alpha[t])
            raw += weights[s, m] * np.array([beta.moment(n) for n in range(7)])
        c = [
            sum(scipy.special.comb(k, j) * raw[j] * (-raw[1]) ** (k - j) for j in range(k + 1))
            for k in range(7)
        ]
        sd_y = np.sqrt(c[4] - c[2] ** 2)
        expected[:, s, a, t] = [
            np.sqrt(c[2]),
            c[3] / c[2] ** 1.5,
            sd_y,
            (c[6] - 3 * c[2] * c[4] + 2 * c[2] ** 3) / sd_y**3,
        ]
    actual = np.stack(metrics.exact_moments(prior, observer, mentor[0], weights))
    np.testing.assert_allclose(actual, expected, rtol=1e-5)  # float32 weights inside
    # Beta(1, 8) in closed form: skewness 2 (b - a) sqrt(a + b + 1) / ((a + b + 2) sqrt(ab)).
    one = metrics.exact_moments(np.array([[[1.0, 8.0]]]), np.zeros((1, 1, 2)), np.zeros((1, 2)),
                              np.ones((1, 1)))  # fmt: skip
    assert one.mean_skewness[0, 0, 0] == pytest.approx(14 * np.sqrt(10) / (11 * np.sqrt(8)))
