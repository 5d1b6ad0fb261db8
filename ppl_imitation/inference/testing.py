"""A test-oracle kit for implementations of the imitation posterior (see docs/testing.md).

Random posterior problems (seeded with `random_problem`, or as `hypothesis` strategies
with `problems`) and checks that compare a function with the exact closed form of
docs/model.md: `check_mentor_weights` (Eq. 4, or the joint weights of several mentors),
`check_posterior_moments` (the Eq. 3 mixture) and `check_transition_draws` (draws, by a
statistical test with a stated false-alarm rate). The expected values (`exact_weights`,
`exact_moments`, re-exported here) are computed in float64 NumPy by `ppl_imitation.inference.exact`,
independently of `ppl_imitation.inference.posterior`. A failed check raises `AssertionError` naming
the problem (index, kind, seed), the entry (state, action, slot) and expected vs got.

Shapes: `S` states, `A` actions, `T` successor slots, `J` mentors, `A'`
candidates for a mentor's action (`A`, or `A + 1` with `⊥` as index `A`). The
functions checked are called as in `ppl_imitation.inference.posterior`. Every check has the same
`joint` keyword: by default (one mentor) `mentor_counts` is `[S, T]`, the default
problems are the one-mentor kinds and a problem with several mentors is a `ValueError`;
with `joint=True` `mentor_counts` is `[J, S, T]` (also for `J = 1`) and the default
problems include the `"mentors"` kind. Weights are `[S, A']` for one mentor,
`[S, A', ..., A']` (one axis per mentor) for `J`.
"""

import itertools
from typing import NamedTuple

import jax
import numpy as np

from ppl_imitation.inference.exact import _alpha, _components, exact_moments, exact_weights
from ppl_imitation.inference.problem import SUM_TOL

__all__ = [
    "KINDS",
    "Problem",
    "check_mentor_weights",
    "check_posterior_moments",
    "check_transition_draws",
    "exact_moments",
    "exact_weights",
    "problem_set",
    "problems",
    "random_problem",
]

KINDS = ("homogeneous", "none", "mentors", "sparse", "extreme")
_ONE_MENTOR_KINDS = tuple(k for k in KINDS if k != "mentors")
MAX_SHOWN = 5  # entries shown in a failure message


class Problem(NamedTuple):
    """One posterior problem; `random_problem(seed, kind)` makes it again."""

    prior: np.ndarray  # [S, A, T] Dirichlet prior, 0 on unsupported slots
    observer_counts: np.ndarray  # [S, A, T]
    mentor_counts: np.ndarray  # [J, S, T], J >= 1
    none_prior: np.ndarray | None  # [S, T] prior of ⊥; None: no ⊥ candidate
    action_prior: np.ndarray | None  # [J, S, A'] P(π_m^j(s) = a); None: uniform
    kind: str
    seed: int


# ---------------------------------------------------------------- problems


