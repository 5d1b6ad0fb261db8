"""The paper's findings as tests of a results dataset (`ppl_imitation.study.findings`).

On synthetic datasets that a domain could produce (every learner's rewards a fraction, at
most 1, of the exact expected rewards of the Oracle, `agents.oracle.oracle_rewards`, acting
at the learner's ε, plus noise), every finding gives `agrees`, `differs` and `cannot tell`;
the verdict rule on hand-made paired differences, at and beside its thresholds, with mixed
verdicts; the family-wise rule within a finding; Holm's rule over a table. The registry
against docs/protocol.md, the table and the `findings` command are tested in
`tests/study/test_findings_protocol.py`.
"""

import functools
import math

import numpy as np
import pytest
import scipy.stats

from ppl_imitation.learning.agents import EPSILON_GREEDY_AGENTS
from ppl_imitation.learning.agents.oracle import oracle_rewards
from ppl_imitation.learning.domains import make_domain
from ppl_imitation.study import findings, results
from ppl_imitation.study.experiments import EXPERIMENTS

RUNS, STEPS = 20, 400
QUARTER = STEPS // 4
EPSILON = 0.01  # of every ε-greedy agent of the synthetic results
ALL_FINDINGS = [f for group in findings.FINDINGS.values() for f in group]
NOISE = 0.02  # per step


def _epsilon(agent):
    return EPSILON if agent in EPSILON_GREEDY_AGENTS else 0.0


@functools.cache
def _curve(experiment, agent):
    """The exact expected rewards `[STEPS]` of the Oracle at `agent`'s ε."""
    return oracle_rewards(make_domain(EXPERIMENTS[experiment].domain), _epsilon(agent), STEPS)


def _measure(rewards, what):
    """The measure of rewards `[..., STEPS]`, computed here (window 200)."""
    return {
        "total": rewards.sum(-1),
        "early": rewards[..., :QUARTER].sum(-1),
        "final": rewards[..., -200:].sum(-1),
        "early window": rewards[..., :QUARTER].sum(-1),  # the window ending at step 99: 0-99
    }[what]


def _make(experiment, rewards, *, config=None):
    config = config if config is not None else {
        "agents": {a: {"epsilon": EPSILON} for a in rewards if a in EPSILON_GREEDY_AGENTS}
    }  # fmt: skip
    return results.make_dataset(
        rewards, experiment=experiment, domain=EXPERIMENTS[experiment].domain, seed=0,
        config=config,
    )  # fmt: skip


def _agents(finding):
    return sorted(finding.agents)


def _factors(finding, verdict):
    """Each agent's fraction of its reference curve under which `finding` gets `verdict`
    (AGREES or DIFFERS), and whether the reference is its own ε-Oracle's curve (findings
    against `EPSILON_ORACLE`) or the Oracle's (findings among learners)."""
    agree = verdict == findings.AGREES
    tests = {c.test for c in finding.comparisons}
    if all(c.b == findings.EPSILON_ORACLE for c in finding.comparisons):
        inside = {findings.AT_LEAST: 1.0, findings.REACHES: 1.0, findings.MISSES: 0.5}
        outside = {findings.AT_LEAST: 0.5, findings.REACHES: 0.5, findings.MISSES: 1.0}
        (test,) = tests
        return dict.fromkeys(_agents(finding), (inside if agree else outside)[test]), True
    if tests == {findings.REACHES}:  # not separated: all alike, or halving one by one
        agents = list(dict.fromkeys(x for c in finding.comparisons for x in (c.a, c.b)))
        return {a: 0.9 * (1.0 if agree else 0.5**i) for i, a in enumerate(agents)}, False
    assert tests == {findings.BEATS}
    rates = dict.fromkeys(_agents(finding), 1.0)
    for _ in range(len(rates)):  # the chains of wins: at most one pass per agent
        for c in finding.comparisons:
            rates[c.a] = max(rates[c.a], rates[c.b] + 1.0)
    top = max(rates.values())
    if not agree:
        rates = {a: top + 1.0 - r for a, r in rates.items()}
    return {a: r / (top + 1.0) for a, r in rates.items()}, False


