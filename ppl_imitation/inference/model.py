"""The exact joint model over `D` and `π_m` in NumPyro: the oracle of the closed form.

The model (docs/model.md §1.5) is the joint posterior of docs/model.md §1.2-1.4 (Eq. 2 of Price &
Boutilier 2003, with the "none of the above" action `⊥` of §1.3 and the `J` independent mentors
of §1.4):

    D^{s,a}   ~ Dir(n^{s,a})        site "D",      plates states x actions, value [S, A, T]
    D_⊥^{j,s} ~ Dir(n_⊥^s)          site "D_none", plates mentors x states, value [J, S, 1, T]
                                    (only with ⊥)
    π_j(s)    ~ P(π_m(s))           site "mentor_action", plates mentors x states, value
                                    [J, S, 1] in 0..A-1 (A means ⊥), enumerated in parallel
    observer  Π_{s,a,t} (D^{s,a}_t)^{c_o^{s,a,t}}
    mentor j  Π_{s,t} (D^{s,π_j(s)}_t)^{c_m^{j,s,t}}     (D^{s,A} = D_⊥^{j,s})

`π_m` is summed out exactly by NumPyro's funsor enumeration: given `D` the mentors' actions are
independent across mentors and states, so parallel enumeration inside the plates is exact.
NUTS runs on `D` alone; `π_m` is recovered per posterior draw with `infer_discrete`
(temperature 1). Mentors that pick the same observer action share its row of `D`
(docs/model.md §1.4); a mentor picking `⊥` at `s` uses its own row `D_⊥^{j,s}` (each such
mentor has its own unknown action, so `⊥` mentors do not pool, as in
`posterior.joint_mentor_posterior`).

Conventions: `S` states, `A` observer actions, `T` successor slots, `J` mentors. Data are
counts (`observer_counts [S, A, T]`, `mentor_counts [J, S, T]`) or raw transition sequences
(`observer_transitions = (s, a, t)`, int arrays `[N]`; `mentor_transitions`, one `(s, t)` pair
of int arrays `[N_j]` per mentor). Both give the likelihood of the ordered sequence (no
multinomial coefficient), so their log densities are equal.

Sparse priors: a prior entry of 0 marks an unsupported slot. `D` rows are
`sparse_dirichlet.SparseDirichlet` sites (a Dirichlet over the supported slots of each row,
exact zeros elsewhere), whose unconstrained space NUTS runs on; `D` stays a sample site with
the sparse Dirichlet density (what `log_density_enumerated` evaluates).

The posterior factorises over states, so `run_nuts(states=...)` may run NUTS on any subset of
states of a large history (e.g. FlagWorld, S = 264) and gives the exact posterior there.
"""

from typing import NamedTuple

import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
from numpyro.contrib.funsor import config_enumerate, enum, infer_discrete
from numpyro.contrib.funsor import log_density as enum_log_density
from numpyro.infer import MCMC, NUTS

from ppl_imitation.inference.problem import CheckedProblem
from ppl_imitation.inference.sparse_dirichlet import SparseDirichlet

__all__ = [
    "Diagnostics",
    "NutsResult",
    "imitation_model",
    "log_density_enumerated",
    "run_nuts",
]

# Plate dims: mentors -3, states -2, actions -1; enumeration starts left of them.
MAX_PLATE_NESTING = 3
FIRST_ENUM_DIM = -MAX_PLATE_NESTING - 1


# ---------------------------------------------------------------------------------------------
# The model
# ---------------------------------------------------------------------------------------------


def _masked_log(p, mask, fill):
    """log p on the supported slots, `fill` elsewhere (no NaN gradients at p = 0)."""
    return jnp.where(mask, jnp.log(jnp.where(mask, p, 1.0)), fill)


