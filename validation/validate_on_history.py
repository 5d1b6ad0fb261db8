"""The NumPyro oracle on real histories: a BEBI run's posterior against NUTS (docs/model.md §1.5).

    python -m validation.validate_on_history [--out results/on_history] [--quick] [--seed 0]

One run of a BEBI agent of the experiment registry per `Case` gives the observer's and the
mentors' histories: the paper's BEBI (Eq. 5 weights from 10 samples, the Oracle as mentor)
on FlagWorld and No-South, and, beyond the paper, BEBI with "none of the
above" watching the diagonal mentor (`flagworld-diagonal`, `BEBI-none`, docs/model.md §1.3)
and BEBI watching two mentors at once with the exact joint assignment posterior
(`flagworld-two-mentors`, docs/model.md §1.4). At a few steps `t` of the run, the counts of the
first `t` transitions are the data of the joint model; NUTS on a subset of states
(`model.run_nuts(states=...)`, exact there: the posterior factorises over states) is
compared with the closed form (Eq. 3-4, with ⊥ or `J = 2`) on the same counts: means and
variances of `D` (and of the mentors' ⊥ rows), `infer_discrete` frequencies of each
mentor's action (and of the joint assignment), errors in Monte Carlo standard errors. Then
the weights the agent held at `t` (sampled, Eq. 5; exact for two mentors) are compared with
the exact ones and with the NUTS frequencies.

The histories and their checks are `validation/histories.py`'s.

States run by NUTS, at most `max_states` per step. NUTS is a local sampler: where two of the
mentor's candidate actions both keep posterior mass and the mentor counts are large, the
posterior of `D` has separated modes (the counts sit on one row or the other) that NUTS
does not cross, and its `π_m` frequencies are those of the mode it started in. Such states
(`separated`) are left out of the check, a priori from the closed form; the states checked
are those with mentor data that are either `decided` (for every mentor, the minority
candidates, ⊥ included, hold at most `DECIDED_MASS` of the posterior, too little to matter
at these sample sizes) or `overlapping` (at most `OVERLAP_COUNTS` transitions of every
mentor, so the modes overlap), the most split first, then `observer_only` states (observer
data only; `w` is the prior there). With ⊥, a state where ⊥ is a mentor's top candidate
and that mentor has more than `OVERLAP_COUNTS` transitions is `separated` even when ⊥ holds
all but `DECIDED_MASS`: the ⊥ row is pinned by the mentor's counts alone, and every action
row the observer's data leave loose at that state can absorb those counts instead, a
minority mode NUTS falls into from its random start and does not leave (the first full run
of this report, before the rule, had R-hat 1.09 to 1.73 and errors up to 245 MCSE at all
six such states it ran, and R-hat <= 1.003 at the decided states where an action was top).

At a `decided` state the means and variances are compared with the closed-form moments
given the top assignment (the mode NUTS stays in), not with the full mixture: the minority
candidates' share of the variance, `p_min (var_min + Δ^2)`, grows with the mentor's counts
(400 mentor moves and 3 tries of each action: a bias of about 25 MCSE from a minority of
4.5e-4). Their `π_m` frequencies are compared with the exact weights (the minority's
entries are rare events there, counted but not compared).

Errors are signed (`validation_metrics.mcse_errors`, MCSE from the exact moments); the
threshold, per NUTS run, is on the largest |error|: the Bonferroni bound of a 5%
family-wise test over the run's compared entries under the measured tail of the yardstick
under NUTS, or under the normal where that is larger, and at least 4 MCSE
(`validation_metrics.threshold`). The tail is measured first: independent NUTS runs (the
report's chains and draws, `nuts_replicates` of them, one vectorised call) of each case's
last check, their errors pooled and fitted over 2 MCSE (`validation_metrics.fit_tail`).
Diagnostic limits: `validation_metrics`' (`diagnostics_within_limits`), those of
`validate_posterior` too.

Writes to `--out`: `report.json` (per domain and step: the states and their categories, the
errors, the NUTS diagnostics, the agent's weight errors), `oracle_errors.png` (the error
table in MCSE units, one row per domain and step) and `agent_weights.png` (the agent's
sampled weights and the NUTS frequencies against the exact weights) and `nuts_tail.png` (the
tail of the replicates' errors against the normal's and the fitted one).
"""