def _synthetic(finding, factors, own_curve, seed=0):
    """Results of `finding`'s experiment: each agent `factor x curve + N(0, NOISE)` per step,
    and the Oracle (its curve plus noise)."""
    rng = np.random.default_rng(seed)
    e = finding.experiment
    rewards = {"Oracle": _curve(e, "Oracle") + NOISE * rng.normal(size=(RUNS, STEPS))}
    for a, f in factors.items():
        curve = _curve(e, a) if own_curve else _curve(e, "Oracle")
        rewards[a] = f * curve + NOISE * rng.normal(size=(RUNS, STEPS))
    return _make(e, rewards)


@pytest.mark.parametrize("finding", ALL_FINDINGS, ids=lambda f: f"{f.experiment}: {f.name}")
@pytest.mark.parametrize("expected", [findings.AGREES, findings.DIFFERS])
def test_each_finding_agrees_and_differs(finding, expected):
    factors, own = _factors(finding, expected)
    ds = _synthetic(finding, factors, own)
    for a, f in factors.items():  # a domain could produce it: no learner above its ε-Oracle
        reference = _curve(finding.experiment, a if own else "Oracle")
        for what in findings.MEASURES:
            assert _measure(f * reference, what) <= _measure(_curve(finding.experiment, a), what)
    verdict = finding.verdict(ds)
    assert verdict.verdict == expected, verdict
    assert verdict.runs == RUNS and np.isfinite(verdict.mean) and verdict.se > 0
    assert 0 <= verdict.p < findings.LEVEL


@pytest.mark.parametrize("finding", ALL_FINDINGS, ids=lambda f: f"{f.experiment}: {f.name}")
def test_each_finding_cannot_tell_at_its_threshold(finding):
    """Learners alike (differences exactly 0), or against the Oracle at ε a learner whose
    mean sits exactly on the margin, ± 1 by run: no claimed sign holds."""
    rng = np.random.default_rng(1)
    e = finding.experiment
    offsets = np.where(np.arange(RUNS) % 2, 1.0, -1.0)
    if all(c.b == findings.EPSILON_ORACLE for c in finding.comparisons):
        (what,) = {c.measure for c in finding.comparisons}
        step = -1 if what == "final" else QUARTER - 1  # in every window it counts
        rewards = {}
        for a in _agents(finding):
            rewards[a] = np.tile((1 - findings.MARGIN) * _curve(e, a), (RUNS, 1))
            rewards[a][:, step] += offsets
        ds = _make(e, rewards)  # without the Oracle's runs: the exact value
    elif {c.test for c in finding.comparisons} == {findings.REACHES}:
        first, *others = list(dict.fromkeys(x for c in finding.comparisons for x in (c.a, c.b)))
        same = _curve(e, "Oracle") + NOISE * rng.normal(size=(RUNS, STEPS))
        rewards = {a: same for a in others}
        rewards[first] = (1 - findings.MARGIN) * same
        rewards[first][:, -1] += offsets
        ds = _make(e, rewards)
    else:
        same = _curve(e, "Oracle") + NOISE * rng.normal(size=(RUNS, STEPS))
        ds = _make(e, {a: same for a in _agents(finding)})
    verdict = finding.verdict(ds)
    assert verdict.verdict == findings.CANNOT_TELL, verdict
    assert verdict.p > findings.LEVEL


def _no_statistic(verdict, runs):
    """A verdict without a deciding quantity: cannot tell, no mean, SE, p or index."""
    assert verdict.verdict == findings.CANNOT_TELL and verdict.runs == runs
    assert np.isnan(verdict.mean) and np.isnan(verdict.se) and np.isnan(verdict.p)
    assert verdict.index == -1


