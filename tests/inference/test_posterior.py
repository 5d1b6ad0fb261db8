"""Tests of `ppl_imitation.inference.posterior` against independent answers.

References: NumPy/SciPy formulas written out here, brute-force enumeration, and Monte Carlo
with fixed seeds and tolerances of 4 standard errors. The module reruns itself and
`tests/inference/test_posterior_moments.py` (the sampled weights, the moments and draws, the
cases they reduce to) under `JAX_ENABLE_X64=1` (`test_module_passes_in_float64`, all but
`FLOAT32_ONLY`), where the closed forms must agree with the float64 references to 1e-10.
"""

import functools
import itertools
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import gammaln

from ppl_imitation.inference import posterior

X64 = jnp.asarray(1.0).dtype == np.float64
# Agreement of a closed form with its float64 NumPy formula: float64 to 1e-10, float32 to
# its rounding of O(1)-O(100) log-likelihoods.
RTOL = 1e-10 if X64 else 2e-5
ATOL = 1e-12 if X64 else 2e-6


# ---------------------------------------------------------------- NumPy references


def np_log_beta(x):
    """log B(x) over the slots where x > 0."""
    support = x > 0
    x1 = np.where(support, x, 1.0)
    return np.sum(np.where(support, gammaln(x1), 0), -1) - gammaln(np.sum(x * support, -1))


def np_log_likelihood(alpha, counts):
    """log L = log B(alpha + c) - log B(alpha); -inf when counts hit an unsupported slot."""
    alpha, counts = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(counts, float))
    log_l = np_log_beta(np.where(alpha > 0, alpha + counts, 0)) - np_log_beta(alpha)
    return np.where(np.any((counts > 0) & (alpha == 0), -1), -np.inf, log_l)


def np_normalise(log_w, axis=-1):
    w = np.exp(log_w - np.max(log_w, axis, keepdims=True))
    return w / np.sum(w, axis, keepdims=True)


def np_weights(prior, observer_counts, mentor_counts, action_prior=None, none_prior=None):
    candidates = prior + observer_counts
    if none_prior is not None:
        candidates = np.concatenate([candidates, none_prior[..., None, :]], -2)
    log_w = np_log_likelihood(candidates, mentor_counts[..., None, :])
    if action_prior is not None:
        log_w = log_w + np.log(action_prior)
    return np_normalise(log_w)


def np_joint(prior, observer_counts, mentor_counts, action_prior, none_prior=None):
    """Brute-force docs/model.md §1.4 for one state: loop over every joint assignment."""
    alpha = prior + observer_counts
    num_mentors, num_actions = len(mentor_counts), len(alpha)
    num_choices = num_actions + (none_prior is not None)
    log_joint = np.zeros((num_choices,) * num_mentors)
    for assignment in itertools.product(range(num_choices), repeat=num_mentors):
        value = sum(np.log(action_prior[j][a]) for j, a in enumerate(assignment))
        for a in range(num_actions):
            mine = [mentor_counts[j] for j, b in enumerate(assignment) if b == a]
            value += np_log_likelihood(alpha[a], sum(mine, np.zeros_like(alpha[a])))
        for j, b in enumerate(assignment):
            if b == num_actions:
                value += np_log_likelihood(none_prior, mentor_counts[j])
        log_joint[assignment] = value
    return np_normalise(log_joint.ravel()).reshape(log_joint.shape)


def np_dirichlet_moments(concentration):
    total = concentration.sum(-1, keepdims=True)
    mean = concentration / total
    return mean, mean * (1 - mean) / (total + 1)


def np_mixture_moments(alpha, mentor_counts, weights):
    """Eq. 3 per row: w Dir(alpha + c) + (1 - w) Dir(alpha), var = E[var + mean²] - mean²."""
    w = weights[..., : alpha.shape[-2], None]
    c = mentor_counts[..., None, :] * (alpha > 0)
    mean_m, var_m = np_dirichlet_moments(alpha + c)
    mean_0, var_0 = np_dirichlet_moments(alpha)
    mean = w * mean_m + (1 - w) * mean_0
    var = w * (var_m + mean_m**2) + (1 - w) * (var_0 + mean_0**2) - mean**2
    return mean, var


