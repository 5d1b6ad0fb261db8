"""The validation reports' yardstick: errors in Monte Carlo standard errors against the closed
form, the closed-form answers they are measured against, the thresholds and diagnostic limits
of every NUTS check, and the report records the reports share (their figures, command line
and writers are `validation_reports`).

Used by `validation/validate_posterior.py`, `validation/validate_on_history.py` and the tests
of the oracle (`tests/inference/test_model.py`). It lives in the package, not in `validation/`, so
that
the tests and the notebooks import it as installed.
"""

import math
import time
from typing import NamedTuple

import arviz as az
import numpy as np
from scipy.stats import genpareto, norm

from ppl_imitation.inference import posterior
from ppl_imitation.inference.problem import CheckedProblem

__all__ = [
    "MAX_DIVERGENCES",
    "MAX_MCSE",
    "MAX_RHAT",
    "MIN_ESS_BULK",
    "MOMENTS",
    "TAIL_CUTS",
    "TAIL_FROM",
    "SummandMoments",
    "Tail",
    "closed_form",
    "diagnostics_within_limits",
    "entry_errors",
    "exceedance",
    "fit_tail",
    "summand_moments",
    "frequency_indicators",
    "mcse_errors",
    "summand_ess",
    "measured_tail",
    "miss_chance",
    "nuts_record",
    "replicate_errors",
    "report_verdict",
    "signed_summary",
    "tail_record",
    "threshold",
    "varying",
]


# ---------------------------------------------------------------------------------------------
# Errors in Monte Carlo standard errors
# ---------------------------------------------------------------------------------------------


def mcse_errors(draws, expected, statistic="mean", *, sd=None, skewness=None, ess=None):
    """Signed errors in MCSE units per entry: `t = (estimate - expected) / MCSE`,
    `MCSE = sd / sqrt(ESS)`, normalised for the estimate's skewness when it is known.

    * `"mean"`: the draws' mean; `sd` of the draws, ESS of the draws (`arviz.ess`, "mean").
    * `"var"`: the mean of the squared deviations `(x - mean)^2`; `sd` of those squares, ESS
      of the squares.
    * `"freq"`: draws are 0/1 indicators, `expected` a probability `p`; `sd` is
      `sqrt(p (1 - p))`.
    Where an ESS is undefined (constant draws) it is the number of draws. A zero difference
    counts as 0 units (an entry that is exactly right, e.g. a constant).

    A mean of `ESS` skewed summands (skewness `γ`) is skewed too, `g = γ / sqrt(ESS)`; with
    `skewness` given, `t` is mapped to the normal scale by inverting the first Cornish-Fisher
    term `t = z + g (z^2 - 1) / 6` on its increasing branch,
    `z = (3 / g) (sqrt(1 + (2 g / 3) (t + g / 6)) - 1)` (`z = -3 / g` below its domain).

    Args:
      draws: `[chains, samples, ...]`.
      expected: `[...]` exact values.
      statistic: `"mean"`, `"var"` or `"freq"`.
      sd: `[...]` the exact standard deviation of the summand (`SummandMoments`; ignored for
        `"freq"`). None: the draws' sample standard deviation, whose ratio to the exact one
        has a heavy left tail when the summand is skewed (the squares of a small Dirichlet
        entry), so the errors' tails are too heavy.
      skewness: `[...]` the exact skewness of the summand (`SummandMoments`), or None (no
        normalisation).
      ess: `[...]` `summand_ess(draws, statistic)`, for a caller that measures one set of
        draws with several yardsticks (the ESS is most of the cost); None: computed here.

    Returns:
      `[...]` signed errors in MCSE units (positive: the draws' estimate is too large).
    """
    draws = np.asarray(draws, np.float64)
    expected = np.asarray(expected, np.float64)
    summand = _summand(draws, statistic)
    if statistic == "freq":
        sd = np.sqrt(expected * (1 - expected))
    elif sd is None:
        sd = summand.reshape((-1,) + summand.shape[2:]).std(0, ddof=1)
    ess = _ess(summand) if ess is None else np.asarray(ess)
    error = summand.mean((0, 1)) - expected
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(error == 0, 0.0, error * np.sqrt(ess) / np.asarray(sd, np.float64))
        if skewness is None:
            return t
        g = np.asarray(skewness, np.float64) / np.sqrt(ess)
        g = np.where(np.abs(g) < 1e-12, 1e-12, g)  # g -> 0: z -> t
        root = np.sqrt(np.maximum(1 + (2 * g / 3) * (t + g / 6), 0.0))
        return np.where(error == 0, 0.0, (3 / g) * (root - 1))