def test_missing_agents_and_epsilon_cannot_tell():
    finding = findings.FINDINGS["flagworld"][0]  # BEBI beats EGBI and EGNBI
    ds = _make("flagworld", {"Oracle": np.ones((RUNS, STEPS)), "BEBI": np.ones((RUNS, STEPS))})
    verdict = finding.verdict(ds)
    _no_statistic(verdict, RUNS)
    assert verdict.statistic == "not in the results: EGBI, EGNBI"
    misses = next(f for f in findings.FINDINGS["flagworld"] if f.name == "EGNBI misses the optimum")
    unrecorded = _make("flagworld", {"EGNBI": np.zeros((RUNS, STEPS))}, config={})
    verdict = misses.verdict(unrecorded)
    _no_statistic(verdict, RUNS)
    assert verdict.statistic == "the results do not record the ε of EGNBI"
    one = _make("flagworld", {"EGNBI": np.zeros((1, STEPS))})
    verdict = misses.verdict(one)
    _no_statistic(verdict, 1)
    assert verdict.statistic == "fewer than 2 runs: no SE"
    unknown = findings.Comparison("A", "B", "total", "exceeds")
    verdict = findings.Finding("x", "A exceeds B", "", (unknown,)).verdict(_paired([1.0, 2.0]))
    _no_statistic(verdict, 2)
    assert verdict.statistic == "comparison: unknown test 'exceeds'"


def test_two_runs_are_enough():
    """Two paired runs have an SE (one degree of freedom): t = 10.25 / 0.25 = 41 > 12.71."""
    finding = findings.Finding("x", "A beats B", "", (findings.Comparison("A", "B", "total"),))
    verdict = finding.verdict(_paired([10.0, 10.5]))
    assert verdict.verdict == findings.AGREES and verdict.runs == 2
    assert verdict.statistic == "A − B total: +10.25 ± 0.25 (SE, 2 paired runs)"
    assert verdict.p == pytest.approx(2 * scipy.stats.t.sf(41.0, 1), rel=1e-4)


def _paired(differences, *, agents=("A", "B")):
    """Agents whose total rewards differ from `B`'s 0 by `differences [agents - 1, runs]`."""
    d = np.atleast_2d(np.asarray(differences, float))
    base = np.zeros((d.shape[1], STEPS))
    rewards = {agents[-1]: base}
    for name, row in zip(agents[:-1], d, strict=True):
        rewards[name] = base.copy()
        rewards[name][:, 0] = row  # only the total matters here
    return results.make_dataset(rewards, experiment="x", domain="x", seed=0, config={})


@pytest.mark.parametrize(
    "differences, expected",
    [
        ([1.0, 2.0, 3.0, 4.0], findings.AGREES),  # mean 2.5, SE 0.645: t 3.87 > 3.18
        ([-1.0, -2.0, -3.0, -4.0], findings.DIFFERS),
        ([1.0, -1.0, 3.0, 1.0], findings.CANNOT_TELL),  # mean 1, SE 0.816: t 1.22
        ([2.0, 0.0, 4.0, 2.0], findings.CANNOT_TELL),  # t 2.45: > 1.96, < t(3) 3.18
        ([1.5, 1.5, 1.5, 1.5], findings.AGREES),  # SE 0
        ([0.5, 0.5, 0.5, 0.5], findings.AGREES),  # SE 0, a mean below 1
        ([-1.5, -1.5, -1.5, -1.5], findings.DIFFERS),  # SE 0, below 0
        ([0.0, 0.0, 0.0, 0.0], findings.CANNOT_TELL),  # SE 0, mean 0
    ],
)
def test_verdict_rule_on_paired_differences(differences, expected):
    finding = findings.Finding(
        "x", "A beats B", "A beats B.", (findings.Comparison("A", "B", "total"),)
    )
    verdict = finding.verdict(_paired(differences))
    assert verdict.verdict == expected
    d = np.asarray(differences)
    assert verdict.mean == pytest.approx(d.mean(), abs=1e-5)
    assert verdict.se == pytest.approx(d.std(ddof=1) / 2, abs=1e-5)
    assert "A − B total" in verdict.statistic
    if d.std() > 0:  # the two-sided p-value of Student's t
        t = d.mean() / (d.std(ddof=1) / 2)
        assert verdict.p == pytest.approx(2 * scipy.stats.t.sf(abs(t), 3), rel=1e-4)
    else:  # SE 0: t is ±∞ (p = 0) beside a mean of 0, where t = 0 (p = 1)
        assert verdict.p == (1.0 if d.mean() == 0 else 0.0)