import time
from typing import NamedTuple

import arviz as az
import jax
import matplotlib
import numpy as np

from ppl_imitation.inference import model, posterior
from ppl_imitation.inference import validation_metrics as metrics
from ppl_imitation.inference.problem import CheckedProblem
from ppl_imitation.study import validation_reports as reports
from ppl_imitation.study.experiments import EXPERIMENTS, resolve
from validation.histories import Case, make_history

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

DECIDED_MASS = 1e-3  # 1 - max_a w(a) at most this: one mode holds the posterior
OVERLAP_COUNTS = 8  # mentor transitions at most this: the modes of D overlap
MIN_EXPECTED_COUNT = 5  # π_m entries expected fewer times in the draws are rare events
CATEGORIES = ("overlapping", "decided", "observer_only", "separated")


class Settings(NamedTuple):
    """Sizes of the report."""

    cases: tuple[Case, ...]
    max_states: int  # states per NUTS run
    max_observer_only: int  # of which at most this many with observer data only
    nuts: dict  # num_warmup, num_samples, num_chains (vectorised)
    nuts_replicates: int  # independent NUTS runs of each case's last check, for the tail


DEFAULT = Settings(
    cases=(
        Case("flagworld", "BEBI", (200, 1000, 5000)),
        Case("nosouth", "BEBI", (200, 1000, 3000)),
        Case("flagworld-diagonal", "BEBI-none", (200, 1000, 5000)),
        Case("flagworld-two-mentors", "BEBI", (200, 1000, 5000)),
    ),
    max_states=24,
    max_observer_only=4,
    nuts=dict(num_warmup=500, num_samples=1000, num_chains=4),
    nuts_replicates=6,
)
QUICK = Settings(  # about a minute of CPU, for the tests: FlagWorld, short histories
    cases=(
        Case("flagworld", "BEBI", (60, 120)),
        Case("flagworld-diagonal", "BEBI-none", (120,)),
        Case("flagworld-two-mentors", "BEBI", (120,)),
    ),
    max_states=6,
    max_observer_only=2,
    # the draws of tests/inference/test_model.py
    nuts=dict(num_warmup=300, num_samples=1000, num_chains=2),
    nuts_replicates=2,
)


# ---------------------------------------------------------------------------------------------
# States for NUTS
# ---------------------------------------------------------------------------------------------


def categorise(observer_counts, mentor_counts, weights, none_of_the_above=False):
    """Each state's category (`CATEGORIES`, or "" without data) for the NUTS check.

    Args:
      observer_counts: `[S, A, T]`; mentor_counts: `[J, S, T]`; weights: exact marginals
        `[J, S, A']`; none_of_the_above: the last candidate is ⊥.

    Returns:
      str `[S]`.
    """
    mentor_steps = mentor_counts.sum(-1).max(0)
    minority = minority_mass(weights)
    category = np.full(len(minority), "", dtype=object)
    category[observer_counts.sum((1, 2)) > 0] = "observer_only"
    has_mentor = mentor_steps > 0
    category[has_mentor] = "separated"
    decided = minority <= DECIDED_MASS
    if none_of_the_above:  # ⊥ on top with many counts: loose action rows are minority modes
        many = mentor_counts.sum(-1) > OVERLAP_COUNTS  # [J, S]
        none_top = weights.argmax(-1) == weights.shape[-1] - 1
        decided &= ~np.any(many & none_top, axis=0)
    category[has_mentor & decided] = "decided"
    category[has_mentor & (mentor_steps <= OVERLAP_COUNTS)] = "overlapping"
    return category


def minority_mass(weights):
    """`[S]`: the largest mass, over mentors, off each mentor's top candidate."""
    return (1 - weights.max(-1)).max(0)


