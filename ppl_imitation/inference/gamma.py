"""Exact Gamma and Dirichlet draws in log space: the project's one Gamma sampler, behind
every Dirichlet draw (`posterior.sample_dynamics`, the Eq. 5 estimator of `likelihood`,
`sparse_dirichlet.SparseDirichlet.sample`).

In log space, so that tiny concentrations do not underflow; `posterior.sample_log_dirichlet`
is `sample_log_dirichlet`, kept there as its public API.
"""

import jax
import jax.numpy as jnp
from jax.scipy.special import ndtri


def sample_log_dirichlet(key, concentration):
    """`log θ` for `θ ~ Dir(concentration)` along the last axis; `-inf` where it is 0.

    The Dirichlet sampler of `log_gamma` below; also
    `sparse_dirichlet.SparseDirichlet.sample`'s. `concentration [..., T]` gives `[..., T]`.
    """
    support = concentration > 0
    log_g = log_gamma(key, jnp.where(support, concentration, 1))
    return jax.nn.log_softmax(jnp.where(support, log_g, -jnp.inf), -1)


def log_gamma(key, alpha):
    """`log G`, `G ~ Gamma(alpha, 1)` elementwise (exact; Marsaglia & Tsang 2000).

    Vectorised rejection: a first round proposes for every element; each later round
    proposes for (at most `n // 16 + 64` of) the elements not yet accepted, gathered into a
    small buffer, until all are accepted. Acceptance is at least 0.95 per proposal, so the
    later rounds cost a few percent of the first; about 5x faster on CPU than
    `jax.random.loggamma` (a rejection loop per element, with a key split per element) for
    10^4 to 10^6 draws. `alpha < 1` is boosted: `log G(alpha) = log G(alpha + 1) +
    log(U) / alpha`. The acceptance test is written in `log v = 3 log1p(c x)`, which the
    log-space draw needs. Round `i` draws its uniforms with `fold_in(key, i)`.
    """
    shape, alpha = alpha.shape, alpha.reshape(-1)  # flat draws compile several times faster
    num = alpha.shape[0]
    boost = alpha < 1
    d = jnp.where(boost, alpha + 1, alpha) - 1 / 3
    c = jax.lax.rsqrt(9 * d)

    def propose(i, alpha, boost, d, c):
        # Two uniforms: the normal proposal's and the acceptance's. The boost's uniform is
        # the accepted one rescaled: given `x`, `u` is accepted when `log u < bound(x) <= 0`,
        # and then `log u - bound(x)` is the log of a uniform independent of `x`.
        u = jax.random.uniform(jax.random.fold_in(key, i), (2,) + alpha.shape, alpha.dtype)
        x = ndtri(u[0])
        valid = c * x > -1
        log_v = 3 * jnp.log1p(jnp.where(valid, c * x, 0))
        bound = 0.5 * x * x + d * (log_v - jnp.expm1(log_v))
        log_u = jnp.log1p(-u[1])  # 1 - u[1] is uniform on (0, 1]: never log 0
        accept = valid & (log_u < bound)
        log_boost = jnp.where(boost, (log_u - bound) / alpha, 0)
        return accept, jnp.log(d) + log_v + log_boost

    done, log_g = propose(0, alpha, boost, d, c)
    capacity = min(num, num // 16 + 64)

    def retry(state):
        # The elements not yet accepted (at most `capacity` of them; `num`: no element),
        # gathered once, then proposed for in rounds on that small buffer alone.
        i, done, log_g = state
        index = jnp.nonzero(~done, size=capacity, fill_value=num)[0]
        params = tuple(x.at[index].get(mode="fill", fill_value=1) for x in (alpha, boost, d, c))

        def round_(sub):
            i, sub_done, sub_log_g = sub
            accept, proposal = propose(i, *params)
            take = accept & ~sub_done
            return i + 1, sub_done | accept, jnp.where(take, proposal, sub_log_g)

        sub = (i, index == num, jnp.zeros(capacity, alpha.dtype))
        i, sub_done, sub_log_g = jax.lax.while_loop(lambda sub: ~jnp.all(sub[1]), round_, sub)
        done = done.at[index].set(sub_done, mode="drop")
        return i, done, log_g.at[index].set(sub_log_g, mode="drop")

    _, _, log_g = jax.lax.while_loop(lambda state: ~jnp.all(state[1]), retry, (1, done, log_g))
    return log_g.reshape(shape)
