"""The NumPyro oracle (`ppl_imitation.inference.model`) against the closed form (docs/model.md
§1.2-1.5).

1. The enumerated log density equals an independent NumPy mixture log density, and
   `log p(D, H) - log p(D | H)` (the coupled posterior from `posterior`) is the evidence, to
   1e-8 in float64 (run in a subprocess with `JAX_ENABLE_X64=1`: running this file as a script
   prints those numbers as JSON); the sequence form equals the count form.
2. NUTS means and variances of `D` and `infer_discrete` frequencies of `π_m` match
   `posterior_moments`, `mentor_action_posterior` and `joint_mentor_posterior` within 4 Monte
   Carlo standard errors; the NUTS joint has the coupled covariance of two actions' rows.
3. Bad input raises `ValueError` naming the argument (`tests/inference/test_model_bad_input.py`).
"""

import itertools
import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from scipy.special import logsumexp
from scipy.stats import dirichlet

from ppl_imitation.inference import model, posterior
from ppl_imitation.inference import validation_metrics as metrics

MAX_MCSE = 4.0  # statistical tolerance of every NUTS check, in Monte Carlo standard errors
NUTS_SETTINGS = dict(num_warmup=500, num_samples=1000, num_chains=2)


# ---------------------------------------------------------------------------------------------
# Problems
# ---------------------------------------------------------------------------------------------


def _homogeneous():
    """S=2, A=2, T=3, flat prior; state 0 is symmetric, so w = (1/2, 1/2) there."""
    prior = np.ones((2, 2, 3))
    observer = np.array([[[1, 1, 1], [1, 1, 1]], [[3, 0, 1], [0, 2, 2]]], float)
    mentor = np.array([[[4, 0, 0], [1, 2, 0]]], float)
    return dict(prior=prior, observer_counts=observer, mentor_counts=mentor)


def _with_none():
    """S=2, A=2, T=3 with ⊥ and a non-uniform action prior."""
    prior = np.ones((2, 2, 3))
    observer = np.array([[[0, 3, 1], [1, 1, 2]], [[2, 2, 0], [0, 1, 3]]], float)
    mentor = np.array([[[2, 0, 0], [0, 1, 2]]], float)
    return dict(
        prior=prior,
        observer_counts=observer,
        mentor_counts=mentor,
        none_prior=np.ones(3),
        action_prior=np.array([0.4, 0.3, 0.3]),
    )


def _two_mentors():
    """S=2, A=2, T=3, two mentors."""
    prior = np.ones((2, 2, 3))
    observer = np.array([[[2, 1, 0], [0, 1, 2]], [[1, 1, 1], [2, 0, 1]]], float)
    mentor = np.array([[[2, 1, 0], [0, 0, 3]], [[1, 2, 0], [1, 0, 1]]], float)
    return dict(prior=prior, observer_counts=observer, mentor_counts=mentor)


def _sparse():
    """S=4, A=2, T=4, locally supported prior: rows with 1 to 4 supported slots."""
    support = np.array(
        [
            [[1, 1, 1, 0], [1, 1, 1, 0]],
            [[0, 1, 0, 1], [0, 1, 1, 1]],  # the actions differ in support
            [[1, 1, 1, 1], [1, 1, 1, 1]],
            [[0, 0, 1, 0], [1, 0, 1, 0]],  # action 0 is a point mass
        ],
        bool,
    )
    strength = np.array([0.5, 1.0, 2.0, 1.5])[None, None, :]
    prior = np.where(support, strength, 0.0)
    observer = np.array(
        [
            [[1, 0, 2, 0], [0, 2, 1, 0]],
            [[0, 2, 0, 1], [0, 0, 1, 2]],
            [[1, 1, 1, 1], [0, 0, 0, 0]],
            [[0, 0, 3, 0], [1, 0, 1, 0]],
        ],
        float,
    )
    # At state 1 the mentor reaches slot 2, which action 0 does not support: w(0) = 0 there.
    mentor = np.array([[[1, 2, 0, 0], [0, 1, 1, 2], [9, 9, 9, 9], [0, 0, 3, 0]]], float)
    return dict(prior=prior, observer_counts=observer, mentor_counts=mentor)