def summand_ess(draws, statistic="mean"):
    """The ESS (`arviz.ess`, "mean") of `mcse_errors`' summands of `draws [chains, samples,
    ...]` per entry; the number of draws where it is undefined (constant draws)."""
    return _ess(_summand(np.asarray(draws, np.float64), statistic))


def _ess(summand):
    ess = np.asarray(az.ess(summand, method="mean"))
    return np.where(np.isfinite(ess), ess, summand.shape[0] * summand.shape[1])


def _summand(draws, statistic):
    """What `mcse_errors` averages: the draws (`"mean"`, `"freq"`) or their squared
    deviations from their mean (`"var"`)."""
    if statistic in ("mean", "freq"):
        return draws
    if statistic == "var":
        return (draws - draws.mean((0, 1))) ** 2
    raise ValueError(f"statistic: expected 'mean', 'var' or 'freq', got {statistic!r}")


class SummandMoments(NamedTuple):
    """The exact scale and shape of the summands of `mcse_errors`, per entry `[..., A, T]`.

    Fields:
      mean_sd, mean_skewness: standard deviation and skewness of `D` (for `"mean"`).
      var_sd, var_skewness: of the squared deviation `(D - E D)^2` (for `"var"`).
    """

    mean_sd: np.ndarray
    mean_skewness: np.ndarray
    var_sd: np.ndarray
    var_skewness: np.ndarray


