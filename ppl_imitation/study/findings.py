"""The paper's findings per experiment, as data and as tests of a results dataset.

Each `Finding` names one claim the paper makes about an experiment (`docs/protocol.md` §4.7)
and the comparisons it rests on. A comparison tests one measure of the rewards (`results`
dataset, `reward [agent, run, step]`; every agent has the same run keys, so runs pair up):

* `"total"`: the total reward of a run over the horizon (the area under its curve);
* `"early"`: the total reward over the first quarter of the horizon (`EARLY`);
* `"final"`: the reward over the last window (`windowed` at the last step);
* `"early window"`: the reward over the window that ends where "early" ends.

Its `b` is an agent of the results, or `EPSILON_ORACLE`: the Oracle acting ε-greedily at the
ε of `a` (ε = 0 for an agent that is not ε-greedy), the baseline that carries the learner's
own exploration. Per run it is the Oracle's paired run less the exact expected cost of
exploring at ε (`agents.oracle.oracle_rewards` at ε and at 0); without the Oracle's runs, the
exact expected value. Each test is the claim that one or two per-run quantities `x` have a
positive mean (`m` the margin):

* `BEATS`: `a > b`, `x = a − b`;
* `AT_LEAST` (non-inferiority): `a ≥ (1 − m) b`, `x = a − (1 − m) b`, per paired run;
* `REACHES` (equivalence, two one-sided tests): `(1 − m) b ≤ a ≤ (1 + m) b`, the two
  quantities `a − (1 − m) b` and `(1 + m) b − a`;
* `MISSES`: `a < (1 − m) b`, `x = (1 − m) b − a` ("misses the optimum by more than m").

A finding claims that all its quantities (`k` in all) are positive. With `t = mean / SE` of
each over `n` paired runs and Student's t with `n − 1` degrees of freedom, it

* agrees when every quantity is positive at one-sided level `LEVEL / 2` (an
  intersection-union test: its chance of agreeing falsely is at most `LEVEL / 2`);
* differs when any quantity is negative at one-sided level `LEVEL / (2k)` (Bonferroni, which
  is Holm's rule for "any": its chance of differing falsely is at most `LEVEL / 2` too);
* cannot tell otherwise.

For one quantity that is the two-sided 5% test of its mean. The verdict's `p` is its two-sided
p-value (`2 ×` the smaller of the agreeing and the differing one, at most 1), and its
statistic that of the quantity that decides (the one that differs most surely, else the
weakest). `holm` corrects the verdicts of one table for their number: each keeps its verdict
only if Holm's step-down rule at `LEVEL` rejects it among the table's `p`, else it cannot
tell. A paper finding whose agents are not all in the results cannot tell; a finding beyond
the paper is only judged on results that hold its agents.

The sensitivity table, which judges every finding again under each setting, is
`sensitivity`'s.
"""

import csv
import functools
import io
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.stats
import xarray as xr

AGREES, DIFFERS, CANNOT_TELL = "agrees", "differs", "cannot tell"
MEASURES = ("total", "early", "final", "early window")
EARLY = 0.25  # "early": the first quarter of the horizon (reconstructed)
LEVEL = 0.05  # two-sided level of every verdict, and the family-wise level of `holm`
MARGIN = 0.1  # "about as well as" / "reaches" / "misses": within or beyond 10% (reconstructed)
BEATS, AT_LEAST, REACHES, MISSES = "beats", "at least", "reaches", "misses"
EPSILON_ORACLE = "Oracle at ε"  # a comparison's `b`: the exact ε-greedy Oracle


class Comparison(NamedTuple):
    """The claim `test` of `a` against `b` (an agent or `EPSILON_ORACLE`) on `measure`, with
    `margin` for `AT_LEAST`, `REACHES` and `MISSES`, and `early` the fraction of the horizon
    that "early" and "early window" end at (see the module docstring)."""

    a: str
    b: str
    measure: str
    test: str = BEATS
    margin: float = 0.0
    early: float = EARLY


class Finding(NamedTuple):
    """One claim of the paper about one experiment, and the comparisons it rests on."""

    experiment: str
    name: str
    claim: str
    comparisons: tuple[Comparison, ...]
    paper: bool = True  # a claim of the paper (else a question beyond it, judged when run)

    @property
    def agents(self) -> set[str]:
        """The agents its comparisons name (not `EPSILON_ORACLE`)."""
        return {x for c in self.comparisons for x in (c.a, c.b)} - {EPSILON_ORACLE}

    def verdict(self, ds: xr.Dataset) -> "Verdict":
        """The verdict on the results dataset `ds` (`evaluate`)."""
        return evaluate(ds, self)