def imitation_model(
    prior,
    observer_counts=None,
    mentor_counts=None,
    *,
    action_prior=None,
    none_prior=None,
    observer_transitions=None,
    mentor_transitions=None,
):
    """The joint model of `D` and `π_m` (docs/model.md §1.2-1.4), data as counts or as sequences.

    Shapes are checked here; values are checked by `run_nuts` and `log_density_enumerated`.

    Args:
      prior: Dirichlet prior `n [S, A, T]` (0 = unsupported slot).
      observer_counts: `c_o [S, A, T]`, or None.
      mentor_counts: `c_m [J, S, T]`, or None.
      action_prior: `P(π_m(s) = a)` broadcastable to `[J, S, A']` (`A' = A + 1` with `⊥`
        last when `none_prior` is given); None for uniform over the `A'` choices.
      none_prior: the `⊥` Dirichlet `n_⊥ [S, T]` or `[T]`; None disables `⊥`.
      observer_transitions: `(s, a, t)` int arrays `[N]`, instead of `observer_counts`.
      mentor_transitions: one `(s, t)` pair of int arrays `[N_j]` per mentor, instead of
        `mentor_counts`.
    """
    prior = jnp.asarray(prior)
    num_states, num_actions, num_slots = prior.shape
    if mentor_counts is not None:
        num_mentors = jnp.shape(mentor_counts)[0]
    elif mentor_transitions is not None:
        num_mentors = len(mentor_transitions)
    else:
        num_mentors = 0
    num_choices = num_actions + (none_prior is not None)

    states = numpyro.plate("states", num_states, dim=-2)
    actions = numpyro.plate("actions", num_actions, dim=-1)

    support = prior > 0
    with states, actions:
        transition = numpyro.sample("D", SparseDirichlet(prior))

    if observer_transitions is not None:
        s, a, t = (jnp.asarray(x) for x in observer_transitions)
        # Finite logits off the support (Categorical validates them); exp() is exactly 0 there.
        logits = _masked_log(transition, support, jnp.finfo(transition.dtype).min)
        with numpyro.plate("observer_steps", s.shape[0], dim=-1):
            numpyro.sample("observer", dist.Categorical(logits=logits[s, a]), obs=t)
    elif observer_counts is not None:
        log_d = _masked_log(transition, support, 0.0)
        with states, actions:
            numpyro.factor("observer", jnp.sum(jnp.asarray(observer_counts) * log_d, axis=-1))

    if num_mentors == 0:
        return
    mentors = numpyro.plate("mentors", num_mentors, dim=-3)
    # The rows each mentor's action can pick: [J, S, A', T] (the ⊥ row is the mentor's own).
    choices = jnp.broadcast_to(transition, (num_mentors,) + transition.shape)
    choice_support = jnp.broadcast_to(support, choices.shape)
    if none_prior is not None:
        none_prior = jnp.broadcast_to(jnp.asarray(none_prior), (num_states, num_slots))
        with mentors, states:
            transition_none = numpyro.sample("D_none", SparseDirichlet(none_prior[:, None, :]))
        choices = jnp.concatenate([choices, transition_none], axis=-2)
        none_support = jnp.broadcast_to(none_prior[:, None, :] > 0, transition_none.shape)
        choice_support = jnp.concatenate([choice_support, none_support], axis=-2)

    if mentor_transitions is not None:
        # [J, S, A']: Σ over mentor j's transitions from s of log D^{s,a}_t (-inf off support).
        log_choices = _masked_log(choices, choice_support, -jnp.inf)
        loglik = jnp.stack(
            [
                jax.ops.segment_sum(
                    log_choices[j, jnp.asarray(s), :, jnp.asarray(t)],
                    jnp.asarray(s),
                    num_segments=num_states,
                )
                for j, (s, t) in enumerate(mentor_transitions)
            ]
        )
    else:
        mentor_counts = jnp.asarray(mentor_counts)
        log_choices = _masked_log(choices, choice_support, 0.0)
        loglik = jnp.einsum("jst,jsat->jsa", mentor_counts, log_choices)
        impossible = jnp.any((mentor_counts[:, :, None, :] > 0) & ~choice_support, axis=-1)
        loglik = jnp.where(impossible, -jnp.inf, loglik)

    if action_prior is None:
        action_prior = jnp.full((num_choices,), 1.0 / num_choices, dtype=prior.dtype)
    action_prior = jnp.broadcast_to(action_prior, (num_mentors, num_states, num_choices))
    mentor_index = jnp.arange(num_mentors)[:, None, None]
    state_index = jnp.arange(num_states)[None, :, None]
    with mentors, states:
        mentor_action = numpyro.sample(
            "mentor_action",
            dist.Categorical(probs=action_prior[:, :, None, :]),
            infer={"enumerate": "parallel"},
        )
        numpyro.factor("mentor", loglik[mentor_index, state_index, mentor_action])


