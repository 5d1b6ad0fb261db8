"""The paper's findings per experiment, as data and as tests of a results dataset.

Each `Finding` names one claim the paper makes about an experiment (`docs/protocol.md`) and
the paired comparisons it rests on. A comparison is a per-run difference `a - b` of one
measure of the rewards (`results` dataset, `reward [agent, run, step]`; every agent has
the same run keys, so runs pair up), summarised as mean ± standard error over the runs:

* `"total"`: the total reward of a run over the horizon (the area under its curve);
* `"early"`: the total reward over the first quarter of the horizon;
* `"final"`: the reward over the last window (`windowed` at the last step).

Verdict of one comparison over `n` paired runs, `t = mean / SE`, `q` the 97.5% quantile of
Student's t with `n - 1` degrees of freedom (2.01 for 50 runs, 3.18 for 4):

* a claim `a > b` agrees when `t > q`, differs when `t < -q`, and cannot tell otherwise (a
  two-sided 5% test of the paired difference);
* a claim "`a` about as well as `b`" (`margin`, a non-inferiority test) agrees when the
  95% interval `mean ± q SE` lies above `-margin x` the mean of `b`'s measure, differs when
  it lies below, and cannot tell when it straddles it.

A finding with several comparisons agrees when all of them agree, differs when any
differs, and cannot tell otherwise; its statistic is that of the comparison that decides
(the first that differs, else the weakest). A finding whose agents are not all in the
results cannot tell.
"""

import csv
import os
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.stats
import xarray as xr

AGREES, DIFFERS, CANNOT_TELL = "agrees", "differs", "cannot tell"
MEASURES = ("total", "early", "final")
ORACLE_MARGIN = 0.1  # "about as well as the Oracle": within 10% of its final reward


class Comparison(NamedTuple):
    """The claim `a > b` on `measure` (or, with `margin`, `a` at least `(1 - margin)` of `b`)."""

    a: str
    b: str
    measure: str
    margin: float | None = None


class Finding(NamedTuple):
    """One claim of the paper about one experiment, and the comparisons it rests on."""

    experiment: str
    name: str
    claim: str
    comparisons: tuple[Comparison, ...]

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
    mean: float  # the deciding comparison's paired mean difference (NaN without one)
    se: float  # its standard error
    runs: int


