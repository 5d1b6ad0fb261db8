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
(the first that differs, else the weakest). A paper finding whose agents are not all in the
results cannot tell; a finding beyond the paper is only judged on results that hold its
agents.

The sensitivity table (docs/protocol.md §4.10, `sensitivity`) judges every finding again under
each `experiments.Setting`: on the results of the defaults with the agents the setting
changes replaced by their run under it (`under_setting`; paired runs, so the other agents
are the same bits).
"""

import csv
import json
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
    paper: bool = True  # a claim of the paper (else a question beyond it, judged when run)

    @property
    def agents(self) -> set[str]:
        """The agents its comparisons name."""
        return {x for c in self.comparisons for x in (c.a, c.b)}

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
    missing = sorted(finding.agents - present)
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
    """The verdicts of every paper finding of `ds`'s experiment (none for other
    experiments), and of its findings beyond the paper whose agents `ds` holds."""
    present = {str(a) for a in ds["agent"].values}
    return [
        evaluate(ds, f)
        for f in FINDINGS.get(ds.attrs["experiment"], ())
        if f.paper or f.agents <= present
    ]


def setting_of(ds: xr.Dataset) -> str:
    """The `experiments.Setting` a results dataset was run under ("" for the defaults)."""
    return json.loads(ds.attrs["config"]).get("setting", "")


def under_setting(base: xr.Dataset, changed: xr.Dataset) -> xr.Dataset:
    """The results `base` of the defaults with the agents of `changed` (a run of the same
    experiment, seed, runs and steps under a setting) in their place, or added. ValueError
    naming what does not match."""
    if setting_of(base) or not setting_of(changed):
        raise ValueError(
            "results: expected the defaults' results and a setting's, got settings "
            f"{setting_of(base) or 'none'!r} and {setting_of(changed) or 'none'!r}"
        )
    for what in ("experiment", "domain", "seed", "window"):
        if base.attrs[what] != changed.attrs[what]:
            raise ValueError(
                f"results: {what} differs between the defaults and setting "
                f"{setting_of(changed)!r} ({base.attrs[what]!r} vs {changed.attrs[what]!r})"
            )
    if not np.array_equal(base["run"].values, changed["run"].values):
        raise ValueError(f"results: setting {setting_of(changed)!r} holds other runs")
    if base.sizes["step"] != changed.sizes["step"]:
        raise ValueError(f"results: setting {setting_of(changed)!r} holds another number of steps")
    new = [str(a) for a in changed["agent"].values]
    kept = [str(a) for a in base["agent"].values if str(a) not in new]
    variables = ["reward", "windowed"]
    joined = xr.concat([base[variables].sel(agent=kept), changed[variables]], dim="agent")
    order = [str(a) for a in base["agent"].values if str(a) in kept or str(a) in new]
    order += [a for a in new if a not in order]
    return joined.sel(agent=order).assign_attrs(changed.attrs)


NOT_RUN, UNCHANGED, ELSEWHERE = "not run", "unchanged", "n/a"


class SensitivityRow(NamedTuple):
    """One finding's verdicts: under the defaults and under each setting, as a `Verdict`, or
    `ELSEWHERE` where the setting is not one of this experiment's, `UNCHANGED` where it
    changes none of the finding's agents (the defaults' verdict holds), or `NOT_RUN` where
    it changes one that was not run under it."""

    experiment: str
    finding: str
    default: Verdict
    settings: dict[str, Verdict | str]


def sensitivity(datasets: list[xr.Dataset]) -> tuple[list[str], list[SensitivityRow]]:
    """The settings (in the order of `experiments.SETTINGS`) and one row per finding of the
    experiments whose defaults' results are in `datasets`, in the order of
    `experiments.EXPERIMENTS`, judged under each setting's results there (`under_setting`).
    Several results of one experiment and setting (agents run apart) are merged first
    (`results.merge`). ValueError for a setting's results without
    the defaults' results of their experiment."""
    from ppl_imitation import experiments, results

    groups: dict[tuple[str, str], list[xr.Dataset]] = {}
    for ds in datasets:
        if setting_of(ds):
            experiments.get_setting(setting_of(ds))
        groups.setdefault((ds.attrs["experiment"], setting_of(ds)), []).append(ds)
    joined = {k: results.merge(v) if len(v) > 1 else v[0] for k, v in groups.items()}
    bases = {e: ds for (e, s), ds in joined.items() if not s}
    changed = {k: ds for k, ds in joined.items() if k[1]}
    for experiment, setting in changed:
        if experiment not in bases:
            raise ValueError(
                f"results: setting {setting!r} of {experiment!r} needs that experiment's "
                "results under the defaults too"
            )
    names = [s for s in experiments.SETTINGS if any(key[1] == s for key in changed)]
    order = [e for e in experiments.EXPERIMENTS if e in bases]
    order += [e for e in bases if e not in order]
    rows = []
    for experiment in order:
        base = bases[experiment]
        judged = {}
        for s in names:
            if (experiment, s) in changed:
                run = changed[experiment, s]
                ds = under_setting(base, run)
                rerun = {str(a) for a in run["agent"].values}
                judged[s] = (rerun, {v.finding: v for v in evaluate_all(ds)})
        for verdict in evaluate_all(base):
            finding = next(f for f in FINDINGS[experiment] if f.name == verdict.finding)
            cells = {}
            for s in names:
                setting = experiments.SETTINGS[s]
                touched = finding.agents & set(setting.changes)
                if experiment not in setting.experiments:
                    cells[s] = ELSEWHERE
                elif not touched:
                    cells[s] = UNCHANGED
                elif s not in judged or not touched <= judged[s][0]:
                    cells[s] = NOT_RUN
                else:
                    cells[s] = judged[s][1][verdict.finding]
            rows.append(SensitivityRow(experiment, verdict.finding, verdict, cells))
    return names, rows