def np_components(alpha, mentor_counts, weights):
    """The posterior as an explicit mixture over joint assignments k of the mentors' actions.

    alpha [S, A, T], mentor_counts [J, S, T], weights [S, A', ..., A'] (⊥ = index A). Returns
    p [S, K] and the mean and variance of every row under component k, [S, K, A, T].
    """
    num_mentors, num_actions = len(mentor_counts), alpha.shape[-2]
    means, variances = [], []
    for assignment in itertools.product(range(weights.shape[-1]), repeat=num_mentors):
        load = np.zeros(alpha.shape)
        for j, a in enumerate(assignment):
            if a < num_actions:
                load[:, a] += mentor_counts[j]
        mean, var = np_dirichlet_moments(np.where(alpha > 0, alpha + load, 0))
        means.append(mean)
        variances.append(var)
    p = np.asarray(weights, float).reshape(len(alpha), -1)
    return p, np.stack(means, 1), np.stack(variances, 1)


# ---------------------------------------------------------------- problems


def make_problem(seed=0):
    """3 states, 3 actions, 4 slots: unsupported slots, a point-mass row, uneven data."""
    rng = np.random.default_rng(seed)
    prior = rng.uniform(0.3, 2.0, (3, 3, 4))
    prior[0, 1, 3] = 0.0  # action 1 cannot reach slot 3 at state 0
    prior[1, :, 2] = 0.0  # slot 2 is padding at state 1
    prior[2, 0] = [0.0, 1.0, 0.0, 0.0]  # a point-mass row
    observer_counts = rng.poisson(2.0, prior.shape) * (prior > 0)
    mentor_counts = rng.poisson(8.0, (3, 4)).astype(float)
    mentor_counts[0, 3] = 4.0  # rules out action 1 at state 0
    mentor_counts[1, 2] = 0.0
    return prior, observer_counts.astype(float), mentor_counts


@pytest.fixture(scope="module")
def problem():
    return make_problem()


def two_mentor_problem():
    prior, observer_counts, mentor_counts = make_problem(seed=2)
    mentors = np.stack([mentor_counts, np.roll(mentor_counts, 1, -1) * (prior[:, 0] > 0)])
    mentors[:, 0, 3] = 0.0  # keep every action possible at state 0
    return prior, observer_counts, mentors


# ---------------------------------------------------------------- 1. exact weights


def test_mentor_action_posterior_matches_formula(problem):
    prior, observer_counts, mentor_counts = problem
    action_prior = np.array([0.5, 0.2, 0.3])
    none_prior = np.full(mentor_counts.shape, 0.5)
    for kwargs in [{}, {"action_prior": action_prior}, {"none_prior": none_prior}]:
        weights = posterior.mentor_action_posterior(prior, observer_counts, mentor_counts, **kwargs)
        expected = np_weights(prior, observer_counts, mentor_counts, **kwargs)
        np.testing.assert_allclose(weights, expected, rtol=RTOL, atol=ATOL)
    assert float(weights[0, 1]) == 0.0  # slot 3 is unsupported by action 1 at state 0


# ---------------------------------------------------------------- 2. none of the above


def assert_moments_within_se(draws, mean, var):
    """Sample mean and variance of draws [N, ...] within 4 MC standard errors."""
    draws = np.asarray(draws, float)
    n = len(draws)
    centred = draws - draws.mean(0)
    sample_var = centred.var(0)
    se_mean = np.sqrt(sample_var / n)
    se_var = np.sqrt(np.maximum((centred**4).mean(0) - sample_var**2, 0) / n)
    assert np.all(np.abs(draws.mean(0) - mean) <= 4 * se_mean + 1e-6), "mean"
    assert np.all(np.abs(sample_var - var) <= 4 * se_var + 1e-6), "variance"