def _sample_with_t(t, n=50, seed=0):
    """`n` paired differences whose t statistic is exactly `t` (mean t, SE 1)."""
    x = np.random.default_rng(seed).normal(size=n)
    x = (x - x.mean()) / (x.std(ddof=1) / np.sqrt(n))
    return x + t


Q1 = scipy.stats.t.ppf(0.975, 49)  # one quantity, two-sided 5%: 2.01
Q3 = scipy.stats.t.ppf(1 - 0.025 / 3, 49)  # any of three, Bonferroni: 2.48


@pytest.mark.parametrize(
    "ts, expected, deciding",
    [
        ((Q1 + 0.05, Q1 + 0.05, Q1 + 0.05), findings.AGREES, None),
        ((Q1 + 0.05, Q1 - 0.05, 5.0), findings.CANNOT_TELL, 1),  # all must agree: not any
        ((5.0, 4.0, Q1 + 0.05), findings.AGREES, 2),  # the weakest decides
        ((5.0, -(Q1 + 0.05), 5.0), findings.CANNOT_TELL, 1),  # one below: not sure among 3
        ((5.0, -(Q3 + 0.05), 5.0), findings.DIFFERS, 1),  # surely below among 3
        ((-(Q3 + 0.05), -(Q3 + 1.0), 5.0), findings.DIFFERS, 1),  # the surest decides
        ((-(Q3 - 0.05), 5.0, 5.0), findings.CANNOT_TELL, 0),
        ((-0.3, -0.3, -0.3), findings.CANNOT_TELL, None),  # p 2 × 0.62 > 1: 1
    ],
)
def test_family_wise_rule_of_several_comparisons(ts, expected, deciding):
    """A finding of three `A_i > B` claims agrees when all agree at 5% each, and differs when
    one is below at 5% / 3 (Bonferroni), symmetric in its error rates; the statistic is the
    deciding one's: the surest below, else the weakest. Its p: twice the smaller of the
    agreeing p (the largest one-sided one) and the differing one (3 × the smallest of the
    other side, at most 1), at most 1."""
    agents = ("A0", "A1", "A2", "B")
    ds = _paired([_sample_with_t(t, seed=i) for i, t in enumerate(ts)], agents=agents)
    finding = findings.Finding(
        "x", "all beat B", "", tuple(findings.Comparison(a, "B", "total") for a in agents[:3])
    )
    verdict = finding.verdict(ds)
    assert verdict.verdict == expected, verdict
    if deciding is not None:
        assert verdict.statistic.startswith(f"A{deciding} − B total")
        assert verdict.mean / verdict.se == pytest.approx(ts[deciding], rel=1e-4)
    agree = max(scipy.stats.t.sf(t, 49) for t in ts)
    differ = min(1.0, 3 * min(scipy.stats.t.cdf(t, 49) for t in ts))
    assert verdict.p == pytest.approx(min(1.0, 2 * min(agree, differ)), rel=1e-4)


def test_non_inferiority_is_paired():
    """`a` at 92% of a `b` that varies a lot from run to run: `a − 0.9 b` is positive in
    every run (agrees), though `a − b` against a bound of 10% of `b`'s mean straddles it."""
    rng = np.random.default_rng(0)
    b = rng.uniform(1.0, 20.0, size=RUNS)
    rewards = {"B": np.zeros((RUNS, STEPS)), "A": np.zeros((RUNS, STEPS))}
    rewards["B"][:, -1] = b
    rewards["A"][:, -1] = 0.92 * b + 0.01 * rng.normal(size=RUNS)
    ds = results.make_dataset(rewards, experiment="x", domain="x", seed=0, config={})
    comparison = findings.Comparison("A", "B", "final", findings.AT_LEAST, 0.1)
    verdict = findings.Finding("x", "A as good as B", "", (comparison,)).verdict(ds)
    assert verdict.verdict == findings.AGREES and "A − 0.90 × B final" in verdict.statistic
    d = rewards["A"][:, -1] - b
    q = scipy.stats.t.ppf(0.975, RUNS - 1)
    assert d.mean() - q * d.std(ddof=1) / np.sqrt(RUNS) < -0.1 * b.mean()  # the unpaired rule


