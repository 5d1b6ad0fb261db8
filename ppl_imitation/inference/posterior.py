"""The closed-form imitation posterior (Price & Boutilier, IJCAI 2003; docs/model.md §1.2-1.4).

Index conventions. Arrays have leading batch axes `...` (usually states `[S]`), then `A`
observer actions, then `T` successor slots: `prior` and `observer_counts` are
`[..., A, T]`; `mentor_counts` is `[..., T]` for one mentor or `[J, ..., T]` for `J`
mentors. A prior entry of 0 marks an unsupported slot. `alpha = prior + observer_counts` is
the observer-only posterior (docs/model.md §1.1). The candidates for the mentor's action at a state
are the `A` observer actions and, when `none_prior` (the Dirichlet prior of "none of the
above", `[..., T]`, docs/model.md §1.3) is given, `⊥` as index `A`: weights have `A' = A` or
`A + 1` entries, one trailing axis per mentor.

* Eq. 4: `w(a) = P(π_m = a | H) ∝ P(π_m = a) L(a)` with, exactly,
  `log L(a) = log B(alpha_a + c_m) - log B(alpha_a)`, or the paper's Eq. 5 estimator
  `L̂(a) = (1/K) Σ_k Π_t θ_kt^{c_mt}`, `θ_k ~ Dir(alpha_a)`.
* Eq. 3: `P(D^a | H) = w(a) Dir(alpha_a + c_m) + (1 - w(a)) Dir(alpha_a)`. With `J`
  mentors (docs/model.md §1.4) it is a mixture over joint assignments `(a_1, ..., a_J)`; mentors
  with the same action pool their counts in that action's row.

Numerics: the exact weights use the Dirichlet-multinomial pmf of `c_m` (`L` times the
multinomial coefficient of `c_m`, the same for every candidate), built from `betaln`; in
float32 their log-likelihood differences are off by about 1e-3 at counts near 2 x 10^5
(weights off by a few 1e-4; float64 is exact to rounding), where the naive difference of
`lgamma` sums loses about one unit of log-likelihood. Dirichlet draws are made in log
space, so tiny concentrations do not underflow, and rows with one supported slot are exact
point masses.

All functions are pure and work under `jax.jit` and `jax.vmap`, in float32 and float64.
Inputs are checked when concrete (`ValueError` naming the argument); under a transformation
only shapes are checked, unless through `checked` and `raising`, which check the values
with `checkify` (docs/testing.md). `method`, `num_samples` and `coupled` must be
static.
"""

import inspect
import itertools
from functools import partial, wraps

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import checkify

from ppl_imitation.inference import gamma, likelihood
from ppl_imitation.inference.gamma import sample_log_dirichlet
from ppl_imitation.inference.likelihood import log_beta, log_marginal_likelihood
from ppl_imitation.inference.problem import CheckedProblem, value_conditions

__all__ = [
    "METHODS",
    "checked",
    "joint_mentor_posterior",
    "log_beta",
    "log_marginal_likelihood",
    "marginal_mentor_posteriors",
    "mentor_action_posterior",
    "posterior_moments",
    "raising",
    "sample_dynamics",
    "sample_log_dirichlet",
    "state_prior",
    "supported_entries",
]

METHODS = ("exact", "sampled")


def state_prior(prior):
    """The Dirichlet prior of a row the state's actions may all reach: `max_a n^{s,a}`.

    The agents' prior of "none of the above" (`none_prior`, docs/model.md §1.3) and of the
    implicit imitator's mentor model: every successor some action supports, at that
    action's strength. `prior [..., A, T] -> [..., T]`.
    """
    return jnp.max(jnp.asarray(prior), axis=-2)