def random_problem(seed, kind="homogeneous", *, sizes=None):
    """A random posterior problem of one kind, a pure function of `(seed, kind)`.

    Kinds: `"homogeneous"` (one mentor, observer actions only); `"none"` (with `⊥`,
    whose prior covers every slot some action supports); `"mentors"` (`J` = 2 or 3
    mentors, with `⊥` in half of them); `"sparse"` (unsupported slots, a padding slot,
    a row with one supported slot, concentrations down to 0.01); `"extreme"` (mentor counts
    0 or 10^4 to 10^6 per state, observer counts 0 or about 10^3 per row). Half of the
    problems have a random positive action prior. Sizes: `S` 1-3, `A` 2-4 (2-3 with
    several mentors), `T` 2-5, unless `sizes` fixes them (the rest of the problem is the
    same either way). Every mentor's counts at a state come from one candidate (drawn at
    random), so some candidate supports them, as the closed form requires.

    Args:
      seed: an integer >= 0.
      kind: one of `KINDS`.
      sizes: `(S, A, T)`, or None (random); fixed sizes let a jitted function compile once.

    Returns:
      A `Problem` (float64 arrays).
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
    rng = np.random.default_rng([int(seed), KINDS.index(kind)])
    num_mentors = int(rng.choice([2, 3])) if kind == "mentors" else 1
    shape = (int(rng.integers(1, 4)), int(rng.integers(2, 4 if kind == "mentors" else 5)))
    shape += (int(rng.integers(2, 6)),)
    if sizes is not None:
        if len(sizes) != 3 or not all(isinstance(n, int | np.integer) and n >= 1 for n in sizes):
            raise ValueError(f"sizes: expected (S, A, T), positive integers, got {sizes!r}")
        shape = tuple(int(n) for n in sizes)
    num_states, num_actions, num_slots = shape

    prior = rng.uniform(0.2, 3.0, shape)
    if kind == "sparse":
        prior *= 10 ** rng.uniform(-2, 0, shape[:2] + (1,))
        prior *= rng.random(shape) < 0.6
        prior[rng.integers(num_states), :, rng.integers(num_slots)] = 0.0  # a padding slot
        s, a = rng.integers(num_states), rng.integers(num_actions)
        prior[s, a] = 0.0
        prior[s, a, rng.integers(num_slots)] = 1.0  # a point-mass row
        for s, a in np.argwhere(~(prior > 0).any(-1)):  # every row supports some slot
            prior[s, a, rng.integers(num_slots)] = rng.uniform(0.2, 3.0)
    support = prior > 0

    with_none = kind == "none" or (kind == "mentors" and rng.random() < 0.5)
    none_prior = None
    if with_none:
        none_prior = rng.uniform(0.2, 3.0, (num_states, num_slots)) * support.any(1)
    num_choices = num_actions + with_none

    if kind == "extreme":
        scale = rng.choice([0.0, 1e3], shape[:2] + (1,))
        observer_counts = rng.poisson(scale * rng.dirichlet(np.ones(num_slots), shape[:2]))
        totals = np.where(rng.random(num_states) < 0.25, 0, 10 ** rng.uniform(4, 6, num_states))
        mentor_totals = np.broadcast_to(np.round(totals), (num_mentors, num_states))
    else:
        observer_counts = rng.poisson(2.0, shape)
        mentor_totals = rng.poisson(8.0, (num_mentors, num_states))
    observer_counts = observer_counts * support
    candidate_support = (
        support if none_prior is None else np.concatenate([support, (none_prior > 0)[:, None]], 1)
    )
    mentor_counts = np.zeros((num_mentors, num_states, num_slots))
    for j, s in itertools.product(range(num_mentors), range(num_states)):
        slots = candidate_support[s, rng.integers(num_choices)]
        theta = rng.dirichlet(np.ones(slots.sum()))
        mentor_counts[j, s, slots] = rng.multinomial(int(mentor_totals[j, s]), theta)

    action_prior = None
    if rng.random() < 0.5:
        action_prior = rng.dirichlet(np.full(num_choices, 2.0), (num_mentors, num_states))
    return Problem(
        prior,
        observer_counts.astype(float),
        mentor_counts,
        none_prior,
        action_prior,
        kind,
        int(seed),
    )


def problem_set(num=20, *, kinds=KINDS, seed=0, sizes=None):
    """`num` problems, `random_problem(seed + i, kinds[i % len(kinds)], sizes=sizes)`."""
    return [random_problem(seed + i, kinds[i % len(kinds)], sizes=sizes) for i in range(num)]


def problems(kinds=KINDS, *, sizes=None):
    """A `hypothesis` strategy of `random_problem(seed, kind, sizes=sizes)`, kind in kinds.

    Needs the `testing` extra (`pip install 'ppl-imitation[testing]'`). Hypothesis shrinks
    the seed and the kind (towards the first of `kinds`), not the arrays.
    """
    try:
        from hypothesis import strategies
    except ImportError:
        raise ImportError(
            "ppl_imitation.testing.problems needs hypothesis: pip install 'ppl-imitation[testing]'"
        ) from None
    unknown = set(kinds) - set(KINDS)
    if not kinds or unknown:
        raise ValueError(f"kinds: expected a non-empty subset of {KINDS}, got {kinds!r}")
    return strategies.builds(
        random_problem,
        strategies.integers(0, 2**32 - 1),
        strategies.sampled_from(kinds),
        sizes=strategies.just(sizes),
    )


# ---------------------------------------------------------------- checks


def check_mentor_weights(fn, problems=None, *, joint=False, rtol=1e-4, atol=1e-5):
    """Checks `fn`'s mentor-action weights against `exact_weights`.

    `fn(prior, observer_counts, mentor_counts, **options)` is called like
    `posterior.mentor_action_posterior` (`joint=False`: one mentor, `mentor_counts
    [S, T]`, returns `[S, A']`) or `posterior.joint_mentor_posterior` (`joint=True`:
    `mentor_counts [J, S, T]`, returns `[S, A', ..., A']`). `options` holds
    `none_prior [S, T]` and `action_prior` (`[S, A']`, or `[J, S, A']` when joint)
    where the problem has them.

    The weights must first be, at every state, finite and non-negative and sum to 1 (to
    `problem.SUM_TOL`) over the candidates; a problem where they are not fails on that alone
    (with the sum found), before any entry is compared.

    Args:
      fn: the function checked.
      problems: `Problem`s; default `problem_set()` of the kinds `joint` takes.
      joint: the calling convention above (the same keyword in every check).
      rtol, atol: an entry passes when `|got - expected| <= atol + rtol |expected|`
        (float32 rounding passes on `problem_set()`: the project's float32 functions stay
        within a fifth of it there; on `"extreme"` problems with mentor counts near 10^5 or
        more, float32 weights can be off by a few 1e-4, which fails it: check those in
        float64, `jax.enable_x64`, as docs/testing.md does).

    Raises:
      AssertionError: naming the problem, the entries (state, candidates), expected vs got.
    """
    name = "check_mentor_weights"
    problems = _problems(problems, joint)
    failures = []
    for index, problem in enumerate(problems):
        options = {}
        if problem.none_prior is not None:
            options["none_prior"] = problem.none_prior
        if problem.action_prior is not None:
            options["action_prior"] = problem.action_prior if joint else problem.action_prior[0]
        got = _call(name, fn, index, problem, *_arguments(problem, joint), **options)
        expected = exact_weights(problem)
        failures += _not_a_distribution(index, problem, got, expected.shape) or _compare(
            index, problem, {"weights": (expected, got)}, rtol, atol
        )
    _report(name, problems, failures)


def check_posterior_moments(fn, problems=None, *, joint=False, rtol=1e-4, atol=1e-9):
    """Checks `fn`'s Eq. 3 mixture moments against `exact_moments`.

    `fn(prior, observer_counts, mentor_counts, weights)` is called like
    `posterior.posterior_moments` with the exact weights (so only the moments are checked)
    and returns `(mean, var)`, each `[S, A, T]`.

    Args:
      fn: the function checked.
      problems: `Problem`s; default `problem_set()` of the kinds `joint` takes.
      joint: as in `check_mentor_weights`: `mentor_counts [S, T]` and weights `[S, A']`
        (one mentor), or `[J, S, T]` and joint weights.
      rtol, atol: an entry passes when `|got - expected| <= atol + rtol |expected|`; the
        small `atol` keeps the variances of large counts (about 10^-7) meaningful.

    Raises:
      AssertionError: naming the problem, the entries (state, action, slot), expected vs got.
    """
    name = "check_posterior_moments"
    problems = _problems(problems, joint)
    failures = []
    for index, problem in enumerate(problems):
        weights = exact_weights(problem)
        got = _call(name, fn, index, problem, *_arguments(problem, joint), weights)
        if not (isinstance(got, tuple | list) and len(got) == 2):
            got = (got, None)  # reported as a wrong shape
        expected = exact_moments(problem, weights)
        pairs = {"mean": (expected[0], got[0]), "var": (expected[1], got[1])}
        failures += _compare(index, problem, pairs, rtol, atol)
    _report(name, problems, failures)


def check_transition_draws(
    sample_fn,
    problems=None,
    *,
    key,
    joint=False,
    num_draws=20_000,
    coupled=True,
    false_alarm_rate=1e-3,
):
    """Checks `sample_fn`'s transition draws against the exact posterior, statistically.

    `sample_fn(key, prior, observer_counts, mentor_counts, weights, num_samples=N)` is
    called like `posterior.sample_dynamics` with the exact weights and a JAX key per problem
    (`fold_in(key, index)`) and returns `[N, S, A, T]` rows.

    Exact checks: the shape, finite entries in `[0, 1]` (to 1e-6), rows summing to 1
    (to 1e-4), 0 on unsupported slots (to 1e-6). Statistical checks, per problem: the sample
    means of `D_t`, of `D_t²` (every state, action, supported slot) and of
    `D^a_t D^b_t` (every state, pair of actions `a < b`, slot) against their exact values
    under the coupled joint (one assignment of the mentors' actions per state) or, with
    `coupled=False`, the factored one (rows independent, each with its Eq. 3 marginal).
    Every statistic lies in `[0, 1]`, so Bernstein's inequality with its exact variance
    `σ²` bounds the chance that its mean over `N` draws is off by `ε` or more by
    `2 exp(-N ε² / (2 σ² + 2 ε / 3))`; `ε` is set so that this is `false_alarm_rate / M`
    for the `M` statistics of all problems together (Bonferroni). So the chance that a
    correct sampler fails is at most `false_alarm_rate`, for any `N` (not only
    asymptotically); `ε` is about `σ sqrt(2 log(2 M / rate) / N)`.

    What it detects: a wrong mean or second moment of any entry (wrong weights, counts in the
    wrong row, a wrong Dirichlet parameter, `⊥` ignored) and a wrong coupling of two rows
    at one state at the same slot (factored draws where the coupled joint is asked for, or
    the reverse), each once the difference exceeds `ε`. What it cannot: dependence between
    states, between different slots of two rows, or between draws (e.g. one draw repeated,
    unless its values happen to be far off), moments of order three and above, and
    differences below `ε` (so `N` sets the power).

    Args:
      sample_fn: the sampler checked.
      problems: `Problem`s; default `problem_set(10)` of the kinds `joint` takes.
      key: JAX PRNG key.
      joint: as in `check_mentor_weights`: `mentor_counts [S, T]` and weights `[S, A']`
        (one mentor), or `[J, S, T]` and joint weights.
      num_draws: `N`.
      coupled: the joint expected: coupled (`posterior.sample_dynamics`'s default) or
        factored.
      false_alarm_rate: the chance, at most, that a correct sampler fails the check.

    Raises:
      AssertionError: naming the problem, the statistic and its entry, expected vs got.
    """
    name = "check_transition_draws"
    if not 0 < false_alarm_rate < 1:
        raise ValueError(f"false_alarm_rate: expected a number in (0, 1), got {false_alarm_rate}")
    if isinstance(num_draws, bool) or not isinstance(num_draws, int) or num_draws < 1:
        raise ValueError(f"num_draws: expected an integer >= 1, got {num_draws!r}")
    problems = _problems(problems, joint, num=10)
    failures, statistics = [], []
    for index, problem in enumerate(problems):
        weights = exact_weights(problem)
        draws = _call(
            name,
            sample_fn,
            index,
            problem,
            jax.random.fold_in(key, index),
            *_arguments(problem, joint),
            weights,
            num_samples=num_draws,
        )
        draws = np.asarray(draws, float)
        problem_failures = _check_rows(index, problem, draws, num_draws)
        failures += problem_failures
        if not problem_failures:
            statistics += _draw_statistics(index, problem, weights, draws, coupled)
    num_statistics = sum(len(s.expected) for s in statistics)
    log_term = np.log(2 * max(num_statistics, 1) / false_alarm_rate)
    for s in statistics:
        bound = log_term / (3 * num_draws)
        bound += np.sqrt(bound**2 + 2 * s.variance * log_term / num_draws)
        off = np.abs(s.got - s.expected) > bound
        for entry in np.argwhere(off):
            i = tuple(entry)
            se = np.sqrt(s.variance[i] / num_draws)
            error = abs(s.got[i] - s.expected[i])
            z = f"{error / se:.1f} standard errors; " if se > 0 else ""
            failures.append(
                _Failure(
                    s.index,
                    error / bound[i],
                    error,
                    f"mean of {s.label(i)} over {num_draws} draws: expected "
                    f"{s.expected[i]:.6g}, got {s.got[i]:.6g} ({z}alarm beyond ±{bound[i]:.3g}, "
                    f"false-alarm rate {false_alarm_rate:g} over {num_statistics} statistics)",
                )
            )
    joint = "coupled" if coupled else "factored"
    _report(f"{name} ({joint} joint)", problems, failures)


class _Failure(NamedTuple):
    problem: int  # index into the problems
    badness: float  # |got - expected| / tolerance (entries are shown worst first); inf: no value
    error: float  # |got - expected|; nan where there is no one value (a wrong shape, a sum)
    line: str


class _Statistic(NamedTuple):
    index: int
    expected: np.ndarray
    variance: np.ndarray  # of one draw's value
    got: np.ndarray  # mean over the draws
    label: object  # entry index -> text


def _problems(problems, joint, num=20):
    """The problems of a check: `problems`, or `problem_set(num)` of the kinds `joint`
    takes (one mentor unless `joint`)."""
    if problems is None:
        return problem_set(num, kinds=KINDS if joint else _ONE_MENTOR_KINDS)
    problems = list(problems)
    if not problems or not all(isinstance(p, Problem) for p in problems):
        raise ValueError("problems: expected a non-empty sequence of testing.Problem")
    for index, problem in enumerate(problems):
        if not joint and len(problem.mentor_counts) > 1:
            raise ValueError(
                f"problems: problem {index} ({_describe(problem)}) has several mentors; "
                "pass joint=True to call the function with mentor_counts [J, S, T]"
            )
    return problems


def _arguments(problem, joint):
    """`prior, observer_counts, mentor_counts` (`[J, S, T]` if `joint`, else `[S, T]`),
    float64 NumPy."""
    mentor_counts = problem.mentor_counts if joint else problem.mentor_counts[0]
    return problem.prior, problem.observer_counts, mentor_counts


def _describe(problem):
    (num_mentors, num_states, num_slots), num_actions = (
        problem.mentor_counts.shape,
        problem.prior.shape[1],
    )
    parts = [
        f"kind={problem.kind!r}, seed={problem.seed}",
        f"S={num_states}, A={num_actions}, T={num_slots}, J={num_mentors}",
    ]
    if problem.none_prior is not None:
        parts.append("with ⊥")
    if problem.action_prior is not None:
        parts.append("with an action prior")
    return "; ".join(parts)


def _call(name, fn, index, problem, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except Exception as error:
        raise AssertionError(
            f"{name}: problem {index} ({_describe(problem)}): "
            f"{getattr(fn, '__name__', 'the function')} raised {type(error).__name__}: {error}\n"
            + _remake(problem)
        ) from error


def _entry(problem, name, index):
    """`weights[state 0, action 2]` etc.: the entry of an output array in words."""
    num_actions = problem.prior.shape[1]
    if name == "weights":
        actions = ", ".join("⊥" if a == num_actions else str(a) for a in index[1:])
        what = "action" if len(index) == 2 else "mentor actions"
        return f"weights[state {index[0]}, {what} {actions}]"
    return f"{name}[state {index[0]}, action {index[1]}, slot {index[2]}]"


def _compare(index, problem, pairs, rtol, atol):
    """Failures of `got` against `expected` for every `name: (expected, got)`."""
    failures = []
    for name, (expected, got) in pairs.items():
        got = None if got is None else np.asarray(got, float)
        if got is None or got.shape != expected.shape:
            shape = None if got is None else got.shape
            line = f"{name}: expected shape {expected.shape}, got {shape}"
            failures.append(_Failure(index, np.inf, np.nan, line))
            continue
        tolerance = atol + rtol * np.abs(expected)
        with np.errstate(invalid="ignore"):
            error = np.abs(got - expected)
        badness = np.where(np.isnan(error), np.inf, error / tolerance)
        for entry in np.argwhere(badness > 1):
            i = tuple(entry)
            failures.append(
                _Failure(
                    index,
                    badness[i],
                    error[i],
                    f"{_entry(problem, name, i)}: expected {expected[i]:.6g}, got {got[i]:.6g} "
                    f"(off by {error[i]:.2g} > tolerance {tolerance[i]:.2g})",
                )
            )
    return failures


def _not_a_distribution(index, problem, weights, shape):
    """`[failure]` if `weights` of `shape` are not, at some state, finite, non-negative
    and summing to 1 over the candidates (to `SUM_TOL`); `[]` otherwise (also for another
    shape, which `_compare` reports)."""
    weights = np.asarray(weights, float)
    if weights.shape != shape:
        return []
    flat = weights.reshape(len(weights), -1)
    bad_entries = ~(np.isfinite(flat) & (flat >= 0))
    with np.errstate(invalid="ignore"):
        sums = flat.sum(-1)
    bad = bad_entries.any(-1) | ~(np.abs(sums - 1) <= SUM_TOL)
    if not bad.any():
        return []
    s = int(np.argmax(bad))
    line = (
        "weights: expected finite, non-negative entries summing to 1 over the candidates at "
        f"every state (to {SUM_TOL:g}); {np.count_nonzero(bad)} of {len(bad)} states are not, "
        f"first state {s}: they sum to {sums[s]:.6g}"
    )
    if bad_entries[s].any():
        i = (s, *np.unravel_index(np.argmax(bad_entries[s]), weights.shape[1:]))
        line += f", with {_entry(problem, 'weights', i)} = {weights[i]:.6g}"
    return [_Failure(index, np.inf, np.nan, line)]


def _check_rows(index, problem, draws, num_draws):
    """Failures of the exact properties of the draws (shape, range, support, row sums)."""
    expected_shape = (num_draws,) + problem.prior.shape
    if draws.shape != expected_shape:
        line = f"draws: expected shape {expected_shape}, got {draws.shape}"
        return [_Failure(index, np.inf, np.nan, line)]
    row_sums = np.broadcast_to(draws.sum(-1, keepdims=True), draws.shape)
    tests = [
        ("entries finite and in [0, 1]", draws, ~(np.abs(draws - 0.5) <= 0.5 + 1e-6)),
        ("0 on unsupported slots", draws, (np.abs(draws) > 1e-6) & (_alpha(problem) <= 0)),
        ("rows summing to 1", row_sums, ~(np.abs(row_sums - 1) <= 1e-4)),
    ]
    failures = []
    for what, values, bad in tests:
        if np.any(bad):
            n, s, a, t = np.argwhere(bad)[0]
            where = f"state {s}, action {a}" + (f", slot {t}" if values is draws else "")
            line = (
                f"draws: expected {what}; draw {n} at {where} is {values[n, s, a, t]:.6g} "
                f"({np.count_nonzero(np.any(bad, 0))} entries fail in some draw)"
            )
            failures.append(_Failure(index, np.inf, np.nan, line))
    return failures


def _draw_statistics(index, problem, weights, draws, coupled):
    """The statistics of `check_transition_draws` with their exact means and variances."""
    p, raw = _components(problem, weights, orders=4)  # p [S, K], raw [4, S, K, A, T]
    mixed = np.einsum("sk,rskat->rsat", p, raw)  # E[D^r] under the mixture, [4, S, A, T]
    supported = _alpha(problem) > 0
    pairs = np.array(list(itertools.combinations(range(problem.prior.shape[1]), 2)))
    statistics = []

    def add(expected, second, got, keep, label):
        statistics.append(
            _Statistic(
                index,
                expected[keep],
                np.maximum(second - expected**2, 0)[keep],
                got[keep],
                lambda i: label(tuple(np.argwhere(keep)[i[0]])),
            )
        )

    entry = "D[state {}, action {}, slot {}]"
    add(mixed[0], mixed[1], draws.mean(0), supported, lambda i: entry.format(*i))
    add(mixed[1], mixed[3], (draws**2).mean(0), supported, lambda i: entry.format(*i) + "²")
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]  # [P]
        if coupled:
            mean = np.einsum("skpt,skpt,sk->spt", raw[0][:, :, a], raw[0][:, :, b], p)
            second = np.einsum("skpt,skpt,sk->spt", raw[1][:, :, a], raw[1][:, :, b], p)
        else:
            mean = mixed[0][:, a] * mixed[0][:, b]
            second = mixed[1][:, a] * mixed[1][:, b]
        got = (draws[:, :, a] * draws[:, :, b]).mean(0)
        keep = supported[:, a] & supported[:, b]
        add(
            mean,
            second,
            got,
            keep,
            lambda i: (
                f"D[state {i[0]}, action {a[i[1]]}, slot {i[2]}]·"
                f"D[state {i[0]}, action {b[i[1]]}, slot {i[2]}]"
            ),
        )
    return statistics


def _report(name, problems, failures):
    """Raises `AssertionError` on the problem with the worst failure, if any."""
    if not failures:
        return
    failed = {f.problem for f in failures}
    worst = max(failures, key=lambda f: f.badness).problem
    problem = problems[worst]
    mine = sorted((f for f in failures if f.problem == worst), key=lambda f: -f.badness)
    summary = "1 failure"
    if len(mine) > 1:
        errors = [f.error for f in mine if np.isfinite(f.error)]
        largest = f", the largest absolute error {max(errors):.2g}" if errors else ""
        summary = f"{len(mine)} entries off{largest}; worst first by |got - expected| / tolerance"
    lines = [
        f"{name}: {len(failed)} of {len(problems)} problems fail; problem {worst} "
        f"({_describe(problem)}), {summary}:",
        *(f"  {f.line}" for f in mine[:MAX_SHOWN]),
    ]
    if len(mine) > MAX_SHOWN:
        lines.append(f"  ... and {len(mine) - MAX_SHOWN} more")
    lines.append(_remake(problem))
    raise AssertionError("\n".join(lines))


def _remake(problem):
    return (
        f"make it again: ppl_imitation.testing.random_problem({problem.seed}, "
        f"kind={problem.kind!r}, sizes={problem.prior.shape})"
    )