@pytest.mark.parametrize(
    "ratio, expected, side",
    [(1.0, findings.AGREES, None), (1.25, findings.DIFFERS, "1.10 × B − A"),
     (0.75, findings.DIFFERS, "A − 0.90 × B"), (0.9, findings.CANNOT_TELL, None)],
)  # fmt: skip
def test_reaches_is_two_one_sided_tests(ratio, expected, side):
    rng = np.random.default_rng(2)
    b = rng.uniform(5.0, 15.0, size=RUNS)
    rewards = {"B": np.zeros((RUNS, STEPS)), "A": np.zeros((RUNS, STEPS))}
    rewards["B"][:, -1] = b
    rewards["A"][:, -1] = ratio * b + 0.05 * rng.normal(size=RUNS)
    ds = results.make_dataset(rewards, experiment="x", domain="x", seed=0, config={})
    comparison = findings.Comparison("A", "B", "final", findings.REACHES, 0.1)
    verdict = findings.Finding("x", "A reaches B", "", (comparison,)).verdict(ds)
    assert verdict.verdict == expected, verdict
    if side:
        assert verdict.statistic.startswith(side)


def test_the_epsilon_oracle_is_the_oracles_paired_run_less_the_exact_exploration_cost():
    """EGNBI at ε = 0.01 against the Oracle at ε: per run `0.9 (O + B_ε − B_0) − a`, with
    `B_ε`, `B_0` the exact final windows (here from `oracle_rewards`)."""
    rng = np.random.default_rng(3)
    oracle = _curve("flagworld", "Oracle") + rng.normal(size=(RUNS, STEPS))
    egnbi = 0.8 * _curve("flagworld", "EGNBI") + rng.normal(size=(RUNS, STEPS))
    ds = _make("flagworld", {"Oracle": oracle, "EGNBI": egnbi})
    finding = next(
        f for f in findings.FINDINGS["flagworld"] if f.name == "EGNBI misses the optimum"
    )
    verdict = finding.verdict(ds)
    exact_e, exact_0 = (_measure(_curve("flagworld", a), "final") for a in ("EGNBI", "Oracle"))
    stored = {a: ds["reward"].sel(agent=a).values.astype(float) for a in ("Oracle", "EGNBI")}
    x = 0.9 * (_measure(stored["Oracle"], "final") + exact_e - exact_0)
    x -= _measure(stored["EGNBI"], "final")
    assert verdict.mean == pytest.approx(x.mean(), abs=1e-4)
    assert verdict.se == pytest.approx(x.std(ddof=1) / np.sqrt(RUNS), rel=1e-4)
    assert f"Oracle(ε=0.01) {exact_e:.2f} exact, at ε = 0 {exact_0:.2f}" in verdict.statistic
    alone = finding.verdict(ds.sel(agent=["EGNBI"]))  # without the Oracle: the exact value
    y = 0.9 * exact_e - _measure(stored["EGNBI"], "final")
    assert alone.mean == pytest.approx(y.mean(), abs=1e-4)


def test_holm_over_a_table():
    """Holm at 5% over p = .01, .04, .03, .005 and one without a p: .005 ≤ .05/4 and
    .01 ≤ .05/3 are kept; .03 > .05/2 stops it, so .03 and .04 cannot tell."""
    ps = [0.01, 0.04, 0.03, 0.005, float("nan")]
    verdicts = [
        findings.Verdict("x", str(i), "", findings.AGREES if i % 2 else findings.DIFFERS, "",
                         0.0, 1.0, 50, p)
        for i, p in enumerate(ps)
    ]  # fmt: skip
    verdicts[-1] = verdicts[-1]._replace(verdict=findings.CANNOT_TELL)
    corrected = findings.holm(verdicts)
    assert [v.holm for v in corrected] == [
        findings.DIFFERS, findings.CANNOT_TELL, findings.CANNOT_TELL, findings.AGREES,
        findings.CANNOT_TELL,
    ]  # fmt: skip
    assert [v.verdict for v in corrected] == [v.verdict for v in verdicts]