class Verdict(NamedTuple):
    """The verdict of a finding on one results dataset, and the statistic it rests on."""

    experiment: str
    finding: str
    claim: str
    verdict: str  # AGREES, DIFFERS or CANNOT_TELL
    statistic: str  # e.g. "BEBI − EGBI total: +12.3 ± 2.1 (SE, 50 paired runs)"
    mean: float  # the deciding quantity's paired mean (NaN without one)
    se: float  # its standard error
    runs: int
    p: float = float("nan")  # two-sided p-value of the verdict (NaN without one)
    holm: str = ""  # the verdict after `holm` over its table ("" before)
    index: int = -1  # the deciding quantity's place in `quantities` (-1 without one)


def _measure(reward: np.ndarray, window: np.ndarray, what: str, early: float) -> np.ndarray:
    """`what` of rewards `[runs, steps]` with their windowed sums `[runs, steps]`."""
    steps = reward.shape[-1]
    quarter = max(1, round(steps * early))
    if what == "total":
        return reward.sum(-1)
    if what == "early":
        return reward[:, :quarter].sum(-1)
    if what == "final":
        return window[:, -1]
    if what == "early window":
        return window[:, quarter - 1]
    raise ValueError(f"measure: expected one of {', '.join(MEASURES)}, got {what!r}")


def measure(ds: xr.Dataset, agent: str, what: str, early: float = EARLY) -> np.ndarray:
    """One measure of `agent`'s runs: `[runs]` (see the module docstring; "early" and
    "quarter" end at the fraction `early` of the horizon)."""
    reward = np.asarray(ds["reward"].sel(agent=agent), np.float64)  # [runs, steps]
    window = np.asarray(ds["windowed"].sel(agent=agent), np.float64)
    return _measure(reward, window, what, early)


def agent_epsilon(ds: xr.Dataset, agent: str) -> float:
    """The ε with which `agent` acted in `ds` (its config; 0 for an agent that is not
    ε-greedy). ValueError when an ε-greedy agent's ε is not recorded."""
    from ppl_imitation.learning.agents import EPSILON_GREEDY_AGENTS

    config = json.loads(ds.attrs["config"])
    settings = config.get("agents", {}).get(agent, {})
    if "epsilon" in settings:
        return float(settings["epsilon"])
    registry = config.get("registry_agents", {}).get(agent, agent)
    if registry in EPSILON_GREEDY_AGENTS:
        raise ValueError(f"the results do not record the ε of {agent}")
    return 0.0


@functools.cache
def _oracle_curve(domain: str, params: str, epsilon: float, steps: int) -> np.ndarray:
    from ppl_imitation.learning.agents.oracle import oracle_rewards
    from ppl_imitation.learning.domains import make_domain

    return oracle_rewards(make_domain(domain, **json.loads(params)), epsilon, steps)


def epsilon_oracle(
    ds: xr.Dataset, agent: str, what: str, early: float = EARLY
) -> tuple[float, float, float]:
    """The exact expected measure `what` of the Oracle acting ε-greedily at `agent`'s ε
    (`agent_epsilon`) in the learner domain of `ds`, the same of the Oracle itself
    (ε = 0), and that ε."""
    from ppl_imitation.study import results

    config = json.loads(ds.attrs["config"])
    params = config.get("domain_params", {})
    epsilon = agent_epsilon(ds, agent)
    steps, window = int(ds.sizes["step"]), int(ds.attrs["window"])
    values = []
    for e in (epsilon, 0.0):
        curve = _oracle_curve(ds.attrs["domain"], json.dumps(params, sort_keys=True), e, steps)
        values.append(
            float(_measure(curve[None], results.windowed(curve[None], window), what, early)[0])
        )
    return values[0], values[1], epsilon


def _oracle_name(epsilon: float) -> str:
    return f"Oracle(ε={epsilon:g})" if epsilon else "Oracle"