def choose_states(
    observer_counts, mentor_counts, weights, max_states, max_observer_only, none_of_the_above
):
    """The states NUTS runs on: mentor states it can check, the most split first, then the
    observer-only states with the most data (at least two states: `run_nuts` needs them).
    Arguments as `categorise`'s.

    Returns:
      `(states, category)`: int `[S']` and the category of every state `[S]`.
    """
    category = categorise(observer_counts, mentor_counts, weights, none_of_the_above)
    minority = minority_mass(weights)
    checkable = np.flatnonzero(np.isin(category, ["overlapping", "decided"]))
    checkable = checkable[np.argsort(-minority[checkable], kind="stable")]
    observer_only = np.flatnonzero(category == "observer_only")
    observer_only = observer_only[np.argsort(-observer_counts[observer_only].sum((1, 2)))]
    num_mentor = min(len(checkable), max_states - min(max_observer_only, len(observer_only)))
    states = list(checkable[:num_mentor])
    states += list(observer_only[: max_states - len(states)])
    if len(states) < 2:  # pad with states without data (the prior)
        states += [s for s in np.flatnonzero(category == "") if s not in states][: 2 - len(states)]
    return np.sort(np.asarray(states, int)), category


# ---------------------------------------------------------------------------------------------
# One step of one history
# ---------------------------------------------------------------------------------------------


def weight_errors(agent_weights, exact, mentor_states):
    """The agent's weights against the exact ones at `mentor_states`.

    Args:
      agent_weights, exact: `[S, K]` over the candidates (`K = A'`) or, for two mentors, the
        joint assignments (`K = A'^2`).

    Returns:
      dict: total-variation distances per state (mean, median, max), the largest `|ŵ - w|`,
      and, over the states with an exact top action (`max_a w(a) >= 0.5`), the fraction
      where the agent's top action is another.
    """
    if len(mentor_states) == 0:
        return dict(num_states=0)
    w, e = agent_weights[mentor_states], exact[mentor_states]
    tv = 0.5 * np.abs(w - e).sum(-1)
    clear = e.max(-1) >= 0.5  # an exact top action (no ties)
    return dict(
        num_states=len(mentor_states),
        mean_tv=float(tv.mean()),
        median_tv=float(np.median(tv)),
        max_tv=float(tv.max()),
        max_abs=float(np.abs(w - e).max()),
        num_clear=int(clear.sum()),
        top_action_differs=float(np.mean(w[clear].argmax(-1) != e[clear].argmax(-1)))
        if clear.any()
        else 0.0,
    )


def _max_abs(x, y):
    return float(np.abs(x - y).max()) if np.size(x) else 0.0


def mean_shift(prior, observer_counts, mentor_counts, agent_weights, exact):
    """Largest shift of the Eq. 3 mean of `D` from the agent's weights, in posterior sds.

    All at the same states: `prior`, `observer_counts` `[S', A, T]`, `mentor_counts` `[S', T]`
    (or `[J, S', T]`), weights in the agent's layout (`[S', A']` or the joint)."""
    if len(prior) == 0:
        return 0.0
    args = (prior, observer_counts, mentor_counts)
    mean_agent, _ = posterior.posterior_moments(*args, agent_weights)
    mean_exact, var_exact = map(np.asarray, posterior.posterior_moments(*args, exact))
    varying = var_exact > 0
    shift = np.abs(np.asarray(mean_agent) - mean_exact)[varying] / np.sqrt(var_exact[varying])
    return float(shift.max())


def assignment_frequencies(mentor_action, num_choices):
    """NUTS frequencies `[S', K]` of each state's assignment (one candidate per mentor, `K =
    num_choices ** J`, the agent's joint layout flattened) from draws `[C, N, J, S']`."""
    draws = mentor_action.reshape((-1,) + mentor_action.shape[2:])  # both chains
    num_mentors = draws.shape[1]
    flat = np.ravel_multi_index(tuple(draws[:, j] for j in range(num_mentors)),
                                (num_choices,) * num_mentors)  # fmt: skip
    return np.mean(flat[..., None] == np.arange(num_choices**num_mentors), 0)