SPARSE_STATES = np.array([3, 0, 1])  # state 2 is left out: run_nuts(states=...) on a subset


# ---------------------------------------------------------------------------------------------
# 1. The enumerated log density
# ---------------------------------------------------------------------------------------------


def _random_rows(rng, concentration):
    """Dirichlet draws over the supported slots (`concentration > 0`), zeros elsewhere."""
    gamma = rng.gamma(np.where(concentration > 0, concentration, 1.0))
    gamma = np.where(concentration > 0, gamma, 0.0)
    return gamma / gamma.sum(-1, keepdims=True)


def _log_dirichlet(x, concentration):
    """Σ over rows of `scipy.stats.dirichlet.logpdf` on the supported slots (0 for one slot)."""
    total = 0.0
    rows = x.reshape(-1, x.shape[-1])
    for row, alpha in zip(rows, concentration.reshape(rows.shape), strict=True):
        support = alpha > 0
        if support.sum() > 1:
            total += dirichlet.logpdf(row[support], alpha[support])
    return total


def _numpy_log_density(D, D_none, problem):
    """`log p(D, D_⊥, H)`: Dirichlet priors, observer likelihood, Σ_s log Σ_a P(a) L_a(D)."""
    prior, observer, mentor = (problem[k] for k in ("prior", "observer_counts", "mentor_counts"))
    num_mentors, num_states, _ = mentor.shape
    num_actions = prior.shape[1]
    none_prior = problem.get("none_prior")
    total = _log_dirichlet(D, prior)
    total += np.sum(observer[observer > 0] * np.log(D[observer > 0]))
    if none_prior is not None:
        total += _log_dirichlet(D_none, np.broadcast_to(none_prior, D_none.shape))
    num_choices = num_actions + (none_prior is not None)
    action_prior = np.broadcast_to(
        problem.get("action_prior", np.full(num_choices, 1 / num_choices)),
        (num_mentors, num_states, num_choices),
    )
    for j, s in itertools.product(range(num_mentors), range(num_states)):
        rows = list(D[s]) + ([] if none_prior is None else [D_none[j, s]])
        terms = []
        for a, row in enumerate(rows):
            hit = mentor[j, s] > 0
            if np.any(row[hit] == 0):
                terms.append(-np.inf)
            else:
                log_l = np.sum(mentor[j, s][hit] * np.log(row[hit]))
                terms.append(np.log(action_prior[j, s, a]) + log_l)
        total += logsumexp(terms)
    return total


def _coupled_log_posterior(D, D_none, problem):
    """`log p(D, D_⊥ | H)` of the exact (coupled) posterior, weights from `posterior`."""
    prior, observer, mentor = (problem[k] for k in ("prior", "observer_counts", "mentor_counts"))
    none_prior = problem.get("none_prior")
    num_mentors, num_states, num_slots = mentor.shape
    num_actions = prior.shape[1]
    if none_prior is not None:
        none_prior = np.broadcast_to(none_prior, (num_states, num_slots))
    joint = np.asarray(
        posterior.joint_mentor_posterior(
            prior,
            observer,
            mentor,
            action_prior=problem.get("action_prior"),
            none_prior=none_prior,
        )
    )
    alpha = np.where(prior > 0, prior + observer, 0.0)
    total = 0.0
    num_choices = joint.shape[-1]
    for s in range(num_states):
        terms = []
        for assignment in itertools.product(range(num_choices), repeat=num_mentors):
            if joint[(s,) + assignment] == 0:
                continue
            log_p = np.log(joint[(s,) + assignment])
            for a in range(num_actions):
                load = sum(mentor[j, s] for j in range(num_mentors) if assignment[j] == a)
                log_p += _log_dirichlet(D[s, a], np.where(alpha[s, a] > 0, alpha[s, a] + load, 0))
            for j in range(num_mentors if none_prior is not None else 0):
                n_none = none_prior[s]
                extra = mentor[j, s] if assignment[j] == num_actions else 0
                log_p += _log_dirichlet(D_none[j, s], np.where(n_none > 0, n_none + extra, 0))
            terms.append(log_p)
        total += logsumexp(terms)
    return total