def _mean_se(x):
    return x.mean(), x.std(ddof=1) / np.sqrt(x.size)


def _stored(ds, agent):
    """`agent`'s rewards `[runs, STEPS]` as the results store them (float32), in float64."""
    return ds["reward"].sel(agent=agent).values.astype(np.float64)


def test_the_oracle_at_epsilon_0_in_the_statistic():
    """BE is not ε-greedy: its baseline is the plain "Oracle", its exact value alone (no "at
    ε = 0" beside it); with the Oracle's runs, per run the Oracle's own final window."""
    rng = np.random.default_rng(5)
    be = 0.5 * _curve("tutoring", "BE") + NOISE * rng.normal(size=(RUNS, STEPS))
    oracle = _curve("tutoring", "Oracle") + NOISE * rng.normal(size=(RUNS, STEPS))
    finding = next(f for f in findings.FINDINGS["tutoring"] if f.name == "BE sub-optimal")
    exact = _measure(_curve("tutoring", "Oracle"), "final")
    alone = _make("tutoring", {"BE": be})
    ((x, name, comparison),) = findings.quantities(alone, finding)
    assert name == "0.90 × Oracle − BE final" and comparison == finding.comparisons[0]
    assert x.dtype == np.float64 and x.shape == (RUNS,)
    expected = 0.9 * exact - _measure(_stored(alone, "BE"), "final")
    np.testing.assert_allclose(x, expected, rtol=1e-6)
    mean, se = _mean_se(expected)
    verdict = finding.verdict(alone)
    assert verdict.verdict == findings.AGREES
    assert verdict.statistic == (
        f"0.90 × Oracle − BE final: {mean:+.2f} ± {se:.2f} (SE, {RUNS} paired runs; "
        f"Oracle {exact:.2f} exact)"
    )
    paired = _make("tutoring", {"Oracle": oracle, "BE": be})
    runs = _measure(_stored(paired, "Oracle"), "final")
    mean, se = _mean_se(0.9 * runs - _measure(_stored(paired, "BE"), "final"))
    assert finding.verdict(paired).statistic == (
        f"0.90 × Oracle − BE final: {mean:+.2f} ± {se:.2f} (SE, {RUNS} paired runs; "
        f"Oracle {exact:.2f} exact; the Oracle's runs {runs.mean():.2f})"
    )


def test_where_early_ends_reaches_every_measure():
    """A comparison's `early` moves "early" and "early window" on both sides: between agents,
    and for the Oracle at ε (its exact values and the Oracle's paired runs)."""
    rng = np.random.default_rng(6)
    a, b = np.zeros((RUNS, STEPS)), np.zeros((RUNS, STEPS))
    a[:, 30] = 1.0 + 0.1 * rng.normal(size=RUNS)  # in the first tenth (steps 0-39)
    a[:, 60], b[:, 60] = 5.0, 7.0  # in the first quarter only
    ds = results.make_dataset({"A": a, "B": b}, experiment="x", domain="x", seed=0, config={})
    early = findings.Comparison("A", "B", "early", early=0.1)
    verdict = findings.Finding("x", "A ahead early", "", (early,)).verdict(ds)
    assert verdict.verdict == findings.AGREES
    assert verdict.mean == pytest.approx(_stored(ds, "A")[:, 30].mean(), rel=1e-6)
    # EGBI against the Oracle at its ε over the window that ends at half the horizon
    # (steps 0-199, where the default quarter's holds steps 0-99).
    egbi = 0.95 * _curve("tutoring", "EGBI") + NOISE * rng.normal(size=(RUNS, STEPS))
    oracle = _curve("tutoring", "Oracle") + NOISE * rng.normal(size=(RUNS, STEPS))
    ds = _make("tutoring", {"Oracle": oracle, "EGBI": egbi})
    c = findings.Comparison(
        "EGBI", findings.EPSILON_ORACLE, "early window", findings.AT_LEAST, 0.1, early=0.5
    )
    verdict = findings.Finding("tutoring", "EGBI learns quickly", "", (c,)).verdict(ds)
    exact_e, exact_0 = (_curve("tutoring", x)[:200].sum() for x in ("EGBI", "Oracle"))
    runs = _stored(ds, "Oracle")[:, :200].sum(-1)
    mean, se = _mean_se(_stored(ds, "EGBI")[:, :200].sum(-1) - 0.9 * (runs + exact_e - exact_0))
    assert verdict.verdict == findings.AGREES
    assert verdict.mean == pytest.approx(mean, abs=1e-4)
    assert verdict.se == pytest.approx(se, rel=1e-4)
    assert verdict.statistic == (
        f"EGBI − 0.90 × Oracle(ε=0.01) early window: {mean:+.2f} ± {se:.2f} (SE, {RUNS} paired "
        f"runs; Oracle(ε=0.01) {exact_e:.2f} exact, at ε = 0 {exact_0:.2f}; the Oracle's runs "
        f"{runs.mean():.2f})"
    )


