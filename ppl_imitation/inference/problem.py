"""One posterior problem, checked in one place: the prior, the observer's and the mentors'
counts (the mentor axis always present), and the optional ⊥ and action priors.

`CheckedProblem.from_arrays` takes every public argument form (`mentor_counts [..., T]` for one
mentor or `[J, ..., T]`), checks shapes always and values when no argument is a tracer
(`ValueError` naming the argument), and is what `posterior`, `model`, `testing` and
`validation_metrics` build on. `value_conditions` is the one list of value conditions: NumPy
for the eager checks, `jax.numpy` for `posterior.checked` (under `checkify`).

Shapes: batch axes `...` (states `[S]`), `A` actions, `T` successor slots, `J` mentors, `A'`
candidates for a mentor's action (`A`, or `A + 1` with ⊥ last).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["SUM_TOL", "CheckedProblem", "value_conditions"]

SUM_TOL = 1e-5  # allowed |Σ p - 1| for weights and action priors


class CheckedProblem(NamedTuple):
    """A posterior problem (jnp arrays of one float dtype)."""

    prior: jax.Array  # [..., A, T] Dirichlet prior, 0 on unsupported slots
    observer_counts: jax.Array  # [..., A, T]
    mentor_counts: jax.Array  # [J, ..., T]
    none_prior: jax.Array | None  # [..., T] prior of ⊥; None: no ⊥ candidate
    action_prior: jax.Array | None  # [J, ..., A'] P(π_m^j(s) = a); None: not given
    mentor_axis: bool = True  # the caller's mentor_counts had the mentor axis

    @property
    def alpha(self):
        """`[..., A, T]`: the observer-only posterior `prior + observer_counts`."""
        return self.prior + self.observer_counts

    @property
    def num_mentors(self):
        return self.mentor_counts.shape[0]

    @property
    def num_choices(self):
        return self.prior.shape[-2] + (self.none_prior is not None)

    def arguments(self):
        """`(prior, observer_counts, mentor_counts)` as the posterior functions take them:
        `mentor_counts [..., T]` for one mentor, `[J, ..., T]` for several."""
        mentor_counts = self.mentor_counts[0] if self.num_mentors == 1 else self.mentor_counts
        return self.prior, self.observer_counts, mentor_counts

    @classmethod
    def from_arrays(
        cls,
        prior,
        observer_counts,
        mentor_counts,
        *,
        none_prior=None,
        action_prior=None,
        mentor_axis=None,
        complete_action_prior=False,
    ):
        """The checked `CheckedProblem` of the public arguments (shapes here, values by `check`).

        Args:
          prior, observer_counts: `[..., A, T]`.
          mentor_counts: `[J, ..., T]`, or `[..., T]` (one mentor) when `mentor_axis`
            is False; `mentor_axis=None` infers it from the rank.
          none_prior: `[..., T]`, or None.
          action_prior: broadcast to `[J, ..., A']` (`[..., A']` without a mentor axis);
            completed with the uniform prior when `complete_action_prior`.
        """
        arrays = {
            "prior": prior,
            "observer_counts": observer_counts,
            "mentor_counts": mentor_counts,
            "none_prior": none_prior,
        }
        arrays = {name: jnp.asarray(x) for name, x in arrays.items() if x is not None}
        dtype = jnp.result_type(float, *arrays.values())
        arrays = {name: x.astype(dtype) for name, x in arrays.items()}
        prior, observer_counts, mentor_counts = (arrays[n] for n in list(arrays)[:3])
        none_prior = arrays.get("none_prior")

        if prior.ndim < 2:
            raise ValueError(f"prior: expected shape [..., A, T], got {prior.shape}")
        batch, (num_actions, num_slots) = prior.shape[:-2], prior.shape[-2:]
        if observer_counts.shape != prior.shape:
            raise ValueError(
                f"observer_counts: expected the shape of prior {prior.shape}, got "
                f"{observer_counts.shape}"
            )
        row = batch + (num_slots,)
        if mentor_axis is None:
            mentor_axis = mentor_counts.ndim == prior.ndim
        if mentor_axis and (mentor_counts.ndim != prior.ndim or mentor_counts.shape[1:] != row):
            expected = "[J, " + ", ".join(map(str, row)) + "]"
            raise ValueError(f"mentor_counts: expected shape {expected}, got {mentor_counts.shape}")
        if not mentor_axis and mentor_counts.shape != row:
            raise ValueError(f"mentor_counts: expected shape {row}, got {mentor_counts.shape}")
        mentor_counts = mentor_counts if mentor_axis else mentor_counts[None]
        num_mentors = mentor_counts.shape[0]
        if none_prior is not None and none_prior.shape != row:
            raise ValueError(f"none_prior: expected shape {row}, got {none_prior.shape}")
        num_choices = num_actions + (none_prior is not None)

        if complete_action_prior and action_prior is None:
            action_prior = jnp.full((num_choices,), 1 / num_choices, dtype)
        if action_prior is not None:
            action_prior = jnp.asarray(action_prior, dtype)
            expected = (num_mentors,) + batch + (num_choices,)
            try:
                if action_prior.shape[-1:] != (num_choices,):
                    raise ValueError
                action_prior = jnp.broadcast_to(action_prior, expected)
            except ValueError:
                raise ValueError(
                    f"action_prior: expected a shape that broadcasts to "
                    f"{expected[0 if mentor_axis else 1 :]}, got {action_prior.shape}"
                ) from None
        return cls(prior, observer_counts, mentor_counts, none_prior, action_prior, mentor_axis)

    def as_weights(self, weights):
        """`weights` in the problem's dtype, shape-checked: `[..., A', ..., A']` (`J`
        axes, `A' = A` or `A + 1`; `[...]` for no mentor)."""
        batch, num_actions = self.prior.shape[:-2], self.prior.shape[-2]
        weights = jnp.asarray(weights, self.prior.dtype)
        per_mentor = weights.shape[-1:] if weights.ndim > len(batch) else ()
        choices = ((num_actions,), (num_actions + 1,)) if self.num_mentors else ((),)
        if per_mentor not in choices or weights.shape != batch + per_mentor * self.num_mentors:
            if not self.num_mentors:
                raise ValueError(
                    f"weights: expected shape {batch} (no mentor: no action axis), got "
                    f"{weights.shape}"
                )
            raise ValueError(
                f"weights: expected shape {batch} + ({num_actions} or {num_actions + 1},) "
                f"x {self.num_mentors} (one axis per mentor), got {weights.shape}"
            )
        return weights

    def check(self, weights=None):
        """Raises `ValueError` on the first failed value condition (with `weights`, those
        of the weights too); does nothing when some array is a tracer."""
        arrays = [*self[:5], weights]
        if any(isinstance(x, jax.core.Tracer) for x in arrays):
            return
        numpy = CheckedProblem(*(None if x is None else np.asarray(x) for x in self[:5]), self[5])
        for name, what, mask in value_conditions(
            numpy, weights=None if weights is None else np.asarray(weights), xp=np
        ):
            if np.any(mask):
                index = tuple(int(i) for i in np.argwhere(mask)[0])
                raise ValueError(
                    f"{name}: {what}" + (f" (first at index {index})" if index else "")
                )


def value_conditions(problem, *, weights=None, xp=jnp):
    """The value conditions, `(name, what, mask)` in the order they are reported.

    `mask` is True where the condition fails. `xp` is `numpy` (concrete arrays: the eager
    checks stop at the first failure, so later masks never see invalid values) or
    `jax.numpy` (traced arrays, for `posterior.checked`). The index reported for mentor
    counts is that of the caller's form (`problem.mentor_axis`).
    """
    prior, observer_counts, mentor_counts, none_prior, action_prior, mentor_axis = problem
    named = {
        "prior": prior,
        "observer_counts": observer_counts,
        "mentor_counts": mentor_counts,
        "none_prior": none_prior,
        "action_prior": action_prior,
        "weights": weights,
    }
    for name, x in named.items():
        if x is not None:
            yield name, "expected finite, non-negative entries", ~(xp.isfinite(x) & (x >= 0))
    support = prior > 0
    yield "prior", "a row has no supported slot", ~support.any(-1)
    yield (
        "observer_counts",
        "counts on a slot the prior does not support",
        (observer_counts > 0) & ~support,
    )
    if none_prior is not None:
        yield "none_prior", "a row has no supported slot", ~(none_prior > 0).any(-1)
    # covers[j, ..., a]: candidate a supports every successor mentor j produced; the ⊥
    # column is that of none_prior, or True for a ⊥ column of weights (it carries no counts).
    hit = mentor_counts > 0
    covers = xp.all(~hit[..., None, :] | support, -1)
    covers_none = xp.ones(covers.shape[:-1], bool)
    if none_prior is not None:
        covers_none = xp.all(~hit | (none_prior > 0), -1)
    covers = xp.concatenate([covers, covers_none[..., None]], -1)  # [J, ..., A + 1]
    if action_prior is not None:
        off = xp.abs(action_prior.sum(-1) - 1) > SUM_TOL
        yield "action_prior", "expected it to sum to 1 over the last axis", off
        impossible = ~xp.any(covers[..., : action_prior.shape[-1]] & (action_prior > 0), -1)
        yield (
            "mentor_counts",
            "no candidate action with positive prior probability supports every "
            "successor the mentor produced",
            impossible if mentor_axis else impossible[0],
        )
    if weights is not None:
        num_mentors = mentor_counts.shape[0]
        total = weights.reshape(weights.shape[: weights.ndim - num_mentors] + (-1,)).sum(-1)
        yield (
            "weights",
            "expected them to sum to 1 over the action axes",
            xp.abs(total - 1) > SUM_TOL,
        )
        covers = covers[..., : weights.shape[-1]] if num_mentors else covers
        feasible = xp.ones(weights.shape, bool)
        for j in range(num_mentors):
            shape = (1,) * j + (-1,) + (1,) * (num_mentors - j - 1)
            feasible = feasible & covers[j].reshape(covers[j].shape[:-1] + shape)
        yield (
            "weights",
            "positive weight on giving mentor counts to an action whose prior does not "
            "support them",
            (weights > 0) & ~feasible,
        )