def _quantities(ds: xr.Dataset, c: Comparison) -> list[tuple[np.ndarray, str]]:
    """The per-run quantities `[runs]` whose positive means `c` claims, each with its name.

    `EPSILON_ORACLE` per run: the Oracle's paired run less the exact cost of exploring at ε
    (`epsilon_oracle`'s first value less its second) where the results hold the Oracle, so
    that the comparison stays paired; the exact expected value otherwise."""
    a = measure(ds, c.a, c.measure, c.early)
    if c.b == EPSILON_ORACLE:
        value, greedy, epsilon = epsilon_oracle(ds, c.a, c.measure, c.early)
        present = {str(x) for x in ds["agent"].values}
        oracle = measure(ds, "Oracle", c.measure, c.early) - greedy if "Oracle" in present else 0.0
        b, name = value + oracle + np.zeros_like(a), _oracle_name(epsilon)
    else:
        b, name = measure(ds, c.b, c.measure, c.early), c.b
    low, high = f"{1 - c.margin:.2f} × {name}", f"{1 + c.margin:.2f} × {name}"
    quantities = {
        BEATS: [(a - b, f"{c.a} − {name}")],
        AT_LEAST: [(a - (1 - c.margin) * b, f"{c.a} − {low}")],
        REACHES: [
            (a - (1 - c.margin) * b, f"{c.a} − {low}"),
            ((1 + c.margin) * b - a, f"{high} − {c.a}"),
        ],
        MISSES: [((1 - c.margin) * b - a, f"{low} − {c.a}")],
    }
    if c.test not in quantities:
        raise ValueError(f"comparison: unknown test {c.test!r}")
    return [(x, f"{text} {c.measure}") for x, text in quantities[c.test]]


def quantities(ds: xr.Dataset, finding: Finding) -> list[tuple[np.ndarray, str, Comparison]]:
    """Every per-run quantity `[runs]` whose positive mean `finding` claims, in the order of
    its comparisons, with its name and its comparison."""
    return [(*q, c) for c in finding.comparisons for q in _quantities(ds, c)]


def one_sided(x: np.ndarray) -> tuple[float, float, float, float]:
    """Mean, SE and the one-sided p-values of `mean > 0` and of `mean < 0` (Student's t)."""
    n = x.size  # at least 2 (`evaluate`)
    mean = float(x.mean())
    se = float(x.std(ddof=1) / np.sqrt(n))
    t = mean / se if se > 0 else np.inf if mean > 0 else -np.inf if mean < 0 else 0.0
    return mean, se, float(scipy.stats.t.sf(t, n - 1)), float(scipy.stats.t.cdf(t, n - 1))


def evaluate(ds: xr.Dataset, finding: Finding) -> Verdict:
    """The verdict of `finding` on the results dataset `ds` (see the module docstring)."""
    present = {str(a) for a in ds["agent"].values}
    runs = int(ds.sizes["run"])
    missing = sorted(finding.agents - present)
    if missing:
        text = f"not in the results: {', '.join(missing)}"
        return Verdict(*finding[:3], CANNOT_TELL, text, np.nan, np.nan, runs)
    try:
        listed = quantities(ds, finding)
    except ValueError as error:
        return Verdict(*finding[:3], CANNOT_TELL, str(error), np.nan, np.nan, runs)
    if runs < 2:
        return Verdict(*finding[:3], CANNOT_TELL, "fewer than 2 runs: no SE", np.nan, np.nan, runs)
    tests = [(*one_sided(x), name, c) for x, name, c in listed]
    agree_p = max(t[2] for t in tests)
    differ_p = min(1.0, len(tests) * min(t[3] for t in tests))
    if differ_p < LEVEL / 2:
        verdict, index = DIFFERS, min(range(len(tests)), key=lambda i: tests[i][3])
    else:
        verdict = AGREES if agree_p < LEVEL / 2 else CANNOT_TELL
        index = max(range(len(tests)), key=lambda i: tests[i][2])
    mean, se, _, _, name, c = tests[index]
    text = f"{name}: {mean:+.2f} ± {se:.2f} (SE, {runs} paired runs"
    if c.b == EPSILON_ORACLE:
        value, greedy, epsilon = epsilon_oracle(ds, c.a, c.measure, c.early)
        text += f"; {_oracle_name(epsilon)} {value:.2f} exact"
        text += f", at ε = 0 {greedy:.2f}" if epsilon else ""
        if "Oracle" in present:
            text += f"; the Oracle's runs {measure(ds, 'Oracle', c.measure, c.early).mean():.2f}"
    p = min(1.0, 2 * min(agree_p, differ_p))
    return Verdict(*finding[:3], verdict, text + ")", mean, se, runs, p, index=index)