def test_agent_epsilon_from_the_config():
    """The ε an agent's config records; else 0 for an agent that is not ε-greedy, and an error
    for one that is, also where its label is a variant of an ε-greedy registry agent."""
    config = {
        "agents": {"EGBI": {"epsilon": 0.05}, "EGBS-slow": {}, "BE": {}},
        "registry_agents": {"EGBS-slow": "EGBS", "BE": "BE"},
    }
    rewards = {a: np.zeros((2, STEPS)) for a in ("EGBI", "EGBS-slow", "BE", "BEBI-M5")}
    ds = results.make_dataset(rewards, experiment="x", domain="x", seed=0, config=config)
    assert findings.agent_epsilon(ds, "EGBI") == 0.05
    assert findings.agent_epsilon(ds, "BE") == 0.0
    assert findings.agent_epsilon(ds, "BEBI-M5") == 0.0  # not in the config: its own name
    with pytest.raises(ValueError, match="the results do not record the ε of EGBS-slow"):
        findings.agent_epsilon(ds, "EGBS-slow")


def test_epsilon_oracle_of_the_learners_own_domain_and_window():
    """The exact Oracle at each agent's ε in the learner domain with the experiment's domain
    parameters, over the results' own window."""
    config = {
        "agents": {"EGBI": {"epsilon": 0.1}, "EGBS": {"epsilon": 0.01}},
        "domain_params": {"slip": 0.1},
    }
    rewards = {a: np.zeros((2, STEPS)) for a in ("EGBI", "EGBS")}
    ds = results.make_dataset(rewards, experiment="chain", domain="chain", seed=0, config=config)
    for agent, slip, epsilon in (("EGBI", 0.1, 0.1), ("EGBS", 0.1, 0.01)):
        curves = [oracle_rewards(make_domain("chain", slip=slip), e, STEPS) for e in (epsilon, 0)]
        value, greedy, e = findings.epsilon_oracle(ds, agent, "final")
        assert e == epsilon
        assert (value, greedy) == pytest.approx([c[-200:].sum() for c in curves], rel=1e-9)
        assert findings.epsilon_oracle(ds, agent, "early", early=0.5) == pytest.approx(
            (curves[0][:200].sum(), curves[1][:200].sum(), epsilon), rel=1e-9
        )
    window = ds.assign_attrs(window=50)  # results over a 50-step window
    value, greedy, _ = findings.epsilon_oracle(window, "EGBS", "final")
    curves = [oracle_rewards(make_domain("chain", slip=0.1), e, STEPS) for e in (0.01, 0)]
    assert (value, greedy) == pytest.approx([c[-50:].sum() for c in curves], rel=1e-9)


def _holm(ps, level=findings.LEVEL):
    """Holm's step-down rule, plainly: the indices of the finite `ps` it rejects."""
    finite = sorted((p, i) for i, p in enumerate(ps) if np.isfinite(p))
    rejected = set()
    for k, (p, i) in enumerate(finite):
        if p > level / (len(finite) - k):
            break
        rejected.add(i)
    return rejected