def mentor_action_posterior(
    prior,
    observer_counts,
    mentor_counts,
    *,
    action_prior=None,
    none_prior=None,
    method="exact",
    key=None,
    num_samples=10,
):
    """Posterior over the mentor's action at each state, `P(π_m(s) = a | H)` (Eq. 4).

    Args:
      prior: `[..., A, T]` Dirichlet prior `n`, 0 on unsupported slots.
      observer_counts: `[..., A, T]`.
      mentor_counts: `[..., T]`.
      action_prior: `[..., A']` (broadcast), `P(π_m(s) = a)`; default uniform over the
        `A'` candidates (`1 / (A + 1)` each with `⊥`).
      none_prior: `[..., T]` Dirichlet prior of `⊥`; `None` (default) leaves `⊥` out.
      method: `"exact"` (Dirichlet-multinomial ratio) or `"sampled"` (Eq. 5 with
        `num_samples` draws per candidate, needs `key`).
      key: PRNG key, for `method="sampled"`.
      num_samples: `K` in Eq. 5 (the paper uses 10).

    Returns:
      `[..., A']` weights, `⊥` last when `none_prior` is given. A candidate whose prior
      does not support every successor the mentor produced gets weight 0; inputs where no
      candidate with positive prior probability does raise `ValueError`.

    Examples:
      Two actions, two successors, uniform prior; the observer saw action 0 lead to slot 0
      twice and action 1 to slot 1 twice, the mentor went to slot 0 once. Then
      `L(a) = alpha_a0 / Σ_t alpha_at` is 3/4 and 1/4; with `⊥` (prior `[1, 1]`)
      `L(⊥) = 1/2`, and each candidate has prior 1/3:

      >>> prior = np.ones((2, 2))
      >>> observer_counts = np.array([[2.0, 0.0], [0.0, 2.0]])
      >>> mentor_counts = np.array([1.0, 0.0])
      >>> w = mentor_action_posterior(prior, observer_counts, mentor_counts)
      >>> np.asarray(w, float).round(6)
      array([0.75, 0.25])
      >>> w_none = mentor_action_posterior(
      ...     prior, observer_counts, mentor_counts, none_prior=np.ones(2)
      ... )
      >>> np.asarray(w_none, float).round(6)
      array([0.5     , 0.166667, 0.333333])
    """
    problem, _ = _inputs(
        prior,
        observer_counts,
        mentor_counts,
        joint=False,
        none_prior=none_prior,
        action_prior=action_prior,
        method=method,
        key=key,
        num_samples=num_samples,
    )
    return _mentor_action_posterior(
        key,
        problem.alpha,
        problem.mentor_counts[0],
        problem.none_prior,
        jnp.log(problem.action_prior[0]),
        method=method,
        num_samples=num_samples,
    )


def joint_mentor_posterior(
    prior, observer_counts, mentor_counts, *, action_prior=None, none_prior=None
):
    """Exact posterior over the joint assignment of `J` mentors' actions (docs/model.md §1.4).

    `P(a_1..a_J | H) ∝ Π_j P(a_j) Π_a B(alpha_a + Σ_{j: a_j = a} c^j) / B(alpha_a)`, times
    `B(n_⊥ + c^j) / B(n_⊥)` for each mentor with `a_j = ⊥` (each such mentor has its own
    unknown action, so `⊥` mentors do not pool). Enumerates `A'^J` assignments per state.

    Args:
      prior: `[..., A, T]`.
      observer_counts: `[..., A, T]`.
      mentor_counts: `[J, ..., T]`.
      action_prior: `[J, ..., A']` (broadcast), each mentor's `P(π_m^j(s) = a)`; default
        uniform.
      none_prior: `[..., T]` Dirichlet prior of `⊥`; `None` leaves `⊥` out.

    Returns:
      `[..., A', ..., A']` joint weights, one trailing axis per mentor (`J = 1` gives
      `mentor_action_posterior`); see `marginal_mentor_posteriors`.
    """
    problem, _ = _inputs(
        prior,
        observer_counts,
        mentor_counts,
        joint=True,
        none_prior=none_prior,
        action_prior=action_prior,
    )
    return _joint_mentor_posterior(
        problem.alpha, problem.mentor_counts, problem.none_prior, jnp.log(problem.action_prior)
    )


