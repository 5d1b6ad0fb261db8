"""The sparse Dirichlet distribution of the NumPyro model: a Dirichlet over the supported
slots of each row (exact zeros elsewhere), its support constraint and the stick-breaking
bijection NUTS runs on (docs/model.md §1.5).

Rows in one batch have different numbers of supported slots `k`; the unconstrained space keeps
the fixed `T - 1` coordinates per row: the first `k - 1` are the usual stick-breaking
coordinates of the supported slots (under which a Dirichlet is a product of independent
logit-Betas, the geometry NUTS likes best), the other `T - k` are auxiliary standard normals
that do not move the value. The unconstrained density is proper and its push-forward is the
exact sparse Dirichlet.
"""

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
from jax.scipy.special import gammaln
from numpyro.distributions import constraints
from numpyro.distributions.transforms import Transform, biject_to

from ppl_imitation.inference.gamma import sample_log_dirichlet

__all__ = ["SparseDirichlet", "SparseSimplex", "SparseStickBreakingTransform"]


class SparseSimplex(constraints.Constraint):
    """The probability simplex of the slots where `support_mask` is True (zeros elsewhere)."""

    event_dim = 1

    def __init__(self, support_mask):
        self.support_mask = support_mask

    def __call__(self, x):
        xp = jnp if isinstance(x, jax.Array) else np
        tol = 1e-6 if xp.asarray(x).dtype == xp.float32 else 1e-12
        on_simplex = xp.all(x >= 0, axis=-1) & (xp.abs(xp.sum(x, axis=-1) - 1) < tol)
        return on_simplex & xp.all(xp.where(self.support_mask, True, x == 0), axis=-1)

    def feasible_like(self, prototype):
        mask = jnp.asarray(self.support_mask, jnp.result_type(prototype))
        return jnp.broadcast_to(mask / mask.sum(-1, keepdims=True), jnp.shape(prototype))

    def tree_flatten(self):
        return (self.support_mask,), (("support_mask",), {})


class SparseStickBreakingTransform(Transform):
    """Stick-breaking from `R^{T-1}` onto the simplex of the supported slots of each row.

    For a row with `k` supported slots, coordinates `0..k-2` are `StickBreakingTransform`'s
    coordinates on the `k` supported slots (in slot order); coordinates `k-1..T-2` are
    auxiliary: they leave the value unchanged and `log_abs_det_jacobian` gives them a standard
    normal log density, so the unconstrained density stays proper. With full support it is
    `StickBreakingTransform` exactly.

    Args:
      support_mask: bool `[..., T]`, at least one True per row.
    """

    domain = constraints.real_vector

    def __init__(self, support_mask):
        self.support_mask = support_mask

    @property
    def codomain(self):
        return SparseSimplex(self.support_mask)

    def _layout(self, batch_shape):
        mask_shape = jnp.shape(self.support_mask)
        batch_shape = jnp.broadcast_shapes(batch_shape, mask_shape[:-1])
        mask = jnp.broadcast_to(self.support_mask, batch_shape + mask_shape[-1:])
        order = jnp.argsort(~mask, axis=-1, stable=True)  # supported slots first
        size = jnp.sum(mask, axis=-1, keepdims=True)
        return order, size

    def _sticks(self, x):
        """Per coordinate: active flag, log z_i, log(1 - z_i), log of the stick left before i."""
        order, size = self._layout(jnp.shape(x)[:-1])
        i = jnp.arange(x.shape[-1])
        active = i < size - 1
        offset = jnp.log(jnp.where(active, size - 1 - i, 1).astype(x.dtype))
        shifted = x - offset
        log_z = jnp.where(active, jax.nn.log_sigmoid(shifted), 0.0)
        log_1mz = jnp.where(active, jax.nn.log_sigmoid(-shifted), 0.0)
        log_left = jnp.cumsum(log_1mz, axis=-1) - log_1mz
        return order, size, active, log_z, log_1mz, log_left

    def __call__(self, x):
        order, size, _, log_z, log_1mz, log_left = self._sticks(x)
        # slot i < k-1 gets z_i times the stick left; slot k-1 gets all that is left.
        log_z_full = jnp.concatenate([log_z, jnp.zeros_like(log_z[..., :1])], axis=-1)
        log_left_full = jnp.concatenate([log_left, log_left[..., -1:] + log_1mz[..., -1:]], axis=-1)
        j = jnp.arange(x.shape[-1] + 1)
        y_sorted = jnp.where(j < size, jnp.exp(log_z_full + log_left_full), 0.0)
        inverse_order = jnp.argsort(order, axis=-1)
        return jnp.take_along_axis(y_sorted, inverse_order, axis=-1)

    def _inverse(self, y):
        order, size = self._layout(jnp.shape(y)[:-1])
        y_sorted = jnp.take_along_axis(y, order, axis=-1)[..., :-1]
        i = jnp.arange(y_sorted.shape[-1])
        active = i < size - 1
        tiny = jnp.finfo(jnp.result_type(y)).tiny
        left_after = jnp.clip(1 - jnp.cumsum(y_sorted, axis=-1), tiny)
        offset = jnp.log(jnp.where(active, size - 1 - i, 1).astype(jnp.result_type(y)))
        x = jnp.log(jnp.where(active, y_sorted, 1.0) / jnp.where(active, left_after, 1.0))
        return jnp.where(active, x + offset, 0.0)

    def log_abs_det_jacobian(self, x, y, intermediates=None):
        _, _, active, log_z, log_1mz, log_left = self._sticks(x)
        stick = log_z + log_left + log_1mz
        auxiliary = -0.5 * x**2 - 0.5 * jnp.log(2 * jnp.pi)
        return jnp.sum(jnp.where(active, stick, auxiliary), axis=-1)

    def forward_shape(self, shape):
        return shape[:-1] + (shape[-1] + 1,)

    def inverse_shape(self, shape):
        return shape[:-1] + (shape[-1] - 1,)

    def tree_flatten(self):
        return (self.support_mask,), (("support_mask",), {})