def state_errors(result, exact):
    """Signed errors (MCSE units, exact moments) of a `NutsResult` against the closed form.

    Means and variances over the entries of `D` (and of the mentors' ⊥ rows) that are not
    constant (`validation_metrics.entry_errors`); frequencies of each mentor's candidate
    (`freq`) and, for two mentors, of the joint assignment (`joint_freq`) over the entries
    whose expected count `N min(w, 1 - w)` in the `N` draws is at least `MIN_EXPECTED_COUNT`
    (the others are rare events: one draw of an action with `w = 1e-5` is 7 "MCSE" from it,
    so their MCSE is no normal error bar; their draws are counted).

    Args:
      result: `NutsResult` on the states `S'`.
      exact: `closed_form` at those states (`mean`, `var`, the `SummandMoments` fields and
        `varying` `[S', A, T]`, `weights [J, S', A']`, `joint [S', A', A']` for two mentors,
        the same with a `_none` suffix `[J, S', T]` with ⊥).

    Returns:
      `(largest, signed, rare)`: dicts quantity -> `[S']` largest |error| per state (0
      without entries) and -> 1-D signed errors of the compared entries; `rare`: the rare
      entries' number, draws of them and expected draws (over `freq` and `joint_freq`).
    """
    compared = metrics.entry_errors(result, exact)  # quantity -> (errors, compared), states first
    indicators, pairs = metrics.frequency_indicators(
        result.mentor_action, exact["weights"].shape[-1]
    )
    probabilities = {"freq": (indicators, exact["weights"], 1)}
    if pairs is not None:  # two mentors
        probabilities["joint_freq"] = (pairs, exact["joint"], 0)
    num_draws = result.mentor_action.shape[0] * result.mentor_action.shape[1]
    rare_summary = dict(num_entries=0, draws=0, expected_draws=0.0)
    for q, (indicators, p, state_axis) in probabilities.items():
        rare = num_draws * np.minimum(p, 1 - p) < MIN_EXPECTED_COUNT
        errors = metrics.mcse_errors(indicators, p, "freq")
        compared[q] = (np.moveaxis(errors, state_axis, 0), np.moveaxis(~rare, state_axis, 0))
        hits = indicators.sum((0, 1))
        rare_summary["num_entries"] += int(rare.sum())
        rare_summary["draws"] += int(np.where(p < 0.5, hits, num_draws - hits)[rare].sum())
        rare_summary["expected_draws"] += float((num_draws * np.minimum(p, 1 - p))[rare].sum())
    num_states = len(result.states)
    largest = {
        q: np.where(mask, np.abs(e), 0.0).reshape(num_states, -1).max(-1)
        for q, (e, mask) in compared.items()
    }
    signed = {q: e[mask] for q, (e, mask) in compared.items()}
    return largest, signed, rare_summary


def state_rhat(result, prior):
    """The largest R-hat per state over its entries of `D` that are not constant: `[S']`."""
    D = result.D  # [C, N, S', A, T]
    varying = metrics.varying(prior)
    rhat = np.zeros(D.shape[2])
    for i in range(D.shape[2]):
        if varying[i].any():
            rhat[i] = np.max(np.asarray(az.rhat(D[:, :, i][:, :, varying[i]])))
    return rhat


