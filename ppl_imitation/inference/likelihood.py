"""The mentor's likelihood `L(a)` of Eq. 4 (docs/model.md §1.2): the probability of the
mentor's counts `c_m` at a state if it took action `a`, under the observer-only posterior
`Dir(alpha_a)`; exactly (the Dirichlet-multinomial) or by the paper's Eq. 5 estimator.

`posterior` weighs the candidates with these; `posterior.log_beta` and
`posterior.log_marginal_likelihood` are these functions, kept there as its public API.
Inputs are not checked (the public functions of `posterior` check them).
"""

import jax
import jax.numpy as jnp
from jax.scipy.special import betaln, gammaln, logsumexp

from ppl_imitation.inference.gamma import log_gamma, sample_log_dirichlet


def log_beta(x, support):
    """Log multivariate Beta function over the supported slots.

    Args:
      x: `[..., T]`, positive on `support`.
      support: `[..., T]` bool.

    Returns:
      `[...]`: `Σ_t lgamma(x_t) - lgamma(Σ_t x_t)` over the slots in `support`.
    """
    x = jnp.where(support, x, 1)
    log_gammas = jnp.sum(jnp.where(support, gammaln(x), 0), -1)
    return log_gammas - gammaln(jnp.sum(jnp.where(support, x, 0), -1))


def log_marginal_likelihood(alpha, counts):
    """Log probability of an ordered sequence with these counts under `Dir(alpha)`.

    `log L = log B(alpha + counts) - log B(alpha)` over the slots where `alpha > 0` (Eq. 4);
    `-inf` when `counts` fall on an unsupported slot. Inputs are not checked.

    Args:
      alpha: `[..., T]` Dirichlet parameters, 0 on unsupported slots.
      counts: `[..., T]` (broadcast against `alpha`).

    Returns:
      `[...]` log-likelihoods.
    """
    support = alpha > 0
    impossible = jnp.any((counts > 0) & ~support, -1)
    log_l = log_beta(alpha + counts, support) - log_beta(alpha, support)
    return jnp.where(impossible, -jnp.inf, log_l)


def _log_multiset_coefficient(a, n):
    """`log Γ(a + n) / (Γ(a) n!)`, accurate for large `n` or `a`."""
    return -betaln(a, n + 1) - jnp.log(a + n)


def log_dirichlet_multinomial(alpha, counts):
    """Dirichlet-multinomial log pmf of `counts` (exactly 0 for zero counts).

    Equals `log_marginal_likelihood` plus the log multinomial coefficient of `counts`.
    `alpha [..., T]` (0 = unsupported), `counts [..., T]` broadcast; returns `[...]`.
    """
    support, hit = alpha > 0, counts > 0
    alpha, counts = jnp.broadcast_arrays(jnp.where(support, alpha, 0), jnp.where(hit, counts, 0))
    # The slots and the row total in one call: Σ_t log ((α_t, c_t)) - log ((Σα, Σc)).
    a = jnp.concatenate([alpha, jnp.sum(alpha, -1, keepdims=True)], -1)
    n = jnp.concatenate([counts, jnp.sum(counts, -1, keepdims=True)], -1)
    terms = jnp.where(n > 0, _log_multiset_coefficient(jnp.where(a > 0, a, 1), n), 0)
    log_pmf = jnp.sum(terms[..., :-1], -1) - terms[..., -1]
    return jnp.where(jnp.any(hit & ~support, -1), -jnp.inf, log_pmf)


def log_multinomial(counts):
    """Log multinomial coefficient `log N! / Π_t c_t!`, `[..., T] -> [...]`."""
    return gammaln(jnp.sum(counts, -1) + 1) - jnp.sum(gammaln(counts + 1), -1)


# Rows wider than this draw Eq. 5's θ only at the slots the mentor reached, this many slots
# at a time, plus one Gamma for the rest of the row (`log_likelihood_sampled`).
EQ5_CHUNK = 16


