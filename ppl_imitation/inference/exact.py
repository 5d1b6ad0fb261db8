"""The exact closed form of the imitation posterior: the float64 NumPy reference of the
test-oracle kit `ppl_imitation.inference.testing` (see docs/testing.md).

`exact_weights` gives the posterior over the mentors' actions (Eq. 4 of docs/model.md, or the
joint weights of several mentors) and `exact_moments` the mean and variance of every
transition probability under the Eq. 3 mixture. They are written in float64 NumPy and SciPy,
independently of `ppl_imitation.inference.posterior`, so that the kit's checks compare the project's
functions (or a user's) with an answer that shares no code with them. Both take a
`testing.Problem` (see `ppl_imitation.inference.testing` for the shapes).
"""

import itertools

import numpy as np
from scipy.special import gammaln, softmax

__all__ = ["exact_moments", "exact_weights"]


def exact_weights(problem):
    """The exact posterior over the mentors' actions (Eq. 4; several mentors, docs/model.md).

    `P(a_1..a_J | H) ∝ Π_j P(a_j) Π_a L(alpha_a; Σ_{j: a_j = a} c^j) Π_{j: a_j = ⊥}
    L(n_⊥; c^j)` with `log L(alpha; c) = log B(alpha + c) - log B(alpha)` over the slots
    `alpha` supports (`-inf` when `c` falls outside them), in float64.

    Returns:
      `[S, A']` for one mentor, `[S, A', ..., A']` (`J` axes) for `J` mentors.
    """
    alpha, counts = _alpha(problem), problem.mentor_counts
    (num_mentors, num_states, _), num_actions = counts.shape, alpha.shape[1]
    num_choices = num_actions + (problem.none_prior is not None)
    table = _assignments(num_choices, num_mentors)  # [K, J]
    loads = np.einsum("kaj,jst->skat", _carries(table, num_actions), counts)
    log_w = np.sum(_log_likelihood(alpha[:, None], loads), -1)  # [S, K]
    if problem.none_prior is not None:
        log_none = _log_likelihood(problem.none_prior, counts)  # [J, S]
        log_w += np.sum(np.where(table.T[:, None] == num_actions, log_none[..., None], 0), 0)
    if problem.action_prior is not None:
        with np.errstate(divide="ignore"):
            log_prior = np.log(problem.action_prior)  # [J, S, A']
        log_w += sum(log_prior[j][:, table[:, j]] for j in range(num_mentors))
    weights = softmax(log_w, -1)
    return weights.reshape((num_states,) + (num_choices,) * num_mentors)


def exact_moments(problem, weights=None):
    """Mean and variance of every `D^{s,a}_t` under the Eq. 3 mixture, in float64.

    Args:
      problem: a `Problem`.
      weights: as `exact_weights(problem)` returns (its default).

    Returns:
      `(mean, var)`, each `[S, A, T]`.
    """
    p, moments = _components(problem, weights, orders=2)  # [S, K], [r, S, K, A, T]
    mean = np.einsum("sk,skat->sat", p, moments[0])
    var_k = moments[1] - moments[0] ** 2
    var = np.einsum("sk,skat->sat", p, var_k + (moments[0] - mean[:, None]) ** 2)
    return mean, var


def _alpha(problem):
    return problem.prior + problem.observer_counts


def _log_likelihood(alpha, counts):
    """`log B(alpha + c) - log B(alpha)` over `alpha > 0`; `-inf` off the support."""
    alpha, counts = np.broadcast_arrays(alpha, counts)
    support = alpha > 0
    a, c = np.where(support, alpha, 1.0), np.where(support, counts, 0.0)
    log_l = np.sum(np.where(support, gammaln(a + c) - gammaln(a), 0), -1)
    log_l -= gammaln(np.sum(a * support, -1) + np.sum(c, -1)) - gammaln(np.sum(a * support, -1))
    return np.where(np.any((counts > 0) & ~support, -1), -np.inf, log_l)


def _assignments(num_choices, num_mentors):
    """`[A'^J, J]`: every joint assignment, in the C order of `J` axes of size `A'`."""
    return np.array(list(itertools.product(range(num_choices), repeat=num_mentors)))


def _carries(table, num_actions):
    """`[K, A, J]`: assignment `k` gives mentor `j`'s counts to action `a`."""
    return (table[:, None, :] == np.arange(num_actions)[:, None]).astype(float)


def _components(problem, weights, *, orders):
    """The mixture over joint assignments: `p [S, K]` and raw moments `[r, S, K, A, T]`.

    Given assignment `k`, row `a` is `Dir(alpha_a + loads_ka)`, so `D_t` is
    `Beta(c_t, c_0 - c_t)` with `E[D_t^r] = Π_{i<r} (c_t + i) / (c_0 + i)`; rows are
    independent given `k`. Returned for `r = 1..orders`.
    """
    weights = exact_weights(problem) if weights is None else np.asarray(weights, float)
    alpha, counts = _alpha(problem), problem.mentor_counts
    num_mentors, num_actions = counts.shape[0], alpha.shape[1]
    table = _assignments(weights.shape[-1], num_mentors)
    loads = np.einsum("kaj,jst->skat", _carries(table, num_actions), counts)
    concentration = np.where(alpha[:, None] > 0, alpha[:, None] + loads, 0.0)
    total = concentration.sum(-1, keepdims=True)
    factors = [(concentration + i) / (total + i) for i in range(orders)]
    moments = np.stack(list(itertools.accumulate(factors, np.multiply)))
    moments *= concentration > 0  # exactly 0 off the support
    return weights.reshape(len(alpha), -1), moments