def test_holm_at_its_thresholds():
    """Holm rejects where `p ≤ level / (m − rank)`: the smallest of four at exactly 5% / 4
    and the next at .015 (≤ 5% / 3, though > 5% / 5) are kept, and so are .02 ≤ 5% / 2 and
    the largest at exactly 5%. A fifth p (of 1) makes m 5, and .0125 > 5% / 5 stops it at
    once; so does a level of 1%."""
    ps = [findings.LEVEL / 4, 0.015, 0.02, findings.LEVEL]
    verdicts = [
        findings.Verdict("x", str(i), "", findings.AGREES, "", 1.0, 1.0, 50, p)
        for i, p in enumerate(ps)
    ]
    assert [v.holm for v in findings.holm(verdicts)] == [findings.AGREES] * 4
    assert _holm(ps) == {0, 1, 2, 3}
    five = verdicts + [verdicts[0]._replace(p=1.0)]
    assert [v.holm for v in findings.holm(five)] == [findings.CANNOT_TELL] * 5
    assert [v.holm for v in findings.holm(verdicts, level=0.01)] == [findings.CANNOT_TELL] * 4
    assert _holm(ps + [1.0]) == _holm(ps, level=0.01) == set()


def test_measures():
    """total: the sum; early: the first quarter; final: the last window; early window: the
    window that ends at the first quarter (or where `early` says)."""
    reward = np.zeros((2, STEPS))
    reward[:, 10] = 1.0  # early
    reward[:, -1] = 2.0  # in the last window
    ds = results.make_dataset({"A": reward}, experiment="x", domain="x", seed=0, config={})
    np.testing.assert_allclose(findings.measure(ds, "A", "total"), 3.0)
    np.testing.assert_allclose(findings.measure(ds, "A", "early"), 1.0)
    np.testing.assert_allclose(findings.measure(ds, "A", "final"), 2.0)
    np.testing.assert_allclose(findings.measure(ds, "A", "early window"), 1.0)  # steps 0-99
    longer = np.zeros((2, 1000))
    longer[:, [10, 60, 249, 250]] = 1.0  # the window ending at step 249 holds steps 50-249
    ds = results.make_dataset({"A": longer}, experiment="x", domain="x", seed=0, config={})
    np.testing.assert_allclose(findings.measure(ds, "A", "early window"), 2.0)
    np.testing.assert_allclose(findings.measure(ds, "A", "early"), 3.0)
    np.testing.assert_allclose(findings.measure(ds, "A", "early", early=0.05), 1.0)  # 0-49
    np.testing.assert_allclose(findings.measure(ds, "A", "early window", early=0.3), 2.0)  # 100-299
    with pytest.raises(
        ValueError, match="measure: expected one of total, early, final, early window, got 'area'"
    ):
        findings.measure(ds, "A", "area")
    short = np.zeros((2, 8))
    short[:, :2] = [[1.0, 2.0], [3.0, 4.0]]
    ds = results.make_dataset({"A": short}, experiment="x", domain="x", seed=0, config={})
    for early in (0.1, 0.01):  # 0.8 steps rounds to 1, 0.08 to none: at least the first step
        np.testing.assert_allclose(findings.measure(ds, "A", "early", early=early), [1.0, 3.0])
        np.testing.assert_allclose(findings.measure(ds, "A", "early window", early=early), [1, 3])


def test_measures_sum_in_float64():
    """The results store float32; a measure sums them in float64, as `math.fsum` does up to
    float64 rounding (a float32 sum of 10^5 rewards of about 0.5 keeps 7 digits of 50,000)."""
    steps = 100_000
    reward = np.random.default_rng(7).uniform(0.0, 1.0, size=(2, steps)).astype(np.float32)
    ds = results.make_dataset({"A": reward}, experiment="x", domain="x", seed=0, config={})
    stored = ds["reward"].sel(agent="A").values
    for what, part in (("total", stored), ("early", stored[:, : steps // 4])):
        got = findings.measure(ds, "A", what)
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, [math.fsum(row.astype(float)) for row in part], rtol=1e-12)
    window = ds["windowed"].sel(agent="A").values
    assert findings.measure(ds, "A", "final").dtype == np.float64
    np.testing.assert_array_equal(findings.measure(ds, "A", "final"), window[:, -1])