def log_likelihood_sampled(key, alpha, mentor_counts, num_samples):
    """Eq. 5 in log space: `log (1/K) Σ_k Π_t θ_kt^{c_t}`, `θ_k ~ Dir(alpha)`.

    `alpha [..., A', T]`, `mentor_counts [..., T]`; returns `[..., A']`.

    Only the slots `H` the mentor reached (`c_t > 0`) enter the product, and by the
    Dirichlet's aggregation property `(θ_H, 1 - Σ_H θ_t) ~ Dir(alpha_H, Σ_{t ∉ H} alpha_t)`.
    So with independent `G_t ~ Gamma(alpha_t)`, `t ∈ H`, and `G_rest ~ Gamma(Σ_{t ∉ H}
    alpha_t)`, `Σ_t c_t log θ_t = Σ_H c_t log G_t - N log(Σ_H G_t + G_rest)`, `N = Σ_t
    c_t`: the same estimator, drawn with `|H| + 1` Gammas per sample and candidate instead
    of `T`. Rows of at most `EQ5_CHUNK` slots draw every slot; wider rows go through
    `H` in chunks of `EQ5_CHUNK` slots (chunk `i` with `fold_in(key, i)`), as many
    chunks as the largest `|H|` of the batch needs.
    """
    num_slots = alpha.shape[-1]
    if num_slots <= EQ5_CHUNK:
        shape = (num_samples,) + alpha.shape
        log_theta = sample_log_dirichlet(key, jnp.broadcast_to(alpha, shape))
        c = mentor_counts[..., None, :]  # [..., 1, T]
        log_terms = jnp.sum(jnp.where(c > 0, c * log_theta, 0), -1)  # [K, ..., A']
        return logsumexp(log_terms, 0) - jnp.log(num_samples)
    hit = mentor_counts > 0
    num_hits = jnp.sum(hit, -1)  # [...]
    # The reached slots first, padded to whole chunks.
    num_chunks = -(-num_slots // EQ5_CHUNK)
    order = jnp.argsort(~hit, -1, stable=True)
    order = jnp.pad(order, [(0, 0)] * (order.ndim - 1) + [(0, num_chunks * EQ5_CHUNK - num_slots)])
    out_shape = (num_samples,) + alpha.shape[:-1]  # [K, ..., A']
    key_chunks, key_rest = jax.random.split(key)

    def chunk(state):
        i, weighted, log_total, impossible = state
        position = i * EQ5_CHUNK + jnp.arange(EQ5_CHUNK)
        slot = jnp.take_along_axis(
            order, jnp.broadcast_to(position, order.shape[:-1] + (EQ5_CHUNK,)), -1
        )
        in_h = position < num_hits[..., None]  # [..., m]
        a = jnp.take_along_axis(
            alpha, jnp.broadcast_to(slot[..., None, :], alpha.shape[:-1] + (EQ5_CHUNK,)), -1
        )
        counts = jnp.where(in_h, jnp.take_along_axis(mentor_counts, slot, -1), 0)[..., None, :]
        drawn = in_h[..., None, :] & (a > 0)  # [..., A', m]
        shape = (num_samples,) + a.shape
        log_g = log_gamma(
            jax.random.fold_in(key_chunks, i), jnp.broadcast_to(jnp.where(drawn, a, 1), shape)
        )
        weighted += jnp.sum(jnp.where(drawn, counts * log_g, 0), -1)
        log_total = jnp.logaddexp(log_total, logsumexp(jnp.where(drawn, log_g, -jnp.inf), -1))
        impossible |= jnp.any(in_h[..., None, :] & (a <= 0), -1)
        return i + 1, weighted, log_total, impossible

    init = (
        jnp.int32(0),
        jnp.zeros(out_shape, alpha.dtype),
        jnp.full(out_shape, -jnp.inf, alpha.dtype),
        jnp.zeros(alpha.shape[:-1], bool),
    )
    last = jnp.max(num_hits, initial=0)
    _, weighted, log_total, impossible = jax.lax.while_loop(
        lambda state: state[0] * EQ5_CHUNK < last, chunk, init
    )
    alpha_rest = jnp.sum(jnp.where(hit[..., None, :], 0, alpha), -1)  # [..., A']
    log_rest = log_gamma(
        key_rest, jnp.broadcast_to(jnp.where(alpha_rest > 0, alpha_rest, 1), out_shape)
    )
    log_total = jnp.logaddexp(log_total, jnp.where(alpha_rest > 0, log_rest, -jnp.inf))
    log_terms = weighted - jnp.sum(mentor_counts, -1)[..., None] * log_total
    log_l = logsumexp(log_terms, 0) - jnp.log(num_samples)
    return jnp.where(impossible, -jnp.inf, log_l)