def marginal_mentor_posteriors(joint, num_mentors):
    """Each mentor's marginal action posterior from a joint one.

    Args:
      joint: `[..., A', ..., A']` with `num_mentors` trailing axes.
      num_mentors: `J`.

    Returns:
      `[J, ..., A']`.
    """
    if not 1 <= num_mentors <= np.ndim(joint):
        raise ValueError(
            f"num_mentors: expected 1..{np.ndim(joint)} (the trailing axes of joint), "
            f"got {num_mentors}"
        )
    axes = range(np.ndim(joint) - num_mentors, np.ndim(joint))
    return jnp.stack([jnp.sum(joint, tuple(b for b in axes if b != a)) for a in axes])


def posterior_moments(prior, observer_counts, mentor_counts, weights):
    """Mean and variance of every `D^{s,a}_t` under the Eq. 3 mixture.

    Args:
      prior: `[..., A, T]`.
      observer_counts: `[..., A, T]`.
      mentor_counts: `[..., T]`, or `[J, ..., T]` for `J` mentors.
      weights: `[..., A']` as from `mentor_action_posterior` (a `⊥` column only lowers
        the mass of the mentor components), or `[..., A', ..., A']` from
        `joint_mentor_posterior`.

    Returns:
      `(mean, var)`, each `[..., A, T]`; 0 on unsupported slots.

    Examples:
      The problem of `mentor_action_posterior`'s example: row 0 is `0.75 Dir([4, 1]) +
      0.25 Dir([3, 1])`, with mean `0.75 [4, 1] / 5 + 0.25 [3, 1] / 4`:

      >>> prior = np.ones((2, 2))
      >>> observer_counts = np.array([[2.0, 0.0], [0.0, 2.0]])
      >>> mentor_counts = np.array([1.0, 0.0])
      >>> w = mentor_action_posterior(prior, observer_counts, mentor_counts)
      >>> mean, var = posterior_moments(prior, observer_counts, mentor_counts, w)
      >>> np.asarray(mean, float).round(6)
      array([[0.7875, 0.2125],
             [0.2875, 0.7125]])
    """
    problem, weights = _inputs(prior, observer_counts, mentor_counts, weights=weights)
    return _posterior_moments(problem.alpha, problem.mentor_counts, weights)


def sample_dynamics(
    key, prior, observer_counts, mentor_counts, weights, *, num_samples, coupled=True, support=None
):
    """Transition rows drawn from the imitation posterior (docs/model.md §1.2).

    `coupled=True` draws the exact joint: one mentor action per state from `weights` (all
    mentors' actions, for joint weights), then `D^{s,a} ~ Dir(alpha + counts of the mentors
    assigned to a)`; drawing `⊥` gives no row the counts. `coupled=False` is the paper's
    factored form: every `(s, a)` draws its own assignment, so each row has its exact Eq. 3
    marginal but rows at one state are independent.

    Args:
      key: PRNG key.
      prior: `[..., A, T]`.
      observer_counts: `[..., A, T]`.
      mentor_counts: `[..., T]`, or `[J, ..., T]`.
      weights: `[..., A']`, or `[..., A', ..., A']` for `J` mentors.
      num_samples: number of draws.
      coupled: one assignment per state (exact joint) or per row (factored).
      support: `None`, or `supported_entries(prior)`: then the Gammas are drawn at those
        entries alone, one sample at a time (the same distribution, another random stream;
        for sparse priors such as whole MDPs, where it saves the draws on unsupported slots
        and the memory of all samples' intermediates at once).

    Returns:
      `[num_samples, ..., A, T]` rows, exactly 0 on unsupported slots.
    """
    problem, weights = _inputs(
        prior, observer_counts, mentor_counts, weights=weights, num_samples=num_samples
    )
    if support is not None:
        support = _checked_support(support, problem.prior)
    return _sample_dynamics(
        key,
        problem.alpha,
        problem.mentor_counts,
        weights,
        support,
        num_samples=num_samples,
        coupled=coupled,
    )


# `supported_entries` pads to a multiple of this fraction of the entries, so that priors of one
# shape whose supports differ by a few entries (FlagWorld and its moved goal) give arrays of
# one shape: one compiled program.
SUPPORT_BUCKETS = 16