# ---------------------------------------------------------------------------------------------
# Input checks (at the public boundary, on concrete arrays; skipped under a JAX transformation)
# ---------------------------------------------------------------------------------------------


def _traced(*xs):
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(xs))


def _array(x, name, ndims):
    """`x` as a float64 numpy array with one of `ndims` dimensions, finite and nonnegative."""
    try:
        x = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: expected a numeric array") from e
    if x.ndim not in ndims:
        raise ValueError(f"{name}: expected {' or '.join(map(str, ndims))} axes, got {x.shape}")
    if not np.all(np.isfinite(x) & (x >= 0)):
        raise ValueError(f"{name}: expected finite, nonnegative entries")
    return x


def _check_problem(prior, observer_counts, mentor_counts, action_prior, none_prior):
    """Checks the model inputs as a `problem.CheckedProblem` (`[S, A, T]`, the mentor axis present);
    returns `prior`, `observer_counts`, `mentor_counts` and `none_prior` (`[S, T]`; a `[T]`
    one is broadcast) as numpy arrays (None stays None; `action_prior` is used as given)."""
    shape = np.shape(prior)
    if len(shape) != 3 or min(shape) == 0:
        raise ValueError(f"prior: expected shape [S, A, T] with nonzero sizes, got {shape}")
    num_states, _, num_slots = shape
    if none_prior is not None and np.shape(none_prior) == (num_slots,):
        none_prior = np.broadcast_to(none_prior, (num_states, num_slots))
    problem = CheckedProblem.from_arrays(
        prior,
        np.zeros(shape) if observer_counts is None else observer_counts,
        np.zeros((1, num_states, num_slots)) if mentor_counts is None else mentor_counts,
        none_prior=none_prior,
        action_prior=action_prior,
        mentor_axis=True,
        complete_action_prior=True,  # some candidate with positive prior covers the mentor
    )
    problem.check()
    given = (prior, observer_counts, mentor_counts, none_prior)
    return tuple(
        None if x is None else np.asarray(y) for x, y in zip(given, problem[:4], strict=True)
    )


def _check_indices(x, name, size):
    x = np.asarray(x)
    if x.ndim != 1 or not (np.issubdtype(x.dtype, np.integer) or x.size == 0):
        raise ValueError(f"{name}: expected 1-d integer arrays, got {x.dtype} {x.shape}")
    if np.any((x < 0) | (x >= size)):
        raise ValueError(f"{name}: entries outside 0..{size - 1}")
    return x.astype(np.int32)


def _check_transitions(observer_transitions, mentor_transitions, shape):
    """Checks the sequences; returns them as int32 arrays and their counts (float64)."""
    num_states, num_actions, num_slots = shape
    observer_counts = mentor_counts = None
    if observer_transitions is not None:
        if len(observer_transitions) != 3:
            raise ValueError("observer_transitions: expected a triple (s, a, t) of arrays")
        s, a, t = (
            _check_indices(x, "observer_transitions", n)
            for x, n in zip(observer_transitions, shape, strict=True)
        )
        if not s.shape == a.shape == t.shape:
            raise ValueError("observer_transitions: expected arrays of equal lengths")
        observer_transitions = (s, a, t)
        observer_counts = np.zeros(shape)
        np.add.at(observer_counts, (s, a, t), 1.0)
    if mentor_transitions is not None:
        checked = []
        mentor_counts = np.zeros((len(mentor_transitions), num_states, num_slots))
        for j, pair in enumerate(mentor_transitions):
            if len(pair) != 2:
                raise ValueError("mentor_transitions: expected one (s, t) pair per mentor")
            s = _check_indices(pair[0], "mentor_transitions", num_states)
            t = _check_indices(pair[1], "mentor_transitions", num_slots)
            if s.shape != t.shape:
                raise ValueError("mentor_transitions: expected arrays of equal lengths")
            np.add.at(mentor_counts[j], (s, t), 1.0)
            checked.append((s, t))
        mentor_transitions = checked
    return observer_transitions, mentor_transitions, observer_counts, mentor_counts