def measure(ds: xr.Dataset, agent: str, what: str) -> np.ndarray:
    """One measure of `agent`'s runs: `[runs]` (see the module docstring)."""
    reward = np.asarray(ds["reward"].sel(agent=agent), np.float64)  # [runs, steps]
    if what == "total":
        return reward.sum(-1)
    if what == "early":
        return reward[:, : max(1, reward.shape[1] // 4)].sum(-1)
    if what == "final":
        return np.asarray(ds["windowed"].sel(agent=agent), np.float64)[:, -1]
    raise ValueError(f"measure: expected one of {', '.join(MEASURES)}, got {what!r}")


def compare(ds: xr.Dataset, comparison: Comparison) -> tuple[str, float, float, float, str]:
    """Verdict, paired mean, SE, strength (for ordering: larger is surer) and statistic text
    of one comparison on `ds`."""
    a, b = (measure(ds, x, comparison.measure) for x in (comparison.a, comparison.b))
    d = a - b
    n = d.size
    mean = float(d.mean())
    se = float(d.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    q = float(scipy.stats.t.ppf(0.975, n - 1)) if n > 1 else float("nan")  # two-sided 5%
    text = f"{comparison.a} − {comparison.b} {comparison.measure}: {mean:+.2f} ± {se:.2f} (SE, "
    text += f"{n} paired runs"
    if comparison.margin is None:
        low, high = mean - q * se, mean + q * se  # NaN when n = 1: cannot tell
        verdict = AGREES if low > 0 else DIFFERS if high < 0 else CANNOT_TELL
        strength = mean / se if se > 0 else np.sign(mean) * np.inf if mean else 0.0
    else:
        bound = -comparison.margin * float(b.mean())
        low, high = mean - q * se, mean + q * se
        verdict = AGREES if low > bound else DIFFERS if high < bound else CANNOT_TELL
        strength = (mean - bound) / se if se > 0 else np.inf if mean > bound else -np.inf
        text += f"; bound {bound:+.2f}"
    return verdict, mean, se, float(strength), text + ")"


def evaluate(ds: xr.Dataset, finding: Finding) -> Verdict:
    """The verdict of `finding` on the results dataset `ds` (see the module docstring)."""
    present = {str(a) for a in ds["agent"].values}
    runs = int(ds.sizes["run"])
    missing = sorted({x for c in finding.comparisons for x in (c.a, c.b)} - present)
    if missing:
        text = f"not in the results: {', '.join(missing)}"
        return Verdict(*finding[:3], CANNOT_TELL, text, np.nan, np.nan, runs)
    results = [compare(ds, c) for c in finding.comparisons]
    verdicts = [r[0] for r in results]
    if DIFFERS in verdicts:
        verdict, deciding = DIFFERS, results[verdicts.index(DIFFERS)]
    else:
        verdict = AGREES if all(v == AGREES for v in verdicts) else CANNOT_TELL
        deciding = min(results, key=lambda r: r[3])
    _, mean, se, _, text = deciding
    return Verdict(*finding[:3], verdict, text, mean, se, runs)


def evaluate_all(ds: xr.Dataset) -> list[Verdict]:
    """The verdicts of every finding of `ds`'s experiment (none for other experiments)."""
    return [evaluate(ds, f) for f in FINDINGS.get(ds.attrs["experiment"], ())]


def format_table(verdicts: list[Verdict]) -> str:
    """A plain-text table: experiment, finding, verdict, statistic."""
    header = ("experiment", "finding", "verdict", "statistic")
    rows = [header] + [(v.experiment, v.finding, v.verdict, v.statistic) for v in verdicts]
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = ["  ".join(r[i].ljust(widths[i]) for i in range(3)) + "  " + r[3] for r in rows]
    lines.insert(1, "-" * max(len(line) for line in lines))
    return "\n".join(lines)


CSV_COLUMNS = ("experiment", "finding", "claim", "verdict", "statistic", "mean", "se", "runs")


def write_csv(verdicts: list[Verdict], path: Path) -> None:
    """Write the verdicts as CSV (`CSV_COLUMNS`), atomically: a temporary file, renamed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w", newline="") as file:
            writer = csv.writer(file)
            writer.writerow(CSV_COLUMNS)
            for v in verdicts:
                writer.writerow([getattr(v, c) for c in CSV_COLUMNS])
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def _beats(a, others, what):
    return tuple(Comparison(a, b, what) for b in others)


def _as_good_as_oracle(agents):
    return tuple(Comparison(a, "Oracle", "final", ORACLE_MARGIN) for a in agents)


IMITATORS = ("BEBI", "EGBI", "EGNBI")
UNASSISTED = ("BE", "EGBS", "EGPS")

_FINDINGS = [
    *(
        Finding(
            name,
            "imitators as good as the Oracle",
            "The imitators perform about as well as the Oracle (final reward within 10%).",
            _as_good_as_oracle(IMITATORS),
        )
        for name in ("loop", "chain")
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
        "EGNBI misses the optimum: its final reward is below the Oracle's.",
        (Comparison("Oracle", "EGNBI", "final"),),
    ),
    Finding(
        "flagworld",
        "BE beats EGBS and EGPS",
        "BE beats EGBS and EGPS (total reward).",
        _beats("BE", ("EGBS", "EGPS"), "total"),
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
        "EGNBI settles on a sub-optimal policy: its final reward is below the Oracle's.",
        (Comparison("Oracle", "EGNBI", "final"),),
    ),
    Finding(
        "tutoring",
        "BE sub-optimal",
        "BE is sub-optimal too: its final reward is below the Oracle's.",
        (Comparison("Oracle", "BE", "final"),),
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

FINDINGS: dict[str, tuple[Finding, ...]] = {}
for _finding in _FINDINGS:
    FINDINGS[_finding.experiment] = FINDINGS.get(_finding.experiment, ()) + (_finding,)