def _log_evidence(problem):
    """`log p(H)` by enumerating the joint assignments, with `posterior.log_beta`."""
    prior, observer, mentor = (problem[k] for k in ("prior", "observer_counts", "mentor_counts"))
    none_prior = problem.get("none_prior")
    num_mentors, num_states, num_slots = mentor.shape
    num_actions = prior.shape[1]
    num_choices = num_actions + (none_prior is not None)
    action_prior = np.broadcast_to(
        problem.get("action_prior", np.full(num_choices, 1 / num_choices)),
        (num_mentors, num_states, num_choices),
    )
    support = prior > 0
    alpha = np.where(support, prior + observer, 0.0)

    def log_beta(x, support):
        return float(posterior.log_beta(jnp.asarray(x), jnp.asarray(support)))

    total = 0.0
    for s in range(num_states):
        total += sum(
            log_beta(alpha[s, a], support[s, a]) - log_beta(prior[s, a], support[s, a])
            for a in range(num_actions)
        )
        terms = []
        for assignment in itertools.product(range(num_choices), repeat=num_mentors):
            log_p = sum(np.log(action_prior[j, s, a]) for j, a in enumerate(assignment))
            for a in range(num_actions):
                load = sum(mentor[j, s] for j in range(num_mentors) if assignment[j] == a)
                if np.any((load > 0) & ~support[s, a]):
                    log_p = -np.inf
                else:
                    log_p += log_beta(alpha[s, a] + load, support[s, a])
                    log_p -= log_beta(alpha[s, a], support[s, a])
            for j, a in enumerate(assignment):
                if a == num_actions:
                    n_none = np.broadcast_to(none_prior, (num_states, num_slots))[s]
                    hit = mentor[j, s] > 0
                    if np.any(hit & (n_none == 0)):
                        log_p = -np.inf
                    else:
                        log_p += log_beta(n_none + mentor[j, s], n_none > 0)
                        log_p -= log_beta(n_none, n_none > 0)
            terms.append(log_p)
        total += logsumexp(terms)
    return total


def _to_transitions(rng, counts):
    """A shuffled sequence of index tuples with these counts (`counts [..., T]`)."""
    index = np.argwhere(counts > 0)
    sequence = np.repeat(index, counts[counts > 0].astype(int), axis=0)
    rng.shuffle(sequence)
    return tuple(sequence.T)


