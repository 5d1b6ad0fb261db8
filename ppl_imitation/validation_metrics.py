"""The validation reports' yardstick: errors in Monte Carlo standard errors against the closed
form, the closed-form answers they are measured against, the thresholds and diagnostic limits
of every NUTS check, and the report records and error table the two reports share.

Used by `validation/validate_posterior.py`, `validation/validate_on_history.py` and the tests
of the oracle (`tests/test_model.py`). It lives in the package, not in `validation/`, so that
the tests and the notebooks import it as installed.
"""

import argparse
import json
import math
from pathlib import Path
from typing import NamedTuple

import arviz as az
import numpy as np
from scipy.stats import norm

from ppl_imitation import posterior
from ppl_imitation.problem import Problem

__all__ = [
    "MAX_DIVERGENCES",
    "MAX_MCSE",
    "MAX_RHAT",
    "MIN_ESS_BULK",
    "MOMENTS",
    "ExactMoments",
    "closed_form",
    "diagnostics_within_limits",
    "entry_errors",
    "exact_moments",
    "finite",
    "frequency_indicators",
    "mcse_errors",
    "nuts_record",
    "plot_errors",
    "report_arguments",
    "quantity_order",
    "signed_summary",
    "threshold",
    "varying",
    "write_report",
]


# ---------------------------------------------------------------------------------------------
# Errors in Monte Carlo standard errors
# ---------------------------------------------------------------------------------------------