def holm(verdicts: list[Verdict], level: float = LEVEL) -> list[Verdict]:
    """`verdicts` (one table) with `holm` set: each keeps its verdict where Holm's step-down
    rule at `level` over the table's finite `p` rejects it, else CANNOT_TELL."""
    order = sorted((v.p, i) for i, v in enumerate(verdicts) if np.isfinite(v.p))
    rejected, m = set(), len(order)
    for rank, (p, i) in enumerate(order):
        if p > level / (m - rank):
            break
        rejected.add(i)
    return [
        v._replace(holm=v.verdict if i in rejected else CANNOT_TELL) for i, v in enumerate(verdicts)
    ]


def evaluate_all(ds: xr.Dataset) -> list[Verdict]:
    """The verdicts of every paper finding of `ds`'s experiment (none for other
    experiments), and of its findings beyond the paper whose agents `ds` holds."""
    present = {str(a) for a in ds["agent"].values}
    return [
        evaluate(ds, f)
        for f in FINDINGS.get(ds.attrs["experiment"], ())
        if f.paper or f.agents <= present
    ]


def evaluate_table(datasets: list[xr.Dataset]) -> list[Verdict]:
    """The verdicts of every dataset (`evaluate_all`), in the order of the experiments in
    `experiments.EXPERIMENTS` (whatever the order of `datasets`), with `holm` over them all."""
    from ppl_imitation.study.experiments import EXPERIMENTS

    order = {name: i for i, name in enumerate(EXPERIMENTS)}
    ranked = sorted(datasets, key=lambda ds: order.get(ds.attrs["experiment"], len(order)))
    return holm([v for ds in ranked for v in evaluate_all(ds)])


def format_table(verdicts: list[Verdict]) -> str:
    """A plain-text table: experiment, finding, verdict, the verdict after `holm` (set by
    the caller), statistic."""
    header = ("experiment", "finding", "verdict", "Holm", "statistic")
    rows = [header] + [(v.experiment, v.finding, v.verdict, v.holm, v.statistic) for v in verdicts]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(r[i].ljust(widths[i]) for i in range(4)) + "  " + r[4] for r in rows]
    lines.insert(1, "-" * max(len(line) for line in lines))
    return "\n".join(lines)


FINDINGS_COLUMNS = (
    "experiment",
    "finding",
    "claim",
    "verdict",
    "holm",
    "p",
    "statistic",
    "mean",
    "se",
    "runs",
)


def csv_text(records: list[dict], columns: tuple[str, ...] = FINDINGS_COLUMNS) -> str:
    """`records` (verdicts as `Verdict._asdict()`, or `sensitivity.sensitivity_records`) as CSV with
    `columns`."""
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(columns)
    writer.writerows([record[c] for c in columns] for record in records)
    return text.getvalue()


def write_csv(records: list[dict], path: Path, columns: tuple[str, ...] = FINDINGS_COLUMNS) -> None:
    """Write `csv_text(records, columns)` to `path`, whose folder exists, atomically
    (`outputs.write_files`)."""
    from ppl_imitation.study import outputs

    path = Path(path)
    text = csv_text(records, columns)
    outputs.write_files(path.parent, {path.name: lambda temporary: temporary.write_text(text)})


def _beats(a, others, what):
    return tuple(Comparison(a, b, what) for b in others)


def _against_oracle(agents, what, test):
    return tuple(Comparison(a, EPSILON_ORACLE, what, test, MARGIN) for a in agents)


def _not_separated(agents, what):
    return tuple(
        Comparison(a, b, what, REACHES, MARGIN)
        for i, a in enumerate(agents)
        for b in agents[i + 1 :]
    )


IMITATORS = ("BEBI", "EGBI", "EGNBI")
BAYESIAN_IMITATORS = ("BEBI", "EGBI")
UNASSISTED = ("BE", "EGBS", "EGPS")