def _cell(verdict: Verdict) -> str:
    if np.isnan(verdict.mean):
        return verdict.verdict
    return f"{verdict.verdict} ({verdict.mean:+.2f} ± {verdict.se:.2f})"


def format_sensitivity(names: list[str], rows: list[SensitivityRow]) -> str:
    """A Markdown table: experiment, finding, the verdict under the defaults and under each
    setting, with the deciding paired difference ± SE (or `ELSEWHERE`, `UNCHANGED`,
    `NOT_RUN`)."""
    table = [["experiment", "finding", "defaults", *names], ["---"] * (3 + len(names))]
    for row in rows:
        cells = [c if isinstance(c, str) else _cell(c) for c in row.settings.values()]
        table.append([row.experiment, row.finding, _cell(row.default), *cells])
    return "\n".join("| " + " | ".join(cells) + " |" for cells in table)


def sensitivity_records(names: list[str], rows: list[SensitivityRow]) -> list[dict]:
    """The table as flat records (`SENSITIVITY_COLUMNS`), one per finding and setting judged
    ("defaults" for the defaults; a setting that changes none of the finding's agents is
    recorded with the defaults' verdict and `changed` False; one not run is left out)."""
    records = []
    for row in rows:
        records.append({"setting": "defaults", "changed": False} | row.default._asdict())
        for setting, cell in row.settings.items():
            if cell in (NOT_RUN, ELSEWHERE):
                continue
            verdict, changed = (row.default, False) if cell == UNCHANGED else (cell, True)
            records.append({"setting": setting, "changed": changed} | verdict._asdict())
    return records


def format_table(verdicts: list[Verdict]) -> str:
    """A plain-text table: experiment, finding, verdict, statistic."""
    header = ("experiment", "finding", "verdict", "statistic")
    rows = [header] + [(v.experiment, v.finding, v.verdict, v.statistic) for v in verdicts]
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = ["  ".join(r[i].ljust(widths[i]) for i in range(3)) + "  " + r[3] for r in rows]
    lines.insert(1, "-" * max(len(line) for line in lines))
    return "\n".join(lines)


CSV_COLUMNS = ("experiment", "finding", "claim", "verdict", "statistic", "mean", "se", "runs")
SENSITIVITY_COLUMNS = ("setting", "changed", *CSV_COLUMNS)


def write_csv(records: list[dict], path: Path, columns: tuple[str, ...] = CSV_COLUMNS) -> None:
    """Write `records` (verdicts as `Verdict._asdict()`, or `sensitivity_records`) as CSV
    with `columns` to `path`, whose folder exists, atomically (`outputs.write_files`)."""
    from ppl_imitation import outputs

    def write(temporary: Path) -> None:
        with temporary.open("w", newline="") as file:
            writer = csv.writer(file)
            writer.writerow(columns)
            writer.writerows([record[c] for c in columns] for record in records)

    path = Path(path)
    outputs.write_files(path.parent, {path.name: write})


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

# Beyond the paper: the questions of posterior sampling (README, "Posterior sampling"), judged
# where PSRL and PSBI are run (and under the redraw periods of the sensitivity table).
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