def test_none_of_the_above(problem):
    prior, observer_counts, mentor_counts = problem
    none_prior = np.full(mentor_counts.shape, 0.5)
    weights = posterior.mentor_action_posterior(
        prior, observer_counts, mentor_counts, none_prior=none_prior
    )
    assert weights.shape == prior.shape[:-2] + (4,)
    np.testing.assert_allclose(weights.sum(-1), 1.0, rtol=1e-12 if X64 else 1e-6)
    no_data = np.zeros_like(mentor_counts)
    uniform = posterior.mentor_action_posterior(
        prior, observer_counts, no_data, none_prior=none_prior
    )
    np.testing.assert_allclose(uniform, 0.25, rtol=RTOL)


def test_successors_outside_an_actions_support_rule_out_only_that_action(problem):
    prior, observer_counts, mentor_counts = problem
    mentor_counts = mentor_counts.copy()
    mentor_counts[1, 2] = 1.0  # slot 2 at state 1: only ⊥ supports it
    none_prior = np.ones_like(mentor_counts)
    weights = posterior.mentor_action_posterior(
        prior, observer_counts, mentor_counts, none_prior=none_prior
    )
    expected = np_weights(prior, observer_counts, mentor_counts, none_prior=none_prior)
    np.testing.assert_allclose(weights, expected, rtol=RTOL, atol=ATOL)
    assert float(weights[0, 1]) == 0.0  # action 1 cannot reach slot 3 at state 0
    np.testing.assert_array_equal(weights[1], [0.0, 0.0, 0.0, 1.0])
    mean, _ = posterior.posterior_moments(prior, observer_counts, mentor_counts, weights)
    np.testing.assert_allclose(
        mean[1], np_dirichlet_moments(prior[1] + observer_counts[1])[0], rtol=RTOL
    )
    draws = posterior.sample_dynamics(
        jax.random.key(5), prior, observer_counts, mentor_counts, weights, num_samples=20_000
    )  # the shapes of monte_carlo_case("none", True): no new compilation
    np.testing.assert_array_equal(draws[..., prior == 0], 0.0)
    assert_moments_within_se(
        draws, *posterior.posterior_moments(prior, observer_counts, mentor_counts, weights)
    )


# ---------------------------------------------------------------- 3. several mentors