def _log_density_cases(names=None):
    """Per case and at two random `D`: the enumerated log density (counts and sequences; jitted,
    for speed), the NumPy mixture, `log p(D, H) - log p(D | H)` with the coupled posterior from
    `posterior`, and the evidence `log p(H)` from `posterior.log_beta`."""
    rng = np.random.default_rng(20030809)
    cases = {
        "homogeneous": _homogeneous(),
        "none": _with_none(),
        "two_mentors": _two_mentors(),
        "two_mentors_none": {**_two_mentors(), "none_prior": np.array([1.0, 0.5, 2.0])},
        "sparse": _sparse(),
    }
    cases = {k: v for k, v in cases.items() if names is None or k in names}
    out = {}
    for name, problem in cases.items():
        num_mentors = problem["mentor_counts"].shape[0]
        none_prior = problem.get("none_prior")
        others = {k: v for k, v in problem.items() if k not in ("observer_counts", "mentor_counts")}
        sequences = dict(
            observer_transitions=_to_transitions(rng, problem["observer_counts"]),
            mentor_transitions=[_to_transitions(rng, c) for c in problem["mentor_counts"]],
        )
        from_counts = jax.jit(
            lambda D, D_none, p=problem: model.log_density_enumerated(D, D_none=D_none, **p)
        )
        from_sequences = jax.jit(
            lambda D, D_none, o=others, q=sequences: model.log_density_enumerated(
                D, D_none=D_none, **o, **q
            )
        )
        values = {k: [] for k in ("model", "numpy", "sequence", "evidence_from_density")}
        for _ in range(2):
            D = _random_rows(rng, problem["prior"])
            D_none = None
            if none_prior is not None:
                shape = (num_mentors,) + problem["prior"][:, 0].shape
                D_none = _random_rows(rng, np.broadcast_to(none_prior, shape))
            value = float(from_counts(D, D_none))
            values["model"].append(value)
            values["sequence"].append(float(from_sequences(D, D_none)))
            values["numpy"].append(_numpy_log_density(D, D_none, problem))
            values["evidence_from_density"].append(
                value - _coupled_log_posterior(D, D_none, problem)
            )
        out[name] = dict(values, evidence=_log_evidence(problem))
    return out


def _check_log_density_cases(results, tol):
    for name, r in results.items():
        for key in ("numpy", "sequence"):
            np.testing.assert_allclose(
                r["model"], r[key], rtol=0, atol=tol, err_msg=f"{name} {key}"
            )
        # log p(D, H) - log p(D | H) is the same at every D: the evidence log p(H).
        np.testing.assert_allclose(
            r["evidence_from_density"], r["evidence"], rtol=0, atol=tol, err_msg=f"{name}"
        )


def test_log_density_matches_closed_form_float64():
    env = {**os.environ, "JAX_ENABLE_X64": "1", "JAX_PLATFORMS": "cpu"}
    run = subprocess.run(
        [sys.executable, __file__], env=env, capture_output=True, text=True, timeout=600
    )
    assert run.returncode == 0, run.stderr
    results = json.loads(run.stdout.strip().splitlines()[-1])
    assert set(results) == {"homogeneous", "none", "two_mentors", "two_mentors_none", "sparse"}
    _check_log_density_cases(results, tol=1e-8)  # float64: 1e-8 absolute on values ~ -50


def test_log_density_matches_closed_form_float32():
    # Two cases (the float64 test has them all): float32 on values ~ -50.
    _check_log_density_cases(_log_density_cases(("none", "two_mentors_none")), tol=1e-3)


def test_log_density_without_mentor_data_reduces_to_dirichlet():
    """No mentors, or mentors without counts: the observer-only posterior (docs/model.md §1.1)."""
    problem = _sparse()
    D = _random_rows(np.random.default_rng(11), problem["prior"])
    log_c = np.where(problem["observer_counts"] > 0, np.log(np.where(D > 0, D, 1)), 0)
    expected = _log_dirichlet(D, problem["prior"]) + np.sum(problem["observer_counts"] * log_c)
    for mentor_counts in (np.zeros((0, 4, 4)), np.zeros((2, 4, 4))):
        value = model.log_density_enumerated(
            D, problem["prior"], problem["observer_counts"], mentor_counts
        )
        np.testing.assert_allclose(value, expected, rtol=1e-5)


def test_log_density_is_jittable():
    problem = _homogeneous()
    D = _random_rows(np.random.default_rng(0), problem["prior"])
    value = model.log_density_enumerated(D, **problem)
    jitted = jax.jit(lambda D: model.log_density_enumerated(D, **problem))(jnp.asarray(D))
    np.testing.assert_allclose(jitted, value, rtol=1e-6)


# ---------------------------------------------------------------------------------------------
# 2. NUTS against the closed form
# ---------------------------------------------------------------------------------------------