def supported_entries(prior):
    """The flat indices `int32 [E]` of the supported entries (`prior > 0`) of `prior
    [..., A, T]` in C order, padded with `prior.size` (no entry) up to a multiple of
    `ceil(prior.size / SUPPORT_BUCKETS)`: `sample_dynamics`'s `support` (NumPy, once
    per prior)."""
    prior = np.asarray(prior)
    index = np.flatnonzero(prior > 0)
    bucket = -(-prior.size // SUPPORT_BUCKETS)
    padded = np.full(-(-index.size // bucket) * bucket, prior.size, np.int32)
    padded[: index.size] = index
    return padded


def _checked_support(support, prior):
    support = jnp.asarray(support)
    if support.ndim != 1 or not jnp.issubdtype(support.dtype, jnp.integer):
        raise ValueError(
            f"support: expected a 1-D integer array, got {support.dtype}{support.shape}"
        )
    if not isinstance(prior, jax.core.Tracer) and not isinstance(support, jax.core.Tracer):
        if not np.array_equal(np.asarray(support), supported_entries(prior)):
            raise ValueError(
                "support: expected supported_entries(prior), the entries where prior > 0"
            )
    return support


@partial(jax.jit, static_argnames=("method", "num_samples"))
def _mentor_action_posterior(
    key, alpha, mentor_counts, none_prior, log_action_prior, *, method, num_samples
):
    candidates = (
        alpha if none_prior is None else jnp.concatenate([alpha, none_prior[..., None, :]], -2)
    )
    if method == "exact":
        log_l = likelihood.log_dirichlet_multinomial(candidates, mentor_counts[..., None, :])
    else:
        log_l = likelihood.log_likelihood_sampled(key, candidates, mentor_counts, num_samples)
    return jax.nn.softmax(log_action_prior + log_l, -1)


@jax.jit
def _joint_mentor_posterior(alpha, mentor_counts, none_prior, log_action_prior):
    (num_mentors, *batch, num_slots), num_choices = mentor_counts.shape, log_action_prior.shape[-1]
    table = _assignments(num_choices, num_mentors)  # [K, J]
    rows = alpha  # [..., R, T]: the actions, then with ⊥ one private ⊥ row per mentor
    if none_prior is not None:
        none_rows = jnp.broadcast_to(none_prior[..., None, :], (*batch, num_mentors, num_slots))
        rows = jnp.concatenate([alpha, none_rows], -2)
    carries = _carries(table, alpha.shape[-2], with_none=none_prior is not None)  # [K, R, J]
    counts = jnp.moveaxis(mentor_counts, 0, -2)  # [..., J, T]
    loads = jnp.asarray(carries, alpha.dtype) @ counts[..., None, :, :]  # [..., K, R, T]
    log_joint = sum(p[..., table[:, j]] for j, p in enumerate(log_action_prior))
    log_joint += jnp.sum(likelihood.log_dirichlet_multinomial(rows[..., None, :, :], loads), -1)
    # Each row's pmf holds the multinomial coefficient of its counts; where a row pools
    # several mentors, swap it for the product of theirs (the same for every assignment).
    own = jnp.einsum("krj,...j->...kr", carries, likelihood.log_multinomial(counts))
    pooling = jnp.where(carries.sum(-1) > 1, own - likelihood.log_multinomial(loads), 0)
    joint = jax.nn.softmax(log_joint + jnp.sum(pooling, -1), -1)
    return joint.reshape((*batch, *(num_choices,) * num_mentors))


@jax.jit
def _mixture(alpha, mentor_counts, weights):
    """The Eq. 3 mixture's components: probabilities `[..., K, 1, 1]` and Dirichlet
    concentrations `[..., K, A, T]`, one per joint assignment `k`."""
    batch, num_actions = alpha.shape[:-2], alpha.shape[-2]
    table = _assignments(_num_choices(weights, mentor_counts), mentor_counts.shape[0])
    counts = jnp.moveaxis(mentor_counts, 0, -2)[..., None, :, :]  # [..., 1, J, T]
    loads = jnp.asarray(_carries(table, num_actions), alpha.dtype) @ counts  # [..., K, A, T]
    concentration = jnp.where(alpha[..., None, :, :] > 0, alpha[..., None, :, :] + loads, 0)
    return weights.reshape(batch + (-1, 1, 1)), concentration


def _posterior_moments(alpha, mentor_counts, weights):
    p, concentration = _mixture(alpha, mentor_counts, weights)
    total = jnp.sum(concentration, -1, keepdims=True)
    mean_k = concentration / total
    var_k = mean_k * (1 - mean_k) / (total + 1)
    mean = jnp.sum(p * mean_k, -3)
    # Σ_k p_k (var_k + mean_k²) - mean², written without the cancellation.
    var = jnp.sum(p * (var_k + (mean_k - mean[..., None, :, :]) ** 2), -3)
    return mean, var


@partial(jax.jit, static_argnames=("num_samples", "coupled"))
def _sample_dynamics(key, alpha, mentor_counts, weights, support, *, num_samples, coupled):
    key_assign, key_rows = jax.random.split(key)
    batch, num_actions = alpha.shape[:-2], alpha.shape[-2]
    table = jnp.asarray(_assignments(_num_choices(weights, mentor_counts), mentor_counts.shape[0]))
    log_p = jnp.log(weights.reshape(batch + (1, -1)))  # [..., 1, K]
    shape = (num_samples,) + batch + (1 if coupled else num_actions, log_p.shape[-1])
    gumbel = jax.random.gumbel(key_assign, (np.prod(shape, dtype=int),), alpha.dtype)
    assignment = jnp.argmax(log_p + gumbel.reshape(shape), -1)  # categorical, flat draws
    carries = table[assignment] == jnp.arange(num_actions)[:, None]  # [N, ..., A, J]
    loads = carries.astype(alpha.dtype) @ jnp.moveaxis(mentor_counts, 0, -2)
    concentration = jnp.where(alpha > 0, alpha + loads, 0)
    if support is None:
        return jnp.exp(sample_log_dirichlet(key_rows, concentration))

    def one_sample(key, concentration):  # [..., A, T] -> [..., A, T], Gammas at `support`
        flat = concentration.reshape(-1)  # the padding of `support` reads 1, and is dropped
        drawn = gamma.log_gamma(key, flat.at[support].get(mode="fill", fill_value=1))
        log_g = jnp.full_like(flat, -jnp.inf).at[support].set(drawn, mode="drop")
        return jnp.exp(jax.nn.log_softmax(log_g.reshape(concentration.shape), -1))

    keys = jax.random.split(key_rows, num_samples)
    return jax.lax.map(lambda pair: one_sample(*pair), (keys, concentration))


def _num_choices(weights, mentor_counts):
    """`A'`, the candidates of a mentor's action, from joint weights `[..., A', ..., A']`
    (1 without mentors: their weights have no mentor axis)."""
    return weights.shape[-1] if mentor_counts.shape[0] else 1


def _assignments(num_choices, num_mentors):
    """`[A'^J, J]`: every joint assignment, in the C order of `J` axes of size `A'`."""
    product = list(itertools.product(range(num_choices), repeat=num_mentors))
    return np.array(product, np.int32).reshape(len(product), num_mentors)  # J = 0: [[]]


def _carries(table, num_actions, *, with_none=False):
    """`[K, R, J]` bool: assignment `k` puts mentor `j`'s counts in row `r`.

    The rows are the `A` actions, then (`with_none`) one private `⊥` row per mentor.
    """
    carries = table[:, None, :] == np.arange(num_actions)[:, None]
    if with_none:
        own_none = (table == num_actions)[:, None, :] & np.eye(table.shape[1], dtype=bool)
        carries = np.concatenate([carries, own_none], 1)
    return carries


def _inputs(
    prior,
    observer_counts,
    mentor_counts,
    *,
    joint=None,
    none_prior=None,
    action_prior=None,
    weights=None,
    method="exact",
    key=None,
    num_samples=1,
):
    """Checks and converts the arguments of every public function: the options here, the
    problem by `CheckedProblem.from_arrays` and `CheckedProblem.check` (see the module
    docstring).

    `joint` says whether `mentor_counts` has a mentor axis (`None`: infer from its rank);
    the functions that compute weights (`joint` not `None`) complete `action_prior`
    with its default. Returns `(problem, weights)` (`weights` shape-checked, or None).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    if method == "sampled" and key is None:
        raise ValueError('key: method="sampled" needs a PRNG key, got None')
    if isinstance(num_samples, bool) or not isinstance(num_samples, int | np.integer):
        raise ValueError(f"num_samples: expected an integer >= 1, got {num_samples!r}")
    if num_samples < 1:
        raise ValueError(f"num_samples: expected an integer >= 1, got {num_samples}")
    problem = CheckedProblem.from_arrays(
        prior,
        observer_counts,
        mentor_counts,
        none_prior=none_prior,
        action_prior=action_prior,
        mentor_axis=joint,
        complete_action_prior=joint is not None,
    )
    weights = None if weights is None else problem.as_weights(weights)
    problem.check(weights)
    return problem, weights


def checked(function):
    """`function`, a public function of this module, with its value checks under `jax.jit`.

    On concrete arguments it is `function` (which raises `ValueError`). On traced ones
    (under `jax.jit`, `jax.vmap`, `lax.scan`) it adds `checkify.check`s of the same
    value conditions with the same messages: entries finite and non-negative, every prior row
    with a supported slot, no counts on unsupported slots, action priors and weights summing to
    1, mentor counts that some candidate with positive prior probability supports, no weight
    on a candidate that does not. Under `vmap` the reported index is within one mapped slice.
    Functionalise the outermost function with `raising` (or `checkify.checkify`); without
    it JAX refuses to stage the checks. checkify cannot batch a while loop, so do not `vmap`
    `checked(sample_dynamics)` inside `raising`: give it leading batch axes instead.

    Example: `raising(jax.jit(jax.vmap(checked(mentor_action_posterior))))(prior, ...)`.
    """
    if function not in _CHECKABLE:
        names = ", ".join(f.__name__ for f in _CHECKABLE)
        raise ValueError(f"function: expected one of {names}, got {function!r}")
    signature = inspect.signature(function)

    @wraps(function)
    def run(*args, **kwargs):
        out = function(*args, **kwargs)
        arguments = signature.bind(*args, **kwargs).arguments
        names = ("prior", "observer_counts", "mentor_counts", "none_prior", "action_prior")
        given = {name: arguments.get(name) for name in names + ("weights",)}
        if not any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(given)):
            return out  # function checked the values
        problem, weights = _inputs(**given, joint=_CHECKABLE[function])
        conditions = value_conditions(problem, weights=weights, xp=jnp)
        for name, what, mask in conditions:
            # The message of the eager check: the index as a Python tuple, (i,) or (i, j, ...).
            index = jnp.unravel_index(jnp.argmax(mask.reshape(-1)), mask.shape) if mask.ndim else ()
            where = f" (first at index ({', '.join(['{}'] * mask.ndim)}{',' * (mask.ndim == 1)}))"
            checkify.check(~jnp.any(mask), f"{name}: {what}" + where * bool(mask.ndim), *index)
        return out

    return run


def raising(function):
    """`function` under `checkify.checkify`, raising `ValueError` when a check fails.

    Wrap the outermost function: it may be jitted and vmapped and call `checked`
    functions. The `ValueError` has the message of the first failed check, e.g.
    `"mentor_counts: expected finite, non-negative entries (first at index (0, 2))"`.
    """
    checkified = checkify.checkify(function)

    @wraps(function)
    def run(*args, **kwargs):
        error, out = checkified(*args, **kwargs)
        message = error.get()
        if message is not None:
            raise ValueError(message.removesuffix(" (`check` failed)"))
        return out

    return run


# The functions `checked` accepts, with the `joint` argument of `_inputs` for their arguments.
_CHECKABLE = {
    mentor_action_posterior: False,
    joint_mentor_posterior: True,
    posterior_moments: None,
    sample_dynamics: None,
}