def step_problem(history, p, settings):
    """The NUTS check at `history.steps[p]`: `(problem, exact, states, category, at_states)`,
    the counts, the closed form at all states, the states run and every state's category,
    and the closed form NUTS is compared with at those states (at `decided` states the
    moments given the top assignment)."""
    domain = history.domain
    problem = dict(
        prior=domain.prior,
        observer_counts=history.observer_counts[p],
        mentor_counts=history.mentor_counts[p],
    )
    if history.none_prior is not None:
        problem["none_prior"] = history.none_prior
    exact = metrics.closed_form(problem)  # all states: weights [J, S, A'], mean, var [S, A, T], ...
    weights = exact["weights"]
    states, category = choose_states(
        problem["observer_counts"],
        problem["mentor_counts"],
        weights,
        settings.max_states,
        settings.max_observer_only,
        none_of_the_above=history.none_prior is not None,
    )
    # Decided states: the moments given the top assignment, the mode NUTS stays in (the
    # minority's share of the variance grows with the mentor's counts); weights stay exact.
    given_top = metrics.closed_form(problem, given_top=category == "decided")
    per_entry = ("mean", "var", *metrics.MOMENTS, "varying")
    at_states = {q: given_top[q][states] for q in per_entry}
    at_states["weights"] = weights[:, states]
    at_states["joint"] = exact["joint"][states]
    for q in per_entry:
        if f"{q}_none" in given_top:
            at_states[f"{q}_none"] = given_top[f"{q}_none"][:, states]
    return problem, exact, states, category, at_states


def step_tail_errors(key, history, settings, num_replicates):
    """The errors of `num_replicates` independent NUTS runs (the report's chains and draws) of
    the check at the history's last step, pooled over quantities: `[E]`."""
    problem, _, states, _, at_states = step_problem(history, len(history.steps) - 1, settings)
    errors = metrics.replicate_errors(
        key,
        problem,
        lambda result: state_errors(result, at_states)[1],
        num_replicates,
        settings.nuts,
        states=states,
    )
    return np.concatenate(list(errors.values()))


def measure_tail(key, histories, settings):
    """The yardstick under NUTS: `settings.nuts_replicates` independent runs of the check at
    each history's last step (`step_tail_errors`), pooled, and their tail.

    Args:
      key: PRNG key.
      histories: dict label -> `History`.
      settings: `Settings`.

    Returns:
      `(errors [E], tail, record)`: the `validation_metrics.Tail` fitted to them and the
      report's record (`validation_metrics.tail_record`, with the replicates and seconds).
    """
    R = settings.nuts_replicates
    print(f"The yardstick under NUTS: {R} independent runs of each case's last check", flush=True)
    replicates = (
        (
            f"{history.case.label} t={history.steps[-1]}",
            step_tail_errors(jax.random.fold_in(key, d), history, settings, R),
        )
        for d, history in enumerate(histories.values())
    )
    return metrics.measured_tail(replicates, R)