@biject_to.register(SparseSimplex)
def _transform_to_sparse_simplex(constraint):
    return SparseStickBreakingTransform(constraint.support_mask)


class SparseDirichlet(dist.Distribution):
    """Dirichlet over the supported slots (`concentration > 0`), exact zeros elsewhere.

    The density is that of `Dir(concentration[supported])` on the supported slots; a row with
    one supported slot is a point mass (log density 0).

    Args:
      concentration: `[..., T]`, nonnegative, at least one positive entry per row.
    """

    arg_constraints = {"concentration": constraints.independent(constraints.nonnegative, 1)}
    pytree_data_fields = ("concentration",)

    def __init__(self, concentration, *, validate_args=None):
        if jnp.ndim(concentration) < 1:
            raise ValueError("`concentration` must be at least one-dimensional")
        self.concentration = jnp.asarray(concentration)
        shape = jnp.shape(concentration)
        super().__init__(
            batch_shape=shape[:-1], event_shape=shape[-1:], validate_args=validate_args
        )

    @constraints.dependent_property(is_discrete=False, event_dim=1)
    def support(self):
        return SparseSimplex(self.concentration > 0)

    def sample(self, key, sample_shape=()):
        # The project's one Gamma sampler (`gamma.sample_log_dirichlet`). No published
        # random stream comes from here: NUTS starts from `init_to_uniform` in the
        # unconstrained space and `infer_discrete` conditions on the draws of `D`.
        mask = self.concentration > 0
        shape = sample_shape + self.batch_shape + self.event_shape
        concentration = jnp.broadcast_to(self.concentration, shape)
        value = jnp.exp(sample_log_dirichlet(key, concentration))
        # As numpyro's Dirichlet: no exact zeros on the support (finite log density).
        return jnp.where(mask, jnp.maximum(value, jnp.finfo(value.dtype).tiny), 0.0)

    def log_prob(self, value):
        mask = self.concentration > 0
        alpha = jnp.where(mask, self.concentration, 1.0)
        log_value = jnp.log(jnp.where(mask, value, 1.0))
        log_norm = jnp.sum(jnp.where(mask, gammaln(alpha), 0.0), axis=-1) - gammaln(
            jnp.sum(self.concentration, axis=-1)
        )
        return jnp.sum(jnp.where(mask, (alpha - 1) * log_value, 0.0), axis=-1) - log_norm

    @property
    def mean(self):
        return self.concentration / jnp.sum(self.concentration, axis=-1, keepdims=True)

    @property
    def variance(self):
        total = jnp.sum(self.concentration, axis=-1, keepdims=True)
        mean = self.concentration / total
        return mean * (1 - mean) / (total + 1)