def _check_rows(x, name, prior):
    """Checks transition rows `x` (the shape of `prior`) on the support of `prior`."""
    x = _array(x, name, (np.ndim(prior),))
    if x.shape != np.shape(prior):
        raise ValueError(f"{name}: expected shape {np.shape(prior)}, got {x.shape}")
    if np.any(x[np.asarray(prior) == 0] != 0) or not np.allclose(x.sum(-1), 1.0, atol=1e-5):
        raise ValueError(f"{name}: expected distributions over the prior's supported slots")
    return x


# ---------------------------------------------------------------------------------------------
# The enumerated log density
# ---------------------------------------------------------------------------------------------


def log_density_enumerated(
    D,
    prior,
    observer_counts=None,
    mentor_counts=None,
    *,
    D_none=None,
    action_prior=None,
    none_prior=None,
    observer_transitions=None,
    mentor_transitions=None,
):
    """`log p(D, D_⊥, H)` with `π_m` summed out by NumPyro's enumeration (docs/model.md §1.2-1.4).

    `log p = Σ_{s,a} log Dir(D^{s,a}; n^{s,a}) + Σ c_o log D
           + Σ_{j,s} log Σ_a P(a) Π_t (D^{s,a}_t)^{c_m^{j,s,t}}` (+ `Σ log Dir(D_⊥; n_⊥)`),
    Dirichlets over the supported slots. Jittable (checks are skipped under a transformation).

    Args:
      D: `[S, A, T]` transition rows on the prior's support.
      prior, observer_counts, mentor_counts, action_prior, none_prior: as in `imitation_model`.
      observer_transitions, mentor_transitions: as in `imitation_model` (counts or
        transitions for each agent).
      D_none: `[J, S, T]` the mentors' `⊥` rows; needed exactly when `none_prior` is given.

    Returns:
      Scalar log density.
    """
    if observer_counts is not None and observer_transitions is not None:
        raise ValueError("observer_counts: give observer_counts or observer_transitions")
    if mentor_counts is not None and mentor_transitions is not None:
        raise ValueError("mentor_counts: give mentor_counts or mentor_transitions")
    if (D_none is None) != (none_prior is None):
        raise ValueError("D_none: expected D_none exactly when none_prior is given")
    arrays = (D, D_none, prior, observer_counts, mentor_counts, action_prior, none_prior)
    if not _traced(*arrays):
        prior = _array(prior, "prior", (3,))
        observer_transitions, mentor_transitions, seq_observer, seq_mentor = _check_transitions(
            observer_transitions, mentor_transitions, prior.shape
        )
        prior, _, _, none_prior = _check_problem(
            prior,
            seq_observer if observer_counts is None else observer_counts,
            seq_mentor if mentor_counts is None else mentor_counts,
            action_prior,
            none_prior,
        )
        D = _check_rows(D, "D", prior)
        if D_none is not None:
            num_mentors = len(seq_mentor if mentor_counts is None else mentor_counts)
            D_none = _check_rows(
                D_none, "D_none", np.broadcast_to(none_prior, (num_mentors,) + none_prior.shape)
            )
    dtype = jnp.result_type(float)

    def as_jnp(x):
        return None if x is None else jnp.asarray(x, dtype)

    params = {"D": as_jnp(D)}
    if D_none is not None:
        params["D_none"] = as_jnp(D_none)[:, :, None, :]
    kwargs = dict(
        prior=as_jnp(prior),
        observer_counts=as_jnp(observer_counts),
        mentor_counts=as_jnp(mentor_counts),
        action_prior=as_jnp(action_prior),
        none_prior=as_jnp(none_prior),
        observer_transitions=observer_transitions,
        mentor_transitions=mentor_transitions,
    )
    model = enum(config_enumerate(imitation_model), first_available_dim=FIRST_ENUM_DIM)
    log_joint, _ = enum_log_density(model, (), kwargs, params)
    return log_joint