def _nuts(name):
    problem = dict(
        homogeneous=_homogeneous, none=_with_none, two_mentors=_two_mentors, sparse=_sparse
    )[name]()
    states = SPARSE_STATES if name == "sparse" else None
    key = jax.random.key(sum(map(ord, name)))
    return problem, model.run_nuts(key, **problem, states=states, **NUTS_SETTINGS)


def _errors(result, args, weights, marginals, states):
    """Max |errors| in MCSE units of the mean, variance and `π_m` frequencies (non-constant
    entries), each from the exact moments (`validation_metrics.summand_moments`).

    `args`: `(prior, observer_counts, mentor_counts)`; `weights`: as `posterior_moments`
    takes them; `marginals`: `[J, S, A']`.
    """
    mean, var = (np.asarray(x)[states] for x in posterior.posterior_moments(*args, weights))
    m = metrics.SummandMoments(*(x[states] for x in metrics.summand_moments(*args, weights)))
    D = result.D
    varying = var > 0
    z_mean = metrics.mcse_errors(D, mean, "mean", sd=m.mean_sd, skewness=m.mean_skewness)
    z_var = metrics.mcse_errors(D, var, "var", sd=m.var_sd, skewness=m.var_skewness)
    actions = result.mentor_action  # [C, N, J, S']
    num_choices = np.shape(marginals)[-1]
    indicators = actions[..., None] == np.arange(num_choices)  # [C, N, J, S', A']
    z_freq = metrics.mcse_errors(indicators, np.asarray(marginals)[:, states], "freq")
    errors = dict(mean=z_mean[varying], var=z_var[varying], freq=z_freq)
    return {q: np.abs(z).max() for q, z in errors.items()}


def _check_diagnostics(result):
    assert result.diagnostics.max_rhat < 1.01
    assert result.diagnostics.min_ess_bulk > 400
    assert result.diagnostics.num_divergences == 0


def test_nuts_homogeneous_and_coupled_joint():
    problem, result = _nuts("homogeneous")
    args = (problem["prior"], problem["observer_counts"], problem["mentor_counts"][0])
    weights = posterior.mentor_action_posterior(*args)
    errors = _errors(result, args, weights, np.asarray(weights)[None], np.arange(2))
    assert max(errors.values()) < MAX_MCSE, errors
    _check_diagnostics(result)
    _check_coupled_joint(problem, result)  # one NUTS run for both checks


def _check_coupled_joint(problem, result):
    """At state 0 (w = 1/2, 1/2) exactly one action carries the mentor counts, so the rows of
    the two actions are negatively correlated; the factored posterior has covariance 0."""
    args = (problem["prior"], problem["observer_counts"], problem["mentor_counts"][0])
    weights = np.asarray(posterior.mentor_action_posterior(*args))  # [S, A]
    mean = np.asarray(posterior.posterior_moments(*args, weights)[0])[0]  # [A, T] at state 0
    given = [  # the mean at state 0 given the mentor's action m
        np.asarray(posterior.posterior_moments(*args, np.eye(2)[[m, m]])[0])[0] for m in range(2)
    ]
    coupled = sum(w * g[0, 0] * g[1, 0] for w, g in zip(weights[0], given, strict=True))
    coupled -= mean[0, 0] * mean[1, 0]
    assert coupled < -0.01
    x = result.D[:, :, 0, :, 0]  # [C, N, A]
    product = (x[..., 0] - x[..., 0].mean()) * (x[..., 1] - x[..., 1].mean())
    assert abs(metrics.mcse_errors(product, coupled, "mean")) < MAX_MCSE
    assert abs(metrics.mcse_errors(product, 0.0, "mean")) > 2 * MAX_MCSE  # not the factored joint
    # The closed-form samplers: coupled has this covariance, factored has none.
    num_samples = 20_000
    for coupled_sampling, expected in [(True, coupled), (False, 0.0)]:
        rows = posterior.sample_dynamics(
            jax.random.key(5), *args, weights, num_samples=num_samples, coupled=coupled_sampling
        )
        y = np.asarray(rows[:, 0, :, 0], np.float64)
        product = (y[:, 0] - y[:, 0].mean()) * (y[:, 1] - y[:, 1].mean())
        mcse = product.std() / np.sqrt(num_samples)  # independent draws
        assert abs(product.mean() - expected) < MAX_MCSE * mcse, coupled_sampling


