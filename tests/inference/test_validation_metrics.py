"""`ppl_imitation.inference.validation_metrics`: errors in MCSE units and the exact moments they
use."""

import arviz as az
import numpy as np
import pytest
import scipy.stats

from ppl_imitation.inference import posterior
from ppl_imitation.inference import validation_metrics as metrics
from tests.inference.test_model import _with_none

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
    # The ESS a caller passes is the one computed here: ArviZ's of the squared deviations.
    ess = metrics.summand_ess(draws, "var")
    np.testing.assert_array_equal(ess, az.ess((draws - draws.mean((0, 1))) ** 2, method="mean"))
    np.testing.assert_array_equal(
        metrics.mcse_errors(draws, np.ones(200), "var", ess=ess),
        metrics.mcse_errors(draws, np.ones(200), "var"),
    )


def test_variance_errors_have_normal_tails_with_the_summand_moments():
    """4,000 i.i.d. Beta(1, 8) draws (2 chains) in 20,000 replicates: the variance's error in
    MCSE units, MCSE from the sample sd of the squares, has a heavy left tail; from the exact
    sd and skewness of the squares (`summand_moments` of the one-row problem) its tails are
    normal. Tolerance: 4 binomial standard errors of the tail frequency `P(z < -3)` of a
    normal."""
    prior = np.array([[[1.0, 8.0]]])  # one state, one action, slot 0 ~ Beta(1, 8)
    zeros, weights = np.zeros((1, 1, 2)), np.ones((1, 1))
    moments = metrics.summand_moments(prior, zeros, zeros[0], weights)
    sd, skewness = moments.var_sd[0, 0, 0], moments.var_skewness[0, 0, 0]
    var = 8 / (81 * 10)
    rng = np.random.default_rng(12)
    z = {"sample": [], "exact": []}
    for _ in range(10):
        draws = rng.beta(1.0, 8.0, size=(2, 2000, 2000))
        expected = np.full(2000, var)
        ess = metrics.summand_ess(draws, "var")  # one ESS for both yardsticks
        z["sample"].append(metrics.mcse_errors(draws, expected, "var", ess=ess))
        exact = metrics.mcse_errors(draws, expected, "var", sd=sd, skewness=skewness, ess=ess)
        z["exact"].append(exact)
    z = {k: np.concatenate(v) for k, v in z.items()}
    p = scipy.stats.norm.cdf(-3.0)
    tolerance = 4 * np.sqrt(p * (1 - p) / z["exact"].size)
    assert abs(np.mean(z["exact"] < -3) - p) < tolerance
    assert abs(np.mean(z["exact"] > 3) - p) < tolerance
    assert np.mean(z["sample"] < -3) > p + tolerance  # the yardstick this replaces


def test_summand_moments_match_beta_moments():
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
    actual = np.stack(metrics.summand_moments(prior, observer, mentor[0], weights))
    np.testing.assert_allclose(actual, expected, rtol=1e-5)  # float32 weights inside
    # Beta(1, 8) in closed form: skewness 2 (b - a) sqrt(a + b + 1) / ((a + b + 2) sqrt(ab)).
    one = metrics.summand_moments(np.array([[[1.0, 8.0]]]), np.zeros((1, 1, 2)), np.zeros((1, 2)),
                              np.ones((1, 1)))  # fmt: skip
    assert one.mean_skewness[0, 0, 0] == pytest.approx(14 * np.sqrt(10) / (11 * np.sqrt(8)))


def _family_wise_rate(num_entries, bound, sf):
    """`P(some |z| of num_entries independent errors > bound)`, exactly, for `P(|z| > c) = sf`."""
    return 1 - (1 - sf(bound)) ** num_entries


@pytest.mark.parametrize("num_entries", [300, 1500, 10_000])
def test_the_threshold_holds_its_level_on_a_measured_tail(num_entries):
    """The threshold from a tail fitted to 50,000 pooled errors keeps a run's chance of one
    error over it near the nominal 5%, exactly computed from the true distribution: for normal
    errors at most 5% (the normal's bound is a floor), and at least 3% where 4 MCSE is not
    the bound; for Student t(6) errors, whose tail a normal bound badly underrates (over 20%
    at these sizes), between 2.5% and 12% (the peaks-over-threshold fit extrapolates from
    |z| > 2 to 8-13 MCSE, and a little short of the t's polynomial tail there)."""
    rng = np.random.default_rng(3)
    normal_sf = lambda c: 2 * scipy.stats.norm.sf(c)  # noqa: E731
    t6_sf = lambda c: 2 * scipy.stats.t.sf(c, 6)  # noqa: E731
    normal_tail = metrics.fit_tail(rng.standard_normal(50_000))
    bound = metrics.threshold(num_entries, normal_tail)
    rate = _family_wise_rate(num_entries, bound, normal_sf)
    assert rate <= 0.05
    assert bound == MAX_MCSE or rate >= 0.03
    t6_tail = metrics.fit_tail(rng.standard_t(6, 50_000))
    assert t6_tail.shape > normal_tail.shape  # the heavier tail is measured as heavier
    rate = _family_wise_rate(num_entries, metrics.threshold(num_entries, t6_tail), t6_sf)
    assert 0.025 <= rate <= 0.12
    normal_bound = scipy.stats.norm.isf(0.05 / (2 * num_entries))
    assert _family_wise_rate(num_entries, normal_bound, t6_sf) > 0.2