# ---------------------------------------------------------------------------------------------
# NUTS
# ---------------------------------------------------------------------------------------------


class Diagnostics(NamedTuple):
    """Convergence of the NUTS draws of `D` (and `D_⊥`) over their non-constant entries."""

    max_rhat: float  # largest rank-normalised split R-hat (one chain: of its two halves)
    min_ess_bulk: float  # smallest bulk effective sample size
    num_divergences: int  # divergent transitions after warm-up, all chains


class NutsResult(NamedTuple):
    """NUTS draws of the joint posterior, chain-major: `[chains, draws, ...]`.

    Fields:
      D: `[C, N, S', A, T]` transition rows at the states run.
      D_none: `[C, N, J, S', T]` the mentors' `⊥` rows, or None without `⊥`.
      mentor_action: int `[C, N, J, S']` from `infer_discrete` (value `A` is `⊥`).
      states: int `[S']` the state indices run (`S' = S` unless `states=` was given).
      idata: ArviZ `DataTree`: posterior (`D`, `D_none`, `mentor_action`; dims chain, draw,
        mentor, state, action, slot) and sample_stats (`diverging`).
      diagnostics: `Diagnostics`.
    """

    D: np.ndarray
    D_none: np.ndarray | None
    mentor_action: np.ndarray
    states: np.ndarray
    idata: object
    diagnostics: Diagnostics


def run_nuts(
    key,
    prior,
    observer_counts,
    mentor_counts,
    *,
    action_prior=None,
    none_prior=None,
    states=None,
    num_warmup=500,
    num_samples=500,
    num_chains=2,
    chain_method="vectorized",
    target_accept_prob=0.8,
    max_tree_depth=10,
    progress_bar=False,
) -> NutsResult:
    """NUTS on `D` with `π_m` enumerated, then `π_m` per draw by `infer_discrete` (§1.5).

    Args:
      key: PRNG key.
      prior: `[S, A, T]`; observer_counts: `[S, A, T]`; mentor_counts: `[J, S, T]`.
      action_prior, none_prior: as in `imitation_model`.
      states: optional int `[S']` subset of states to run. The posterior factorises over
        states, so this is the exact posterior at those states (use it on big histories).
      num_warmup, num_samples, num_chains, chain_method: passed to `numpyro.infer.MCMC`.
      target_accept_prob, max_tree_depth: passed to `NUTS`.
      progress_bar: passed to `numpyro.infer.MCMC`.

    Returns:
      `NutsResult`.
    """
    if observer_counts is None or mentor_counts is None:
        raise ValueError("observer_counts: observer_counts and mentor_counts are required")
    prior, observer_counts, mentor_counts, none_prior = _check_problem(
        prior, observer_counts, mentor_counts, action_prior, none_prior
    )
    for name, value in [
        ("num_warmup", num_warmup),
        ("num_samples", num_samples),
        ("num_chains", num_chains),
    ]:
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
    num_states, num_actions, _ = prior.shape
    if states is None:
        states = np.arange(num_states)
    else:
        states = _check_indices(states, "states", num_states)
        if states.size == 0 or np.unique(states).size != states.size:
            raise ValueError("states: expected a nonempty array of distinct states")
    num_mentors = mentor_counts.shape[0]
    num_choices = num_actions + (none_prior is not None)
    if action_prior is not None:
        shape = (num_mentors, num_states, num_choices)
        action_prior = np.broadcast_to(action_prior, shape)[:, states]

    dtype = jnp.result_type(float)
    kwargs = dict(
        prior=jnp.asarray(prior[states], dtype),
        observer_counts=jnp.asarray(observer_counts[states], dtype),
        mentor_counts=jnp.asarray(mentor_counts[:, states], dtype),
        action_prior=None if action_prior is None else jnp.asarray(action_prior, dtype),
        none_prior=None if none_prior is None else jnp.asarray(none_prior[states], dtype),
    )
    key_mcmc, key_discrete = jax.random.split(key)
    kernel = NUTS(
        imitation_model, target_accept_prob=target_accept_prob, max_tree_depth=max_tree_depth
    )
    mcmc = MCMC(
        kernel,
        num_warmup=num_warmup,
        num_samples=num_samples,
        num_chains=num_chains,
        chain_method=chain_method,
        progress_bar=progress_bar,
    )
    mcmc.run(key_mcmc, **kwargs)
    samples = mcmc.get_samples(group_by_chain=True)
    chains = (num_chains, num_samples)
    draws = {k: v.reshape((-1,) + v.shape[2:]) for k, v in samples.items()}
    mentor_action = np.asarray(_infer_mentor_actions(key_discrete, draws, kwargs))

    D = np.asarray(samples["D"])  # [C, N, S', A, T]
    D_none = None
    if none_prior is not None:
        D_none = np.zeros(chains + (num_mentors, len(states), prior.shape[-1]), D.dtype)
        if num_mentors:
            D_none = np.asarray(samples["D_none"])[..., 0, :]  # [C, N, J, S', T]
    mentor_action = mentor_action.reshape(chains + (num_mentors, len(states)))
    diverging = np.asarray(mcmc.get_extra_fields()["diverging"]).reshape(chains)
    idata = _to_datatree(D, D_none, mentor_action, diverging, states)
    diagnostics = _diagnostics(D, D_none, prior[states], kwargs["none_prior"], diverging)
    return NutsResult(D, D_none, mentor_action, states, idata, diagnostics)