def compare_step(key, history, p, settings, tail):
    """NUTS and the agent's weights against the closed form at `history.steps[p]`, judged
    against the threshold under the measured `tail`."""
    domain, case = history.domain, history.case
    t = int(history.steps[p])
    problem, exact, states, category, at_states = step_problem(history, p, settings)
    weights = exact["weights"]
    num_mentors, num_states = weights.shape[:2]
    print(
        f"[{case.label} t={t}] "
        + ", ".join(f"{c} {np.sum(category == c)}" for c in CATEGORIES)
        + f"; NUTS on {len(states)} states",
        flush=True,
    )
    start = time.perf_counter()
    result = model.run_nuts(key, **problem, states=states, **settings.nuts)
    seconds = time.perf_counter() - start
    errors, signed, rare = state_errors(result, at_states)
    rhat = state_rhat(result, domain.prior[states])
    record = metrics.nuts_record(f"{case.label} t={t}", problem, result, signed, seconds, tail)
    record["rare_frequencies"] = rare
    worst = int(np.argmax(np.max(np.stack(list(errors.values())), 0)))
    print(
        f"  worst at state {states[worst]} ({category[states[worst]]}); "
        f"{rare['num_entries']} rare π_m entries: {rare['draws']} draws, "
        f"{rare['expected_draws']:.1f} expected",
        flush=True,
    )

    # The agent's layout: w [S, A'] for one mentor, the joint [S, A', A'] for two.
    exact_agent = exact["joint"]
    flat_exact = exact_agent.reshape(num_states, -1)
    agent = history.agent_weights[p]
    flat_agent = agent.reshape(num_states, -1)
    _, _, mentor_at = CheckedProblem.from_arrays(**problem).arguments()  # the agent's layout
    mentor_states = np.flatnonzero(problem["mentor_counts"].sum((0, -1)) > 0)
    frequencies = assignment_frequencies(result.mentor_action, weights.shape[-1])
    checked = np.isin(states, mentor_states)  # [S'], the NUTS states with mentor data
    ms = mentor_states
    record.update(
        case=case.label,
        experiment=case.experiment,
        agent=case.agent,
        domain=domain.name,
        step=t,
        states=states.tolist(),
        state_categories=[category[s] for s in states],
        state_errors={k: v.tolist() for k, v in errors.items()},
        state_rhat=rhat.tolist(),
        category_counts={c: int(np.sum(category == c)) for c in CATEGORIES},
        mentor_steps=problem["mentor_counts"][:, states].sum(-1).T.tolist(),  # [S', J]
        exact_weights=weights[:, states].tolist(),  # [J, S', A'] marginals
        nuts_frequencies=frequencies.tolist(),  # [S', K] assignments
        agent_weights=dict(
            **weight_errors(flat_agent, flat_exact, ms),
            max_mean_shift_sd=mean_shift(
                domain.prior[ms],
                problem["observer_counts"][ms],
                mentor_at[..., ms, :],
                agent[ms],
                exact_agent[ms],
            ),
            # On the NUTS states with mentor data: the agent's and NUTS's largest |error|.
            nuts_states_max_abs=_max_abs(flat_agent[states][checked], flat_exact[states][checked]),
            vs_nuts_max_abs=_max_abs(flat_agent[states][checked], frequencies[checked]),
            nuts_vs_exact_max_abs=_max_abs(frequencies[checked], flat_exact[states][checked]),
            exact_path_max_abs=float(np.abs(history.exact_path_weights[p] - exact_agent).max()),
        ),
    )
    if history.none_prior is not None:  # where ⊥ holds the mentor's weight
        record["none_weight"] = dict(
            mean_at_mentor_states=float(weights[0, ms, -1].mean()) if len(ms) else 0.0,
            max_at_checked_states=float(weights[0, states[checked], -1].max(initial=0.0)),
        )
    a = record["agent_weights"]
    print(
        f"  agent's weights at {a['num_states']} mentor states: TV mean "
        f"{a.get('mean_tv', 0):.3f}, max {a.get('max_tv', 0):.3f}; top action wrong at "
        f"{100 * a.get('top_action_differs', 0):.0f}% of {a.get('num_clear', 0)}; "
        f"on the NUTS states max |error| {a['nuts_states_max_abs']:.3f} "
        f"(NUTS: {a['nuts_vs_exact_max_abs']:.3f}); "
        f"exact path vs closed form {a['exact_path_max_abs']:.1e}",
        flush=True,
    )
    scatter = dict(
        exact=flat_exact[ms].ravel(),
        agent=flat_agent[ms].ravel(),
        nuts_exact=flat_exact[states[checked]].ravel(),
        nuts=frequencies[checked].ravel(),
        num_mentors=num_mentors,
    )
    return record, scatter


# ---------------------------------------------------------------------------------------------
# Figure
# ---------------------------------------------------------------------------------------------


def plot_weights(scatters, path):
    """Per case: the agent's weights and the NUTS frequencies against the exact ones (the
    candidates' `w`, or the joint assignments' for two mentors), two cases per row."""
    cases = list(dict.fromkeys(c for c, _ in scatters))
    cols = min(2, len(cases))
    rows = -(-len(cases) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.6 * cols, 4.8 * rows), squeeze=False)
    for ax in axes.flat[len(cases) :]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat[: len(cases)], cases, strict=True):
        two = next(v for k, v in scatters.items() if k[0] == name)["num_mentors"] == 2
        estimator = "exact joint" if two else "Eq. 5, K=10"
        for n, (_, t) in enumerate(k for k in scatters if k[0] == name):
            points = scatters[name, t]
            label = f"agent ({estimator}), t={t}"
            ax.scatter(points["exact"], points["agent"], s=14, alpha=0.6, c=f"C{n}", label=label)
            label = f"NUTS frequency, t={t}"
            ax.scatter(
                points["nuts_exact"], points["nuts"], s=22, marker="x", c=f"C{n}", label=label
            )
        ax.plot([0, 1], [0, 1], "k-", lw=0.6)
        what = "P(assignment | H), joint" if two else "w_s(a) (Eq. 4)"
        ax.set(xlim=(-0.03, 1.03), ylim=(-0.03, 1.03), xlabel=f"exact {what}")
        title = "joint assignment" if two else "mentor-action"
        ax.set_ylabel("estimate")
        ax.set_title(f"{name}\n{title} weights at mentor states", fontsize=10)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    reports.save_figure(fig, path)