def test_the_threshold_is_at_least_4_mcse_and_the_normal_bound():
    """A tail lighter than the normal's (negative shape, small rate) does not narrow the
    yardstick: the normal's Bonferroni bound, and 4 MCSE for small runs."""
    light = metrics.Tail(cut=2.0, rate=0.01, shape=-0.5, scale=0.2, num_errors=1000)
    assert metrics.threshold(10, light) == MAX_MCSE
    assert metrics.threshold(10_000, light) == pytest.approx(scipy.stats.norm.isf(0.05 / 20_000))
    # P(|z| > c) = rate * (1 + shape (c - cut) / scale)^(-1 / shape): solved by hand.
    heavy = metrics.Tail(cut=2.0, rate=0.05, shape=0.25, scale=0.5, num_errors=1000)
    level = 0.05 / 1000
    by_hand = 2.0 + 0.5 / 0.25 * ((level / 0.05) ** -0.25 - 1)
    assert metrics.threshold(1000, heavy) == pytest.approx(by_hand)
    assert heavy.sf(by_hand) == pytest.approx(level)


def test_fit_tail_refuses_too_few_exceedances_and_bad_errors():
    with pytest.raises(ValueError, match="fewer than the 30"):
        metrics.fit_tail(np.random.default_rng(0).standard_normal(200))
    with pytest.raises(ValueError, match="finite"):
        metrics.fit_tail(np.r_[np.random.default_rng(0).standard_normal(5000), np.nan])


def test_tail_record_counts_by_hand():
    z = np.r_[np.zeros(995), -2.5, 3.5, 4.5, -5.5, 2.1]
    tail = metrics.Tail(cut=2.0, rate=0.005, shape=0.0, scale=1.0, num_errors=z.size)
    record = metrics.tail_record(z, tail)
    by_cut = {t["cut"]: t for t in record["tails"]}
    assert (by_cut[2.0]["below"], by_cut[2.0]["above"]) == (2, 3)
    assert (by_cut[4.0]["below"], by_cut[4.0]["above"]) == (1, 1)
    assert (by_cut[5.0]["below"], by_cut[5.0]["above"]) == (1, 0)
    assert by_cut[3.0]["normal"] == pytest.approx(1000 * 2 * scipy.stats.norm.sf(3.0))
    assert by_cut[3.0]["fitted"] == pytest.approx(1000 * 0.005 * np.exp(-1.0))  # shape 0
    assert record["max_abs"] == 5.5


def test_miss_chance_and_the_report_verdict_by_hand():
    """A run's p-value is `1 - (1 - P(|z| > e))^n`; at the threshold it is 5% to first order
    (Bonferroni: `n P = 0.05`, so `1 - (1 - 0.05 / n)^n`), and the report's verdict pools the
    runs' entries."""
    normal = metrics.Tail(cut=2.0, rate=0.0, shape=0.0, scale=1.0, num_errors=0)  # normal only
    p = 2 * scipy.stats.norm.sf(4.5)
    assert metrics.miss_chance(4.5, 1000, normal) == pytest.approx(1 - (1 - p) ** 1000)
    bound = metrics.threshold(5000, normal)
    assert metrics.miss_chance(bound, 5000, normal) == pytest.approx(1 - (1 - 0.05 / 5000) ** 5000)
    records = [
        dict(num_entries={"mean": 600, "var": 400}, max_error=3.1),
        dict(num_entries={"mean": 2000}, max_error=4.6),
    ]
    verdict = metrics.report_verdict(records, normal)
    assert verdict["num_entries"] == 3000 and verdict["max_error"] == 4.6
    assert verdict["threshold"] == pytest.approx(scipy.stats.norm.isf(0.05 / 6000))
    assert verdict["within_threshold"] == (4.6 < verdict["threshold"])
    assert verdict["p_value"] == pytest.approx(1 - (1 - 2 * scipy.stats.norm.sf(4.6)) ** 3000)