def test_joint_with_one_mentor_is_mentor_action_posterior(problem):
    prior, observer_counts, mentor_counts = problem
    none_prior = np.full(mentor_counts.shape, 0.5)
    action_prior = np.array([0.4, 0.1, 0.3, 0.2])
    joint = posterior.joint_mentor_posterior(
        prior,
        observer_counts,
        mentor_counts[None],
        none_prior=none_prior,
        action_prior=action_prior[None],
    )
    single = posterior.mentor_action_posterior(
        prior, observer_counts, mentor_counts, none_prior=none_prior, action_prior=action_prior
    )
    np.testing.assert_allclose(joint, single, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("with_none", [False, True], ids=["actions", "none"])
def test_joint_with_two_mentors_matches_enumeration(with_none):
    prior, observer_counts, mentors = two_mentor_problem()
    num_choices = prior.shape[-2] + with_none
    action_prior = np.stack([np.full(num_choices, 1 / num_choices), np.arange(1, num_choices + 1)])
    action_prior[1] /= action_prior[1].sum()
    none_prior = np.full(mentors.shape[1:], 0.5) if with_none else None
    joint = posterior.joint_mentor_posterior(
        prior,
        observer_counts,
        mentors,
        action_prior=action_prior[:, None],
        none_prior=none_prior,
    )
    assert joint.shape == (3, num_choices, num_choices)
    for s in range(3):
        expected = np_joint(
            prior[s],
            observer_counts[s],
            mentors[:, s],
            action_prior,
            None if none_prior is None else none_prior[s],
        )
        np.testing.assert_allclose(joint[s], expected, rtol=RTOL, atol=ATOL)
    marginals = posterior.marginal_mentor_posteriors(joint, 2)
    assert marginals.shape == (2, 3, num_choices)
    np.testing.assert_allclose(marginals.sum(-1), 1.0, rtol=1e-12 if X64 else 1e-6)
    np.testing.assert_allclose(marginals[0], np.asarray(joint).sum(-1), rtol=1e-12)


@pytest.mark.parametrize("tied_prior", ["uniform", "skewed"])
def test_two_tied_mentors_reduce_to_one_mentor_with_summed_counts(tied_prior):
    """Tied policies (docs/model.md §1.4 with `π^1 = π^2 = π`, prior `P(π(s) = a)`): both mentors'
    counts fall on the row of `a`, the other rows' ratios are 1, so
    `P(a | H) ∝ P(a) B(α_a + c^1 + c^2) / B(α_a)`: Eq. 4 on the summed counts. The joint of
    independent policies with priors `(P, uniform)` is `∝ P(a_1) Π_a B(α_a + Σ_{j: a_j = a} c^j)
    / B(α_a)`, which on the diagonal `a_1 = a_2 = a` is that same expression (over `A`), so
    the diagonal of the joint, renormalised, is the tied posterior."""
    prior, observer_counts, mentors = two_mentor_problem()
    num_actions = prior.shape[-2]
    uniform = np.full(num_actions, 1 / num_actions)
    tied = uniform if tied_prior == "uniform" else np.array([0.5, 0.2, 0.3])
    joint = posterior.joint_mentor_posterior(
        prior, observer_counts, mentors, action_prior=np.stack([tied, uniform])[:, None]
    )
    diagonal = np.diagonal(np.asarray(joint, float), axis1=-2, axis2=-1)  # [S, A]
    diagonal = diagonal / diagonal.sum(-1, keepdims=True)
    summed = posterior.mentor_action_posterior(
        prior, observer_counts, mentors.sum(0), action_prior=tied
    )
    np.testing.assert_allclose(diagonal, summed, rtol=1e-9 if X64 else 1e-4, atol=ATOL)
    # Not vacuous: the tied posterior differs from each mentor's alone.
    for mentor in mentors:
        alone = posterior.mentor_action_posterior(prior, observer_counts, mentor, action_prior=tied)
        assert np.abs(np.asarray(alone) - np.asarray(summed)).max() > 0.01


SHARED_BEHAVIOUR = np.array([0.6, 0.3, 0.1])  # both mentors' successor frequencies


def test_independent_mentors_with_identical_behaviour_concentrate_on_equal_assignments():
    """One state, three actions, three slots, flat prior, no observer data; both mentors
    produce `N q` (the same counts). Odds of an unequal assignment `(a, b)` against an equal
    one: `R = B(α + Nq)² / (B(α + 2Nq) B(α))`. By Stirling,
    `log B(α + Nq) = N Σ q log q + Σ (α_t - 1/2) log q_t - (T-1)/2 log N + (T-1)/2 log 2π
    + O(1/N)`, so `R → Π_t q_t^{α_t - 1/2} (4π / N)^{(T-1)/2} / B(α)`: one shared row beats
    two free ones at the rate `N^{-(T-1)/2}`, and the mass on equal assignments
    `3 / (3 + 6R)` goes to 1."""
    num_actions, num_slots = 3, 3
    alpha = np.ones(num_slots)
    prior = np.ones((num_actions, num_slots))
    log_b = np_log_beta(alpha)
    equal_mass = []
    for n in (10, 100, 1_000, 10_000):
        counts = n * SHARED_BEHAVIOUR
        joint = np.asarray(
            posterior.joint_mentor_posterior(prior, np.zeros_like(prior), np.stack([counts] * 2)),
            float,
        )
        odds = joint[0, 1] / joint[0, 0]
        asymptote = np.exp(
            np.sum((alpha - 0.5) * np.log(SHARED_BEHAVIOUR))
            + (num_slots - 1) / 2 * np.log(4 * np.pi / n)
            - log_b
        )
        exact = np.exp(2 * np_log_beta(alpha + counts) - np_log_beta(alpha + 2 * counts) - log_b)
        np.testing.assert_allclose(odds, exact, rtol=1e-8 if X64 else 5e-3)
        if n >= 1_000:  # the O(1/N) term of Stirling: about 1/N relative
            np.testing.assert_allclose(exact, asymptote, rtol=20 / n)
        equal_mass.append(np.trace(joint))
    assert np.all(np.diff(equal_mass) > 0) and equal_mass[0] < 0.9 and equal_mass[-1] > 0.999


def test_identical_mentors_concentrate_on_the_true_shared_action_with_observer_data():
    """With observer data that tell the actions apart, identical mentors end on the one
    action whose observed row matches their behaviour, for both mentors at once."""
    observer_rows = np.array([SHARED_BEHAVIOUR, [0.1, 0.3, 0.6], [0.3, 0.4, 0.3]])
    prior = np.ones((3, 3))
    observer_counts = 20 * observer_rows
    masses = []
    for n in (5, 50, 500):
        mentors = np.stack([n * SHARED_BEHAVIOUR] * 2)
        joint = np.asarray(posterior.joint_mentor_posterior(prior, observer_counts, mentors))
        expected = np_joint(prior, observer_counts, mentors, np.full((2, 3), 1 / 3))
        np.testing.assert_allclose(joint, expected, rtol=1e-8 if X64 else 2e-4, atol=ATOL)
        masses.append(joint[0, 0])
    assert np.all(np.diff(masses) > 0) and masses[-1] > 0.99


# ---------------------------------------------------------------- 4. bad input


def bad_inputs():
    prior, observer_counts, mentor_counts = make_problem()
    weights = np_weights(prior, observer_counts, mentor_counts)
    good = {"prior": prior, "observer_counts": observer_counts, "mentor_counts": mentor_counts}

    def replace(name, index, value):
        changed = {k: v.copy() for k, v in good.items()}
        changed[name][index] = value
        return changed

    map_ = posterior.mentor_action_posterior
    no_support = replace("prior", (1, 0), 0.0)
    cases = [
        (map_, replace("prior", (0, 0, 0), -1.0), "prior"),
        (map_, replace("prior", (0, 0, 0), np.nan), "prior"),
        (map_, no_support, "prior"),
        (map_, dict(good, prior=prior[0, 0]), "prior"),
        (map_, replace("observer_counts", (0, 0, 0), -1.0), "observer_counts"),
        (map_, replace("observer_counts", (0, 1, 3), 1.0), "observer_counts"),
        (map_, dict(good, observer_counts=observer_counts[:2]), "observer_counts"),
        (map_, replace("mentor_counts", (0, 0), np.inf), "mentor_counts"),
        (map_, replace("mentor_counts", (0, 0), -2.0), "mentor_counts"),
        (map_, dict(good, mentor_counts=mentor_counts[:, :3]), "mentor_counts"),
        (map_, replace("mentor_counts", (1, 2), 1.0), "mentor_counts"),  # supported by none
        (map_, dict(good, action_prior=[0.5, 0.5]), "action_prior"),
        (map_, dict(good, action_prior=[0.5, 0.2, 0.2]), "action_prior"),
        (map_, dict(good, action_prior=[1.2, -0.2, 0.0]), "action_prior"),
        (map_, dict(good, action_prior=[0.0, 1.0, 0.0]), "mentor_counts"),  # only action 1
        (map_, dict(good, none_prior=np.ones((3, 5))), "none_prior"),
        (map_, dict(good, none_prior=-np.ones((3, 4))), "none_prior"),
        (map_, dict(good, none_prior=np.zeros((3, 4))), "none_prior"),
        (map_, dict(good, method="mcmc"), "method"),
        (map_, dict(good, method="sampled"), "key"),
        (map_, dict(good, method="sampled", key=jax.random.key(0), num_samples=0), "num_samples"),
        (posterior.joint_mentor_posterior, good, "mentor_counts"),
        (posterior.posterior_moments, dict(good, weights=weights * 1.1), "weights"),
        (posterior.posterior_moments, dict(good, weights=weights[:, :2]), "weights"),
        (posterior.posterior_moments, dict(good, weights=-weights), "weights"),
        (posterior.posterior_moments, dict(good, weights=np.full((3, 3), 1 / 3)), "weights"),
        (posterior.posterior_moments, dict(good, weights=weights[None]), "weights"),
        (
            functools.partial(posterior.sample_dynamics, jax.random.key(0), num_samples=0),
            dict(good, weights=weights),
            "num_samples",
        ),
    ]
    return [
        pytest.param(f, kwargs, name, id=f"{name}-{i}") for i, (f, kwargs, name) in enumerate(cases)
    ]


@pytest.mark.parametrize("function, kwargs, name", bad_inputs())
def test_bad_input_raises_naming_the_argument(function, kwargs, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        function(**kwargs)


def test_shapes_are_checked_under_jit(problem):
    prior, observer_counts, mentor_counts = problem
    with pytest.raises(ValueError, match="^mentor_counts:"):
        jax.jit(posterior.mentor_action_posterior)(prior, observer_counts, mentor_counts[:2])
    with pytest.raises(ValueError, match="^num_mentors:"):
        posterior.marginal_mentor_posteriors(np.ones((2, 2)), 3)


# ---------------------------------------------------------------- 5. transformations, precision


def test_jit_and_vmap_agree_with_eager():
    problems = [make_problem(seed) for seed in range(3)]
    prior, observer_counts, mentor_counts = (np.stack(x) for x in zip(*problems, strict=True))
    key = jax.random.key(6)
    none_prior = np.full(mentor_counts.shape, 0.5)

    def everything(prior, observer_counts, mentor_counts, none_prior):
        w = posterior.mentor_action_posterior(
            prior, observer_counts, mentor_counts, none_prior=none_prior
        )
        w_sampled = posterior.mentor_action_posterior(
            prior, observer_counts, mentor_counts, method="sampled", key=key
        )
        mentors = jnp.stack([mentor_counts, mentor_counts])
        joint = posterior.joint_mentor_posterior(prior, observer_counts, mentors)
        moments = posterior.posterior_moments(prior, observer_counts, mentor_counts, w)
        draws = posterior.sample_dynamics(
            key, prior, observer_counts, mentor_counts, w, num_samples=3
        )
        return w, w_sampled, joint, moments, draws

    eager = [
        everything(*x) for x in zip(prior, observer_counts, mentor_counts, none_prior, strict=True)
    ]
    eager = jax.tree.map(lambda *x: np.stack(x), *eager)
    jitted = jax.jit(jax.vmap(everything))(prior, observer_counts, mentor_counts, none_prior)
    tolerance = 1e-12 if X64 else 1e-5
    for a, b in zip(jax.tree.leaves(eager), jax.tree.leaves(jitted), strict=True):
        np.testing.assert_allclose(a, b, rtol=tolerance, atol=tolerance)


def test_weights_at_the_agents_mentor_counts():
    """At the counts the agents meet (at most about 900 mentor moves out of one state in a run:
    `benchmarks/mentor_moves.py`), the exact weights of 500 random FlagWorld-sized rows agree
    with the float64 NumPy formula: float64 to 1e-10, float32 to 1e-5 (measured 6e-6)."""
    rng = np.random.default_rng(11)
    prior = np.ones((500, 4, 9))
    observer_counts = rng.poisson(2.0, prior.shape).astype(float)
    truth = rng.dirichlet(np.ones(9), 500)
    mentor_counts = np.stack([rng.multinomial(1000, p) for p in truth]).astype(float)
    weights = posterior.mentor_action_posterior(prior, observer_counts, mentor_counts)
    expected = np_weights(prior, observer_counts, mentor_counts)
    np.testing.assert_allclose(weights, expected, atol=1e-10 if X64 else 1e-5)


def test_large_counts_stay_finite_and_accurate():
    rng = np.random.default_rng(7)
    prior = np.ones((3, 3, 4))
    prior[0, 2, 3] = 0.0
    observer_counts = rng.poisson(3.0, prior.shape) * (prior > 0)
    mentor_counts = np.round(rng.dirichlet(np.ones(4), 3) * 1e6)
    mentor_counts[0, 3] = 0.0
    weights = posterior.mentor_action_posterior(prior, observer_counts, mentor_counts)
    expected = np_weights(prior, observer_counts, mentor_counts)
    # float32: measured 7e-7 (softmax of log_marginal_likelihood, lgamma sums, is off by 0.3).
    np.testing.assert_allclose(weights, expected, atol=1e-10 if X64 else 1e-5)
    mean, var = posterior.posterior_moments(prior, observer_counts, mentor_counts, weights)
    expected_mean, expected_var = np_mixture_moments(
        prior + observer_counts, mentor_counts, np.asarray(weights, float)
    )
    np.testing.assert_allclose(mean, expected_mean, rtol=1e-10 if X64 else 1e-5, atol=ATOL)
    np.testing.assert_allclose(var, expected_var, rtol=1e-8 if X64 else 1e-5, atol=1e-14)
    mentors = np.stack([mentor_counts, 0.7 * mentor_counts])  # pooling them is plausible
    joint = posterior.joint_mentor_posterior(prior, observer_counts, mentors)
    uniform = np.full((2, 3), 1 / 3)
    for s in range(3):
        expected = np_joint(prior[s], observer_counts[s], mentors[:, s], uniform)
        np.testing.assert_allclose(joint[s], expected, atol=1e-10 if X64 else 2e-5)  # 3e-6
    sampled = posterior.mentor_action_posterior(
        np.full_like(prior, 0.01) * (prior > 0),
        observer_counts,
        mentor_counts,
        method="sampled",
        key=jax.random.key(8),
    )
    assert np.all(np.isfinite(sampled))
    draws = posterior.sample_dynamics(
        jax.random.key(9), prior, observer_counts, mentor_counts, weights, num_samples=3
    )
    assert np.all(np.isfinite(draws))
    np.testing.assert_allclose(draws.sum(-1), 1.0, rtol=1e-12 if X64 else 1e-5)


# ---------------------------------------------------------------- 6. float64 rerun


# Run in float32 only: the Monte Carlo studies of the sampler (statistics, not precision; the
# float64 sampler is checked by the Beta and ⊥ tests) and the jit/vmap check (the eager calls
# already run the jitted cores in float64).
FLOAT32_ONLY = "converge or biased or sample_dynamics_moments or coupled_and_factored or jit_and"


@pytest.mark.skipif(X64, reason="this is the float64 run")
def test_module_passes_in_float64():
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    env.update(JAX_ENABLE_X64="1", JAX_PLATFORMS="cpu")
    # With the posterior's other tests (`posterior_moments`) and the modules the posterior is
    # built from (`likelihood`, `gamma`), in one process.
    names = ("posterior_moments", "likelihood", "gamma")
    parts = [str(Path(__file__).with_name(f"test_{name}.py")) for name in names]
    command = [sys.executable, "-m", "pytest", __file__, *parts, "-q", "-p", "no:cacheprovider"]
    result = subprocess.run(
        command + ["-k", f"not ({FLOAT32_ONLY} or in_float64)"],
        cwd=Path(__file__).parents[2],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-5000:] + result.stderr[-2000:]


def test_no_mentor_is_the_observer_only_posterior():
    """J = 0 (mentor counts [0, ..., T], weights with no action axis): the mean and variance
    are the Dirichlet's, `α / α_0` and `m (1 − m) / (α_0 + 1)` (NumPy), and the draws are
    those of a mentor that was never seen (same key); weights with an action axis are
    refused."""
    rng = np.random.default_rng(3)
    prior = rng.uniform(0.5, 2.0, (3, 2, 4)) * (rng.uniform(size=(3, 1, 4)) < 0.8)
    observer_counts = rng.poisson(2.0, prior.shape) * (prior > 0)
    none, ones = np.zeros((0, 3, 4)), np.ones(3)
    mean, var = posterior.posterior_moments(prior, observer_counts, none, ones)
    alpha = prior + observer_counts
    m = alpha / alpha.sum(-1, keepdims=True)
    np.testing.assert_allclose(mean, m, rtol=1e-6)
    np.testing.assert_allclose(var, m * (1 - m) / (alpha.sum(-1, keepdims=True) + 1), rtol=1e-5)
    key = jax.random.key(0)
    draws = posterior.sample_dynamics(key, prior, observer_counts, none, ones, num_samples=3)
    unseen = posterior.sample_dynamics(
        key, prior, observer_counts, np.zeros((3, 4)), np.full((3, 2), 0.5), num_samples=3
    )
    np.testing.assert_array_equal(draws, unseen)
    with pytest.raises(ValueError, match=r"weights: expected shape \(3,\) \(no mentor"):
        posterior.sample_dynamics(key, prior, observer_counts, none, np.ones((3, 2)), num_samples=1)