_FINDINGS = [
    *(
        finding
        for name in ("loop", "chain")
        for finding in (
            Finding(
                name,
                "imitators as good as the Oracle",
                "The imitators perform about as well as the Oracle: final reward at least 90% "
                "of the Oracle's at the same ε.",
                _against_oracle(IMITATORS, "final", AT_LEAST),
            ),
            Finding(
                name,
                "imitators not separated",
                "The imitators do not separate: each one's total reward within 10% of each "
                "other's.",
                _not_separated(IMITATORS, "total"),
            ),
        )
    ),
    Finding(
        "flagworld",
        "BEBI converges fastest",
        "BEBI converges fastest: more total reward than EGBI and EGNBI.",
        _beats("BEBI", ("EGBI", "EGNBI"), "total"),
    ),
    Finding(
        "flagworld",
        "EGBI second",
        "EGBI converges second: more total reward than EGNBI.",
        _beats("EGBI", ("EGNBI",), "total"),
    ),
    Finding(
        "flagworld",
        "EGNBI ahead early",
        "EGNBI beats the unassisted agents early (first quarter of the horizon).",
        _beats("EGNBI", UNASSISTED, "early"),
    ),
    Finding(
        "flagworld",
        "EGNBI misses the optimum",
        "EGNBI misses the optimum: its final reward more than 10% below the Oracle's at the "
        "same ε.",
        _against_oracle(("EGNBI",), "final", MISSES),
    ),
    Finding(
        "flagworld",
        "BEBI reaches the optimum",
        "BEBI reaches the optimum: its final reward within 10% of the Oracle's.",
        _against_oracle(("BEBI",), "final", REACHES),
    ),
    Finding(
        "flagworld",
        "BE beats EGBS and EGPS",
        "BE beats EGBS and EGPS (total reward).",
        _beats("BE", ("EGBS", "EGPS"), "total"),
    ),
    Finding(
        "flagworld",
        "BE below the Bayesian imitators",
        "BE falls below the Bayesian imitators: BEBI and EGBI more total reward than BE.",
        tuple(Comparison(a, "BE", "total") for a in BAYESIAN_IMITATORS),
    ),
    Finding(
        "flagworld-moved-goal",
        "imitation helps",
        "Imitation still helps the learner reach its own goal: BEBI beats BE and EGBI beats "
        "EGBS (total reward).",
        (Comparison("BEBI", "BE", "total"), Comparison("EGBI", "EGBS", "total")),
    ),
    Finding(
        "tutoring",
        "BEBI and EGBI beat EGNBI",
        "BEBI and EGBI beat EGNBI (total reward).",
        (Comparison("BEBI", "EGNBI", "total"), Comparison("EGBI", "EGNBI", "total")),
    ),
    Finding(
        "tutoring",
        "EGNBI sub-optimal",
        "EGNBI settles on a sub-optimal policy: its final reward more than 10% below the "
        "Oracle's at the same ε.",
        _against_oracle(("EGNBI",), "final", MISSES),
    ),
    Finding(
        "tutoring",
        "BE sub-optimal",
        "BE is sub-optimal too: its final reward more than 10% below the Oracle's.",
        _against_oracle(("BE",), "final", MISSES),
    ),
    Finding(
        "tutoring",
        "BEBI beats BE",
        "Imitation overcomes the misleading prior: BEBI more total reward than BE.",
        (Comparison("BEBI", "BE", "total"),),
    ),
    Finding(
        "tutoring",
        "imitators learn quickly",
        "All imitators learn quickly: by the first quarter of the horizon, reward over the "
        "last window at least 90% of the Oracle's at the same ε.",
        _against_oracle(IMITATORS, "early window", AT_LEAST),
    ),
    Finding(
        "nosouth",
        "imitators ahead early",
        "The imitators are clearly ahead of BE and the unassisted agents early (first "
        "quarter of the horizon).",
        tuple(c for a in IMITATORS for c in _beats(a, UNASSISTED, "early")),
    ),
    Finding(
        "nosouth",
        "BEBI ahead the most",
        "BEBI is the most ahead early: more reward in the first quarter than EGBI and EGNBI.",
        _beats("BEBI", ("EGBI", "EGNBI"), "early"),
    ),
]

# Beyond the paper: the questions of posterior sampling (docs/beyond.md, "Posterior
# sampling"), judged where PSRL and PSBI are run (and under the redraw periods of the
# sensitivity table).
_FINDINGS += [
    finding
    for experiment in ("flagworld", "tutoring")
    for finding in (
        Finding(
            experiment,
            "PSBI beats PSRL",
            "Beyond the paper: imitation helps posterior sampling too (PSBI more total "
            "reward than PSRL).",
            (Comparison("PSBI", "PSRL", "total"),),
            paper=False,
        ),
        Finding(
            experiment,
            "BE beats PSRL",
            "Beyond the paper: Bayesian exploration beats posterior sampling (BE more total "
            "reward than PSRL).",
            (Comparison("BE", "PSRL", "total"),),
            paper=False,
        ),
    )
]

FINDINGS: dict[str, tuple[Finding, ...]] = {}
for _finding in _FINDINGS:
    FINDINGS[_finding.experiment] = FINDINGS.get(_finding.experiment, ()) + (_finding,)