def mcse_errors(draws, expected, statistic="mean", *, sd=None, skewness=None):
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
      sd: `[...]` the exact standard deviation of the summand (`ExactMoments`; ignored for
        `"freq"`). None: the draws' sample standard deviation, whose ratio to the exact one
        has a heavy left tail when the summand is skewed (the squares of a small Dirichlet
        entry), so the errors' tails are too heavy.
      skewness: `[...]` the exact skewness of the summand (`ExactMoments`), or None (no
        normalisation).

    Returns:
      `[...]` signed errors in MCSE units (positive: the draws' estimate is too large).
    """
    draws = np.asarray(draws, np.float64)
    expected = np.asarray(expected, np.float64)
    if statistic == "mean":
        summand = draws
    elif statistic == "var":
        summand = (draws - draws.mean((0, 1))) ** 2
    elif statistic == "freq":
        summand, sd = draws, np.sqrt(expected * (1 - expected))
    else:
        raise ValueError(f"statistic: expected 'mean', 'var' or 'freq', got {statistic!r}")
    if sd is None:
        sd = summand.reshape((-1,) + summand.shape[2:]).std(0, ddof=1)
    ess = np.asarray(az.ess(summand, method="mean"))
    ess = np.where(np.isfinite(ess), ess, draws.shape[0] * draws.shape[1])
    error = summand.mean((0, 1)) - expected
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(error == 0, 0.0, error * np.sqrt(ess) / np.asarray(sd, np.float64))
        if skewness is None:
            return t
        g = np.asarray(skewness, np.float64) / np.sqrt(ess)
        g = np.where(np.abs(g) < 1e-12, 1e-12, g)  # g -> 0: z -> t
        root = np.sqrt(np.maximum(1 + (2 * g / 3) * (t + g / 6), 0.0))
        return np.where(error == 0, 0.0, (3 / g) * (root - 1))


class ExactMoments(NamedTuple):
    """The exact scale and shape of the summands of `mcse_errors`, per entry `[..., A, T]`.

    Fields:
      mean_sd, mean_skewness: standard deviation and skewness of `D` (for `"mean"`).
      var_sd, var_skewness: of the squared deviation `(D - E D)^2` (for `"var"`).
    """

    mean_sd: np.ndarray
    mean_skewness: np.ndarray
    var_sd: np.ndarray
    var_skewness: np.ndarray


def exact_moments(prior, observer_counts, mentor_counts, weights) -> ExactMoments:
    """`ExactMoments` of every entry of `D` under the Eq. 3 mixture (arguments as
    `posterior.posterior_moments`), in float64.

    From the central moments `c_m = E (D - E D)^m`: the mixture over the joint assignments
    `k` (probability `p_k`, entry `Beta(a, b)`) of the raw moments
    `E_k D^m = Π_{i<m} (a + i) / (a + b + i)`, centred by the binomial expansion; then
    `sd(D) = sqrt(c2)`, `skew(D) = c3 / c2^1.5`, `sd(Y) = sqrt(c4 - c2^2)` and
    `skew(Y) = (c6 - 3 c2 c4 + 2 c2^3) / sd(Y)^3` for `Y = (D - E D)^2`. All 0 on
    unsupported slots and on rows with one supported slot.
    """
    problem = Problem.from_arrays(prior, observer_counts, mentor_counts)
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
    return ExactMoments(np.sqrt(c2), mean_skewness, var_sd, var_skewness)


MOMENTS = ExactMoments._fields  # mean_sd, mean_skewness, var_sd, var_skewness

# ---------------------------------------------------------------------------------------------
# The closed form, and NUTS against it
# ---------------------------------------------------------------------------------------------


MAX_MCSE = 4.0


# Diagnostic limits of every NUTS check, those of `tests/test_model.py`.
MAX_RHAT, MIN_ESS_BULK, MAX_DIVERGENCES = 1.01, 400, 0


def closed_form(problem, given_top=None):
    """The closed-form answers for `problem`: weights, moments, `⊥`-row moments.

    Args:
      problem: `run_nuts` keyword arguments.
      given_top: optional bool `[S]`: at these states the moments (not the weights) are those
        given the most probable assignment of the mentors' actions (the joint's top entry
        for two mentors), the mode a local sampler stays in when the rest is negligible.

    Returns:
      dict: `mean`, `var`, the `ExactMoments` fields (`mean_sd`, `mean_skewness`,
      `var_sd`, `var_skewness`: the MCSE scale and shape) and `varying` (the entry is not
      constant, by the prior's support), each `[S, A, T]`; `weights` `[J, S, A']` (marginal
      per mentor); `joint` `[S, A', ..., A']` (one axis per mentor: for one mentor its
      weights); the same quantities of the ⊥
      rows with a `_none` suffix, `[J, S, T]` (with `⊥`).
    """
    record = Problem.from_arrays(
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
    out.update(zip(MOMENTS, exact_moments(*args, mixture), strict=True))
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
            moments.append([m, v, *exact_moments(*none_args, none_weights)])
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


def threshold(num_entries):
    """The error threshold for a problem: 4 MCSE, or the Bonferroni bound of a 5% family-wise
    test over `num_entries` errors when that is larger (the max of many |N(0, 1)| grows)."""
    return max(MAX_MCSE, float(norm.isf(0.05 / (2 * num_entries))))


def diagnostics_within_limits(diagnostics):
    """R-hat below `MAX_RHAT`, bulk ESS above `MIN_ESS_BULK`, at most `MAX_DIVERGENCES`."""
    return bool(
        diagnostics.max_rhat < MAX_RHAT
        and diagnostics.min_ess_bulk > MIN_ESS_BULK
        and diagnostics.num_divergences <= MAX_DIVERGENCES
    )


def nuts_record(kind, problem, result, errors, seconds):
    """The report's entry for one NUTS run (`errors`: quantity -> 1-D signed errors)."""
    signed = signed_summary(errors)
    S = len(result.states)
    _, A, T = problem["prior"].shape
    J = problem["mentor_counts"].shape[0]
    d = result.diagnostics
    record = dict(
        kind=kind,
        sizes=dict(S=S, A=A, T=T, J=J),
        errors={q: v["max_abs"] for q, v in signed.items()},
        signed_errors=signed,
        num_entries={q: v["num_entries"] for q, v in signed.items()},
        max_error=max(v["max_abs"] for v in signed.values()),
        threshold=threshold(sum(v["num_entries"] for v in signed.values())),
        diagnostics=d._asdict(),
        diagnostics_within_limits=diagnostics_within_limits(d),
        seconds=seconds,
    )
    record["within_threshold"] = record["max_error"] < record["threshold"]
    print(
        f"  {kind} S={S} A={A} T={T} J={J}: max |error| {record['max_error']:.2f} MCSE "
        f"(threshold {record['threshold']:.2f}; "
        + ", ".join(f"{q} {v['min']:+.2f}..{v['max']:+.2f}" for q, v in signed.items())
        + f"); R-hat {d.max_rhat:.3f}, bulk ESS {d.min_ess_bulk:.0f}, "
        f"{d.num_divergences} divergences; {seconds:.1f} s",
        flush=True,
    )
    return record


# ---------------------------------------------------------------------------------------------
# Reports
# ---------------------------------------------------------------------------------------------


def plot_errors(records, path):
    """The error table: problems x quantities, in MCSE units (red: over the threshold)."""
    quantities = sorted({q for r in records for q in r["errors"]}, key=quantity_order)
    table = np.array([[r["errors"].get(q, np.nan) for q in quantities] for r in records])
    labels = [
        f"{r['kind']} S={r['sizes']['S']} A={r['sizes']['A']} T={r['sizes']['T']} "
        f"J={r['sizes']['J']} (R-hat {r['diagnostics']['max_rhat']:.3f}, "
        f"ESS {r['diagnostics']['min_ess_bulk']:.0f}, thr {r['threshold']:.1f})"
        for r in records
    ]
    import matplotlib.pyplot as plt  # the reports choose the backend

    fig, ax = plt.subplots(figsize=(1.1 * len(quantities) + 5.5, 0.42 * len(records) + 1.8))
    image = ax.imshow(table, cmap="viridis", vmin=0, vmax=MAX_MCSE, aspect="auto")
    for (i, j), v in np.ndenumerate(table):
        if np.isfinite(v):
            over = v >= records[i]["threshold"]
            color = "red" if over else ("w" if v < 2.5 else "k")
            ax.text(j, i, f"{v:.2f}", ha="center", va="center", color=color, fontsize=8)
    ax.set_xticks(range(len(quantities)), quantities, rotation=30, ha="right")
    ax.set_yticks(range(len(records)), labels, fontsize=8)
    fig.colorbar(image, ax=ax, label="max |NUTS − closed form| / MCSE")
    ax.set_title(
        "NumPyro oracle vs closed form: max error per problem and quantity\n"
        "in MCSE units (red: at or over the run's threshold)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def quantity_order(q):
    """The order of the quantities in the records and the error table."""
    order = ["mean", "var", "freq", "joint_freq", "mean_none", "var_none"]
    return order.index(q) if q in order else len(order)


def finite(x):
    """`x` with NaN and infinities replaced by None (strict JSON)."""
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def report_arguments(doc, default_out, quick_help, argv=None):
    """A report's command line, `--out`, `--quick`, `--seed` (`doc`: the report's docstring,
    whose first line describes it); the `--out` folder is made."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(default_out))
    parser.add_argument("--quick", action="store_true", help=quick_help)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def write_report(out, report):
    """`out/report.json`: `report` as strict JSON (`finite`)."""
    (Path(out) / "report.json").write_text(json.dumps(finite(report), indent=2, allow_nan=False))