# ---------------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------------


def main(args):
    """The report, from its parsed command line (`reports.report_arguments`)."""
    settings = QUICK if args.quick else DEFAULT
    start = time.perf_counter()
    key_runs, key_nuts = jax.random.split(jax.random.key(args.seed))
    key_tail = jax.random.fold_in(key_nuts, 1_000)  # apart from the cases' keys, 0, 1, ...

    runs, histories = {}, {}
    for d, case in enumerate(settings.cases):
        print(f"{case.label}: one run of {max(case.steps)} steps", flush=True)
        run_start = time.perf_counter()
        history = runs[case.label] = make_history(jax.random.fold_in(key_runs, d), case)
        histories[case.label] = dict(
            experiment=case.experiment,
            agent=case.agent,
            num_mentors=int(history.mentor_counts.shape[1]),
            none_of_the_above=history.none_prior is not None,
            steps=list(case.steps),
            total_reward=history.total_reward,
            observer_transitions=[int(c.sum()) for c in history.observer_counts],
            mentor_transitions=[int(c.sum()) for c in history.mentor_counts],
            seconds=time.perf_counter() - run_start,
        )

    tail_errors, tail, tails = measure_tail(key_tail, runs, settings)
    reports.plot_tail(
        tail_errors, tail, args.out / "nuts_tail.png", "The yardstick under NUTS (BEBI histories)"
    )

    records, scatters = [], {}
    for d, history in enumerate(runs.values()):
        for p, t in enumerate(history.case.steps):
            key = jax.random.fold_in(jax.random.fold_in(key_nuts, d), p)
            record, scatter = compare_step(key, history, p, settings, tail)
            records.append(record)
            scatters[(history.case.label, t)] = scatter

    reports.plot_errors(records, args.out / "oracle_errors.png")
    plot_weights(scatters, args.out / "agent_weights.png")
    seconds = time.perf_counter() - start
    report = dict(
        config=reports.report_config(
            args,
            cases={
                c.label: dict(
                    experiment=c.experiment,
                    agent=c.agent,
                    settings=resolve(EXPERIMENTS[c.experiment], c.agent).given,
                    steps=list(c.steps),
                )
                for c in settings.cases
            },
            max_states=settings.max_states,
            max_observer_only=settings.max_observer_only,
            nuts=settings.nuts,
            decided_mass=DECIDED_MASS,
            overlap_counts=OVERLAP_COUNTS,
            threshold_mcse=metrics.MAX_MCSE,
            nuts_replicates=settings.nuts_replicates,
        ),
        histories=histories,
        nuts_tail=tails,
        oracle=records,
        **reports.oracle_verdicts(records, tail),
        agent_max_tv=max(r["agent_weights"].get("max_tv", 0.0) for r in records),
        figures=["oracle_errors.png", "agent_weights.png", "nuts_tail.png"],
        seconds=seconds,
    )
    verdict = reports.verdict_line(report, f"{len(records)} NUTS runs")
    tv = f"the agent's weights up to TV {report['agent_max_tv']:.3f} from exact"
    return reports.finish_report(args.out, report, f"{verdict}; {tv}")


if __name__ == "__main__":
    reports.run_report(
        main, reports.report_arguments(__doc__, "results/on_history", "the small version (tests)")
    )