def test_nuts_with_none():
    problem, result = _nuts("none")
    args = (problem["prior"], problem["observer_counts"], problem["mentor_counts"][0])
    none_prior = np.broadcast_to(problem["none_prior"], (2, 3))
    weights = posterior.mentor_action_posterior(
        *args, none_prior=none_prior, action_prior=problem["action_prior"]
    )
    assert np.all((np.asarray(weights) > 0.1) & (np.asarray(weights) < 0.9))  # all mixed
    errors = _errors(result, args, weights, np.asarray(weights)[None], np.arange(2))
    # The ⊥ row is Dir(n_⊥ + c_m) with probability w(⊥), else Dir(n_⊥): the Eq. 3 mixture of
    # a one-action problem with prior n_⊥ and weights (w(⊥), 1 - w(⊥)).
    w_none = np.asarray(weights)[:, -1]
    mean_none, var_none = posterior.posterior_moments(
        none_prior[:, None, :],
        np.zeros((2, 1, 3)),
        problem["mentor_counts"][0],
        np.stack([w_none, 1 - w_none], -1),
    )
    D_none = result.D_none[:, :, 0]  # [C, N, S, T]
    errors["mean_none"] = np.abs(
        metrics.mcse_errors(D_none, np.asarray(mean_none)[:, 0], "mean")
    ).max()
    errors["var_none"] = np.abs(
        metrics.mcse_errors(D_none, np.asarray(var_none)[:, 0], "var")
    ).max()
    assert max(errors.values()) < MAX_MCSE, errors
    _check_diagnostics(result)


def test_nuts_two_mentors():
    problem, result = _nuts("two_mentors")
    args = (problem["prior"], problem["observer_counts"], problem["mentor_counts"])
    joint = posterior.joint_mentor_posterior(*args)
    marginals = posterior.marginal_mentor_posteriors(joint, 2)  # [J, S, A]
    errors = _errors(result, args, joint, marginals, np.arange(2))
    # The joint assignment frequencies too (the mentors share D, so they are dependent).
    actions = result.mentor_action
    pairs = actions[:, :, 0, :, None, None] == np.arange(2)[:, None]
    pairs = pairs & (actions[:, :, 1, :, None, None] == np.arange(2))  # [C, N, S, A, A]
    errors["joint"] = np.abs(metrics.mcse_errors(pairs, joint, "freq")).max()
    assert max(errors.values()) < MAX_MCSE, errors
    _check_diagnostics(result)
    _check_layout(result)


def _check_layout(result):
    draws = (NUTS_SETTINGS["num_chains"], NUTS_SETTINGS["num_samples"])  # chain-major
    assert result.D.shape == (*draws, 2, 2, 3)
    assert result.D_none is None
    assert result.mentor_action.shape == (*draws, 2, 2)
    assert np.issubdtype(result.mentor_action.dtype, np.integer)
    posterior_group = result.idata["posterior"]
    assert set(posterior_group.data_vars) == {"D", "mentor_action"}
    assert dict(posterior_group.sizes) == dict(
        chain=2, draw=1000, state=2, action=2, slot=3, mentor=2
    )
    assert "diverging" in result.idata["sample_stats"].data_vars


def test_nuts_sparse_prior_on_a_subset_of_states():
    problem, result = _nuts("sparse")
    np.testing.assert_array_equal(result.states, SPARSE_STATES)
    assert np.all(result.D[:, :, ~(problem["prior"][SPARSE_STATES] > 0)] == 0)
    args = (problem["prior"], problem["observer_counts"], problem["mentor_counts"][0])
    weights = posterior.mentor_action_posterior(*args)
    errors = _errors(result, args, weights, np.asarray(weights)[None], SPARSE_STATES)
    assert max(errors.values()) < MAX_MCSE, errors
    _check_diagnostics(result)