def _infer_mentor_actions(key, draws, kwargs):
    """One `infer_discrete` draw (temperature 1) of `mentor_action` per draw: `[draws, J, S]`."""
    num_mentors = kwargs["mentor_counts"].shape[0]
    num_states = kwargs["prior"].shape[0]
    num_draws = draws["D"].shape[0]
    if num_mentors == 0:
        return np.zeros((num_draws, 0, num_states), np.int32)

    def one(key, params):
        model = infer_discrete(
            config_enumerate(numpyro.handlers.condition(imitation_model, data=params)),
            first_available_dim=FIRST_ENUM_DIM,
            temperature=1,
            rng_key=key,
        )
        trace = numpyro.handlers.trace(model).get_trace(**kwargs)
        # [J, S, 1], with size-1 plate dims dropped (J = 1 or S = 1): reshape, not index.
        return jnp.reshape(trace["mentor_action"]["value"], (num_mentors, num_states))

    keys = jax.random.split(key, num_draws)
    return jax.jit(jax.vmap(one))(keys, draws)


def _to_datatree(D, D_none, mentor_action, diverging, states):
    """ArviZ DataTree of the draws (`[chain, draw, ...]` arrays)."""
    posterior = {"D": D, "mentor_action": mentor_action}
    dims = {"D": ["state", "action", "slot"], "mentor_action": ["mentor", "state"]}
    if D_none is not None:
        posterior["D_none"] = D_none
        dims["D_none"] = ["mentor", "state", "slot"]
    return az.from_dict(
        {"posterior": posterior, "sample_stats": {"diverging": diverging}},
        coords={"state": np.asarray(states)},
        dims=dims,
    )


def _diagnostics(D, D_none, prior, none_prior, diverging) -> Diagnostics:
    """Max R-hat and min bulk ESS over the entries of `D` (and `D_⊥`) that are not constant."""

    def varying(support):
        return support & (support.sum(-1, keepdims=True) > 1)

    columns = [D[:, :, varying(np.asarray(prior) > 0)]]  # [C, N, K]
    if D_none is not None:
        mask = np.broadcast_to(varying(np.asarray(none_prior) > 0), D_none.shape[2:])
        columns.append(D_none[:, :, mask])
    values = np.concatenate(columns, axis=-1)
    if values.shape[-1] == 0:
        return Diagnostics(float("nan"), float("nan"), int(np.sum(diverging)))
    if values.shape[0] == 1:  # one chain: R-hat of its two halves
        half = values.shape[1] // 2
        values = values[:, : 2 * half].reshape(2, half, -1)
    rhat = np.asarray(az.rhat(values))
    ess = np.asarray(az.ess(values, method="bulk"))
    return Diagnostics(float(np.max(rhat)), float(np.min(ess)), int(np.sum(diverging)))