def summand_moments(prior, observer_counts, mentor_counts, weights) -> SummandMoments:
    """`SummandMoments` of every entry of `D` under the Eq. 3 mixture (arguments as
    `posterior.posterior_moments`), in float64.

    From the central moments `c_m = E (D - E D)^m`: the mixture over the joint assignments
    `k` (probability `p_k`, entry `Beta(a, b)`) of the raw moments
    `E_k D^m = Π_{i<m} (a + i) / (a + b + i)`, centred by the binomial expansion; then
    `sd(D) = sqrt(c2)`, `skew(D) = c3 / c2^1.5`, `sd(Y) = sqrt(c4 - c2^2)` and
    `skew(Y) = (c6 - 3 c2 c4 + 2 c2^3) / sd(Y)^3` for `Y = (D - E D)^2`. All 0 on
    unsupported slots and on rows with one supported slot.
    """
    problem = CheckedProblem.from_arrays(prior, observer_counts, mentor_counts)
    weights = problem.as_weights(weights)
    problem.check(weights)
    p, concentration = posterior._mixture(problem.alpha, problem.mentor_counts, weights)
    p, a = np.asarray(p, np.float64), np.asarray(concentration, np.float64)
    n = a.sum(-1, keepdims=True)
    raw_k = np.cumprod([(a + i) / (n + i) for i in range(6)], axis=0)  # [6, ..., K, A, T]
    raw = (np.concatenate([np.ones_like(raw_k[:1]), raw_k]) * p).sum(-3)  # [7, ..., A, T]
    mu = raw[1]
    central = [
        sum(math.comb(m, j) * raw[j] * (-mu) ** (m - j) for j in range(m + 1)) for m in range(7)
    ]
    c2 = np.maximum(central[2], 0.0)
    c3, c4, c6 = central[3], np.maximum(central[4], 0.0), np.maximum(central[6], 0.0)
    var_sd = np.sqrt(np.maximum(c4 - c2**2, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_skewness = np.where(c2 > 0, c3 / c2**1.5, 0.0)
        var_skewness = np.where(var_sd > 0, (c6 - 3 * c2 * c4 + 2 * c2**3) / var_sd**3, 0.0)
    return SummandMoments(np.sqrt(c2), mean_skewness, var_sd, var_skewness)


MOMENTS = SummandMoments._fields  # mean_sd, mean_skewness, var_sd, var_skewness

# ---------------------------------------------------------------------------------------------
# The closed form, and NUTS against it
# ---------------------------------------------------------------------------------------------


MAX_MCSE = 4.0


# Diagnostic limits of every NUTS check, those of `tests/inference/test_model.py`.
MAX_RHAT, MIN_ESS_BULK, MAX_DIVERGENCES = 1.01, 400, 0


def closed_form(problem, given_top=None):
    """The closed-form answers for `problem`: weights, moments, `⊥`-row moments.

    Args:
      problem: `run_nuts` keyword arguments.
      given_top: optional bool `[S]`: at these states the moments (not the weights) are those
        given the most probable assignment of the mentors' actions (the joint's top entry
        for two mentors), the mode a local sampler stays in when the rest is negligible.

    Returns:
      dict: `mean`, `var`, the `SummandMoments` fields (`mean_sd`, `mean_skewness`,
      `var_sd`, `var_skewness`: the MCSE scale and shape) and `varying` (the entry is not
      constant, by the prior's support), each `[S, A, T]`; `weights` `[J, S, A']` (marginal
      per mentor); `joint` `[S, A', ..., A']` (one axis per mentor: for one mentor its
      weights); the same quantities of the ⊥
      rows with a `_none` suffix, `[J, S, T]` (with `⊥`).
    """
    record = CheckedProblem.from_arrays(
        *(problem[k] for k in ("prior", "observer_counts", "mentor_counts")),
        none_prior=problem.get("none_prior"),
        action_prior=problem.get("action_prior"),
        mentor_axis=True,
    )
    prior, _, mentor = (problem[k] for k in ("prior", "observer_counts", "mentor_counts"))
    none_prior, num_mentors = problem.get("none_prior"), record.num_mentors
    mixture = np.asarray(
        posterior.joint_mentor_posterior(
            *record[:3], action_prior=record.action_prior, none_prior=record.none_prior
        )
    )
    out = {"joint": mixture}
    out["weights"] = np.asarray(posterior.marginal_mentor_posteriors(mixture, num_mentors))
    args = record.arguments()
    if given_top is not None:
        flat = mixture.reshape(len(mixture), -1)
        top = np.eye(flat.shape[1])[flat.argmax(-1)].reshape(mixture.shape)
        mixture = np.where(np.reshape(given_top, (-1,) + (1,) * (mixture.ndim - 1)), top, mixture)
    out["mean"], out["var"] = posterior.posterior_moments(*args, mixture)
    out.update(zip(MOMENTS, summand_moments(*args, mixture), strict=True))
    out["varying"] = varying(prior)
    if none_prior is not None:
        # The marginals of the mixture the moments use (given the top assignment at given_top).
        marginals = np.asarray(posterior.marginal_mentor_posteriors(mixture, num_mentors))
        # Mentor j's ⊥ row: Dir(n_⊥ + c_j) with probability w_j(⊥), else Dir(n_⊥) (a
        # one-action Eq. 3 mixture).
        moments = []
        for j in range(num_mentors):
            w_none = marginals[j, :, -1]
            none_args = (none_prior[:, None, :], np.zeros_like(none_prior[:, None, :]), mentor[j])
            none_weights = np.stack([w_none, 1 - w_none], -1)
            m, v = posterior.posterior_moments(*none_args, none_weights)
            moments.append([m, v, *summand_moments(*none_args, none_weights)])
        for k, name in enumerate(("mean", "var", *MOMENTS)):
            out[f"{name}_none"] = np.stack([np.asarray(m[k])[:, 0] for m in moments])
        out["varying_none"] = np.broadcast_to(varying(none_prior), out["mean_none"].shape)
    return {
        k: np.asarray(v, bool if k.startswith("varying") else np.float64) for k, v in out.items()
    }


def varying(prior):
    """The entries that are not constant: supported slots of rows with two or more."""
    support = np.asarray(prior) > 0
    return support & (support.sum(-1, keepdims=True) > 1)


def entry_errors(result, exact):
    """Signed errors (MCSE units, exact standard deviations) of a `NutsResult` against
    `closed_form` at the states run, for the entries of `D` and `D_⊥` that are not constant.

    Returns:
      dict quantity (`mean`, `var`, `mean_none`, `var_none`) -> `(errors, compared)`, both
      `[S', ...]` (the state axis first; `compared`: the entry is not constant).
    """
    D = result.D  # [C, N, S', A, T]
    compared = {}
    for q in ("mean", "var"):
        scale = dict(sd=exact[f"{q}_sd"], skewness=exact[f"{q}_skewness"])
        compared[q] = (mcse_errors(D, exact[q], q, **scale), exact["varying"])
    if "mean_none" in exact:
        D_none = result.D_none  # [C, N, J, S', T]
        varying = np.moveaxis(exact["varying_none"], 1, 0)
        for q in ("mean", "var"):
            scale = dict(sd=exact[f"{q}_sd_none"], skewness=exact[f"{q}_skewness_none"])
            errors = mcse_errors(D_none, exact[f"{q}_none"], q, **scale)
            compared[f"{q}_none"] = (np.moveaxis(errors, 1, 0), varying)
    return compared


def frequency_indicators(mentor_action, num_choices):
    """The `infer_discrete` draws `[C, N, J, S']` as 0/1 indicators: of each mentor's candidate,
    `[C, N, J, S', A']`, and, for two mentors, of the joint assignment, `[C, N, S', A', A']`
    (None otherwise)."""
    choices = np.arange(num_choices)
    freq = mentor_action[..., None] == choices
    if mentor_action.shape[2] != 2:
        return freq, None
    first = mentor_action[:, :, 0, :, None, None] == choices[:, None]
    return freq, first & (mentor_action[:, :, 1, :, None, None] == choices)


def signed_summary(errors):
    """Per quantity: the largest |error|, the most negative and most positive errors, the
    mean error and the number of entries (`errors`: quantity -> 1-D signed errors)."""
    return {
        q: dict(
            max_abs=float(np.max(np.abs(e))),
            min=float(np.min(e)),
            max=float(np.max(e)),
            mean=float(np.mean(e)),
            num_entries=int(e.size),
        )
        for q, e in errors.items()
    }


class Tail(NamedTuple):
    """The measured tail of the errors `z` of NUTS runs (MCSE units), peaks over a cut: the
    share `rate` of `|z|` above `cut`, and a generalised Pareto distribution (`shape`,
    `scale`) of the excess `|z| - cut` there, fitted to `num_errors` errors of independent
    NUTS replicates (`fit_tail`). So `P(|z| > c) = rate * GPD.sf(c - cut)` for `c >= cut`:
    the extreme-value model of a tail, which extrapolates from the largest errors measured
    rather than from the bulk (a normal tail has `shape` near 0 or below it, a heavier one
    above)."""

    cut: float
    rate: float
    shape: float
    scale: float
    num_errors: int

    def sf(self, c):
        """`P(|z| > c)` under the tail, for `c >= cut`."""
        return self.rate * genpareto.sf(np.asarray(c) - self.cut, self.shape, scale=self.scale)


TAIL_FROM = 2.0  # the cut of the peaks-over-threshold fit (about 4.6% of normal errors)
MIN_EXCEEDANCES = 30  # the fewest errors above the cut a fit may use


def replicate_errors(key, problem, errors_of, num_replicates, nuts, **run_kwargs):
    """The errors of `num_replicates` independent NUTS runs of 2 chains each on `problem`.

    The runs are one vectorised `model.run_nuts` call with `C * num_replicates` chains (each
    chain has its own warm-up and adaptation; `C`: `nuts["num_chains"]`, 2 if not given),
    split into runs of `C` chains; `errors_of` maps one run (a `NutsResult`; its `idata` and
    `diagnostics` are the whole call's) to a dict quantity -> 1-D signed errors, as a report
    measures one run.

    Returns:
      dict quantity -> 1-D errors of all replicates, concatenated.
    """
    if num_replicates < 1:
        raise ValueError(f"num_replicates: expected at least 1, got {num_replicates}")
    from ppl_imitation.inference import (
        model,  # NumPyro: imported by the reports only, not by the kit
    )

    nuts = dict(nuts)
    C = nuts.pop("num_chains", 2)
    result = model.run_nuts(key, **problem, num_chains=C * num_replicates, **nuts, **run_kwargs)
    out = {}
    for r in range(num_replicates):
        pair = slice(C * r, C * r + C)
        one = result._replace(
            D=result.D[pair],
            D_none=None if result.D_none is None else result.D_none[pair],
            mentor_action=result.mentor_action[pair],
        )
        for q, e in errors_of(one).items():
            out.setdefault(q, []).append(np.ravel(e))
    return {q: np.concatenate(e) for q, e in out.items()}


def fit_tail(errors, cut=TAIL_FROM):
    """The `Tail` of pooled NUTS replicate errors: the share of `|z|` above `cut` and the
    maximum-likelihood generalised Pareto distribution of the excess (`scipy.stats.genpareto`,
    location 0)."""
    z = np.abs(np.asarray(errors, np.float64))
    if z.ndim != 1 or not np.all(np.isfinite(z)):
        raise ValueError("errors: expected a 1-D array of finite errors")
    excess = z[z > cut] - cut
    if excess.size < MIN_EXCEEDANCES:
        raise ValueError(
            f"errors: {excess.size} of {z.size} errors above {cut}, fewer than the "
            f"{MIN_EXCEEDANCES} a tail fit needs: run more replicates"
        )
    shape, _, scale = genpareto.fit(excess, floc=0)
    return Tail(float(cut), excess.size / z.size, float(shape), float(scale), int(z.size))


def measured_tail(replicates, num_replicates):
    """The measured tail of a report: `replicates` yields `(label, errors [E])`, the pooled
    errors of `num_replicates` independent NUTS runs of one problem at a time (printed as
    they come); all are pooled and their tail fitted (`fit_tail`).

    Returns:
      `(errors [E], tail, record)`: the pooled errors, their `Tail` and the report's record
      (`tail_record`, with the number of replicates and the seconds taken).
    """
    start, pooled = time.perf_counter(), []
    last = start
    for label, z in replicates:
        now = time.perf_counter()
        print(
            f"  [replicates] {label}: {num_replicates} runs, {z.size} errors, sd {z.std():.3f}, "
            f"max |z| {np.abs(z).max():.2f}; {now - last:.0f} s",
            flush=True,
        )
        pooled.append(z)
        last = now
    errors = np.concatenate(pooled)
    tail = fit_tail(errors)
    record = dict(
        tail_record(errors, tail),
        replicates=num_replicates,
        seconds=time.perf_counter() - start,
    )
    print(
        f"[replicates] {record['num_errors']} errors: sd {record['sd']:.3f}, excess kurtosis "
        f"{record['excess_kurtosis']:+.3f}, max |z| {record['max_abs']:.2f}; "
        f"{tail.rate:.2%} over {tail.cut:g}, GPD shape {tail.shape:+.3f}, scale "
        f"{tail.scale:.3f}; threshold of 1,000 entries {threshold(1000, tail):.2f}; "
        f"{record['seconds']:.0f} s",
        flush=True,
    )
    return errors, tail, record


TAIL_CUTS = (2.0, 3.0, 4.0, 5.0)


def tail_record(errors, tail):
    """The tail table of pooled replicate errors: per cut `c` in `TAIL_CUTS` the counts below
    `-c` and above `c`, and the count of `|z| > c` expected of the normal and of the fitted
    `tail`; with the errors' number, mean, sd, excess kurtosis and largest |error|, and the
    fit."""
    z = np.asarray(errors, np.float64)
    n = z.size
    tails = [
        dict(
            cut=c,
            below=int(np.sum(z < -c)),
            above=int(np.sum(z > c)),
            normal=float(2 * n * norm.sf(c)),
            fitted=float(n * tail.sf(c)),
        )
        for c in TAIL_CUTS
    ]
    centred = z - z.mean()
    return dict(
        num_errors=int(n),
        mean=float(z.mean()),
        sd=float(z.std()),
        excess_kurtosis=float(np.mean(centred**4) / np.mean(centred**2) ** 2 - 3),
        max_abs=float(np.abs(z).max()),
        fit=tail._asdict(),
        tails=tails,
    )


def exceedance(c, tail):
    """`P(|z| > c)` for `c >= tail.cut`: under the measured `tail`, or under the normal where
    that is larger (a measured tail may widen the yardstick's nominal one, never narrow it)."""
    return np.maximum(2 * norm.sf(c), tail.sf(np.maximum(c, tail.cut)))


def threshold(num_entries, tail):
    """The error threshold of a NUTS run over `num_entries` compared entries: the bound `c` of
    a 5% family-wise test (Bonferroni), `num_entries * exceedance(c) = 0.05`, and at least 4
    MCSE."""
    level = 0.05 / num_entries
    bound = float(norm.isf(level / 2))
    if level < tail.rate:
        measured = tail.cut + genpareto.isf(level / tail.rate, tail.shape, scale=tail.scale)
        bound = max(bound, float(measured))
    return max(MAX_MCSE, bound)


def miss_chance(error, num_entries, tail):
    """The chance that a right sampler's run over `num_entries` independent entries has an
    error of at least `error` (`>= tail.cut`) somewhere: `1 - (1 - exceedance)^n`, the
    p-value of a run's largest error."""
    return float(-np.expm1(num_entries * np.log1p(-exceedance(error, tail))))


def report_verdict(records, tail):
    """The report's own 5% family-wise test over all its runs' entries: the largest error of
    all runs against the threshold of their total number of entries, and its p-value
    (`miss_chance`). Each run's own test is at 5%, so among many runs one over its threshold
    is expected now and then; this is the verdict on the report as a whole."""
    n = sum(sum(r["num_entries"].values()) for r in records)
    largest = max(r["max_error"] for r in records)
    bound = threshold(n, tail)
    return dict(
        num_entries=n,
        max_error=largest,
        threshold=bound,
        within_threshold=largest < bound,
        p_value=miss_chance(max(largest, tail.cut), n, tail),
    )


def diagnostics_within_limits(diagnostics):
    """R-hat below `MAX_RHAT`, bulk ESS above `MIN_ESS_BULK`, at most `MAX_DIVERGENCES`."""
    return bool(
        diagnostics.max_rhat < MAX_RHAT
        and diagnostics.min_ess_bulk > MIN_ESS_BULK
        and diagnostics.num_divergences <= MAX_DIVERGENCES
    )


def nuts_record(kind, problem, result, errors, seconds, tail):
    """The report's entry for one NUTS run (`errors`: quantity -> 1-D signed errors), judged
    against the threshold under the measured `tail` (`threshold`)."""
    signed = signed_summary(errors)
    S = len(result.states)
    _, A, T = problem["prior"].shape
    J = problem["mentor_counts"].shape[0]
    d = result.diagnostics
    largest = max(v["max_abs"] for v in signed.values())
    n = sum(v["num_entries"] for v in signed.values())
    record = dict(
        kind=kind,
        sizes=dict(S=S, A=A, T=T, J=J),
        errors={q: v["max_abs"] for q, v in signed.items()},
        signed_errors=signed,
        num_entries={q: v["num_entries"] for q, v in signed.items()},
        max_error=largest,
        threshold=threshold(n, tail),
        p_value=miss_chance(max(tail.cut, largest), n, tail),
        diagnostics=d._asdict(),
        diagnostics_within_limits=diagnostics_within_limits(d),
        seconds=seconds,
    )
    record["within_threshold"] = record["max_error"] < record["threshold"]
    print(
        f"  {kind} S={S} A={A} T={T} J={J}: max |error| {record['max_error']:.2f} MCSE "
        f"(threshold {record['threshold']:.2f}, p-value {record['p_value']:.2g}; "
        + ", ".join(f"{q} {v['min']:+.2f}..{v['max']:+.2f}" for q, v in signed.items())
        + f"); R-hat {d.max_rhat:.3f}, bulk ESS {d.min_ess_bulk:.0f}, "
        f"{d.num_divergences} divergences; {seconds:.1f} s",
        flush=True,
    )
    return record