def _flagworld_history(rng):
    """A FlagWorld history: 0-5 observer steps per (s, a), 0-9 steps of a random fixed mentor
    policy per state, from the true dynamics (no counts at reset states)."""
    from ppl_imitation.learning.domains import make_domain

    domain = make_domain("flagworld")
    S, A, T = domain.prior.shape
    policy = rng.integers(0, A, S)
    observer, mentor = np.zeros((S, A, T)), np.zeros((1, S, T))
    for s in np.flatnonzero(~domain.reset):
        for a in range(A):
            observer[s, a] = rng.multinomial(rng.integers(0, 6), domain.probs[s, a])
        mentor[0, s] = rng.multinomial(rng.integers(0, 10), domain.probs[s, policy[s]])
    return dict(prior=domain.prior, observer_counts=observer, mentor_counts=mentor)


@pytest.mark.slow
def test_nuts_on_a_flagworld_history():
    """S = 264, A = 4, T = 9: all states run (scaling), and a subset of 24 states checked
    against the closed form at the Bonferroni bound of its number of entries."""
    problem = _flagworld_history(np.random.default_rng(7))
    full = model.run_nuts(jax.random.key(8), **problem, num_warmup=200, num_samples=200)
    assert full.D.shape == (2, 200, 264, 4, 9) and np.all(np.isfinite(full.D))
    assert full.mentor_action.shape == (2, 200, 1, 264)
    states = np.random.default_rng(9).choice(264, 24, replace=False)
    result = model.run_nuts(jax.random.key(10), **problem, states=states, **NUTS_SETTINGS)
    args = (problem["prior"], problem["observer_counts"], problem["mentor_counts"][0])
    weights = posterior.mentor_action_posterior(*args)
    mean, var = posterior.posterior_moments(*args, weights)
    errors = _errors(result, args, weights, np.asarray(weights)[None], states)
    num_entries = 2 * np.sum(np.asarray(var)[states] > 0) + weights[states].size
    bound = max(MAX_MCSE, scipy.stats.norm.isf(0.05 / (2 * num_entries)))
    assert max(errors.values()) < bound, errors


if __name__ == "__main__":
    # Run as a script (with JAX_ENABLE_X64=1) by test_log_density_matches_closed_form_float64.
    assert jnp.result_type(float) == jnp.float64, "run with JAX_ENABLE_X64=1"
    print(json.dumps(_log_density_cases()))


def test_nuts_on_a_single_state_with_one_mentor():
    """The smallest problem (S = 1, J = 1, where NumPyro drops both size-1 plate dims of the
    `infer_discrete` draw) still gives `[N, J, S]` actions that match the closed form."""
    prior = np.ones((1, 3, 4))
    observer_counts = np.zeros((1, 3, 4))
    observer_counts[0, 0, 1], observer_counts[0, 1, 2] = 3, 3
    mentor_counts = np.zeros((1, 1, 4))
    mentor_counts[0, 0, 1], mentor_counts[0, 0, 2] = 2, 1
    result = model.run_nuts(
        jax.random.key(11), prior, observer_counts, mentor_counts, **NUTS_SETTINGS
    )
    assert result.mentor_action.shape[2:] == (1, 1)
    weights = posterior.mentor_action_posterior(prior, observer_counts, mentor_counts[0])
    assert np.all((np.asarray(weights) > 0.05) & (np.asarray(weights) < 0.95))  # mixed
    args = (prior, observer_counts, mentor_counts[0])
    errors = _errors(result, args, weights, np.asarray(weights)[None], np.arange(1))
    assert max(errors.values()) < MAX_MCSE, errors
    _check_diagnostics(result)
