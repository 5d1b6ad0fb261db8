"""The sensitivity table (docs/protocol.md §4.10): every finding of `findings` judged again
under each `experiments.Setting`, on the results of the defaults with the agents the setting
changes replaced by their run under it (`combine_setting`; paired runs, so the other agents
are the same bits), and under each `Judging` (a margin, or where "early" ends, made
otherwise) on the defaults' results themselves; Holm over every verdict of the table.
"""

import json
from typing import NamedTuple

import numpy as np
import xarray as xr

from ppl_imitation.study.findings import (
    FINDINGS,
    FINDINGS_COLUMNS,
    Finding,
    Verdict,
    evaluate,
    evaluate_all,
    holm,
    one_sided,
    quantities,
)

SENSITIVITY_COLUMNS = ("setting", "changed", *FINDINGS_COLUMNS, "shift", "shift_se")


def setting_of(ds: xr.Dataset) -> str:
    """The `experiments.Setting` a results dataset was run under ("" for the defaults)."""
    return json.loads(ds.attrs["config"]).get("setting", "")


def combine_setting(base: xr.Dataset, changed: xr.Dataset) -> xr.Dataset:
    """The results `base` of the defaults with the agents of `changed` (a run of the same
    experiment, seed, runs and steps under a setting, by the same commit and package
    versions, so that the agents it does not change would be the same bits) in their place,
    or added. ValueError naming what does not match."""
    if setting_of(base) or not setting_of(changed):
        raise ValueError(
            "results: expected the defaults' results and a setting's, got settings "
            f"{setting_of(base) or 'none'!r} and {setting_of(changed) or 'none'!r}"
        )
    for what in ("experiment", "domain", "seed", "window", "commit", "versions"):
        if base.attrs.get(what) != changed.attrs.get(what):
            raise ValueError(
                f"results: {what} differs between the defaults and setting "
                f"{setting_of(changed)!r} ({base.attrs.get(what)!r} vs {changed.attrs.get(what)!r})"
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


class Judging(NamedTuple):
    """A reconstructed choice of the verdicts made otherwise (a margin, or where "early"
    ends), judged on the defaults' results without a rerun: a column of the sensitivity
    table beside the settings."""

    name: str
    description: str
    margin: float | None = None  # every nonzero margin
    early: float | None = None  # where "early" and "early window" end

    def applies(self, finding: Finding) -> bool:
        """Whether it changes any comparison of `finding`."""
        return any(
            (self.margin is not None and c.margin > 0)
            or (self.early is not None and c.measure in ("early", "early window"))
            for c in finding.comparisons
        )

    def apply(self, finding: Finding) -> Finding:
        """`finding` judged with this choice."""
        return finding._replace(
            comparisons=tuple(
                c._replace(
                    margin=self.margin if self.margin is not None and c.margin > 0 else c.margin,
                    early=c.early if self.early is None else self.early,
                )
                for c in finding.comparisons
            )
        )


JUDGINGS: dict[str, Judging] = {
    j.name: j
    for j in (
        Judging("margin-0.05", "margins of 5% (default 10%)", margin=0.05),
        Judging("margin-0.2", "margins of 20%", margin=0.2),
        Judging(
            "early-0.1", '"early" is the first tenth of the horizon (default a quarter)', early=0.1
        ),
        Judging("early-0.5", '"early" is the first half of the horizon', early=0.5),
    )
}


class SensitivityRow(NamedTuple):
    """One finding's verdicts: under the defaults and under each setting or `Judging`, as a
    `Verdict`, or `ELSEWHERE` where the setting is not one of this experiment's, `UNCHANGED`
    where it changes none of the finding's agents or comparisons (the defaults' verdict
    holds), or `NOT_RUN` where it changes an agent that was not run under it. `shifts`: for
    each cell whose verdict differs from the defaults', the paired change (mean, SE over the
    runs) of its deciding quantity from the same quantity under the defaults."""

    experiment: str
    finding: str
    default: Verdict
    settings: dict[str, Verdict | str]
    shifts: dict[str, tuple[float, float]] = {}


def sensitivity(datasets: list[xr.Dataset]) -> tuple[list[str], list[SensitivityRow]]:
    """The settings (in the order of `experiments.SETTINGS`, then `JUDGINGS`) and one row per
    finding of the experiments whose defaults' results are in `datasets`, in the order of
    `experiments.EXPERIMENTS`, judged under each setting's results there (`combine_setting`)
    and under each judging; Holm over every verdict of the table (`holm`). Several results
    of one experiment and setting (agents run apart) are merged first (`results.merge`).
    ValueError for a setting's results without the defaults' results of their experiment."""
    from ppl_imitation.study import experiments, results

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
        runs = {
            s: combine_setting(base, changed[experiment, s])
            for s in names
            if (experiment, s) in changed
        }
        rerun = {s: {str(a) for a in changed[experiment, s]["agent"].values} for s in runs}
        for verdict in evaluate_all(base):
            finding = next(f for f in FINDINGS[experiment] if f.name == verdict.finding)
            cells, judged = {}, {}
            for s in names:
                setting = experiments.SETTINGS[s]
                touched = finding.agents & set(setting.changes)
                if experiment not in setting.experiments:
                    cells[s] = ELSEWHERE
                elif not touched:
                    cells[s] = UNCHANGED
                elif s not in runs or not touched <= rerun[s]:
                    cells[s] = NOT_RUN
                else:
                    judged[s] = (runs[s], finding)
            for name, judging in JUDGINGS.items():
                if judging.applies(finding):
                    judged[name] = (base, judging.apply(finding))
                else:
                    cells[name] = UNCHANGED
            shifts = {}
            for name, (ds, variant) in judged.items():
                cells[name] = cell = evaluate(ds, variant)
                if cell.verdict != verdict.verdict and cell.index >= 0:
                    x = quantities(ds, variant)[cell.index][0]
                    shifts[name] = one_sided(x - quantities(base, finding)[cell.index][0])[:2]
            cells = {name: cells[name] for name in [*names, *JUDGINGS]}
            rows.append(SensitivityRow(experiment, verdict.finding, verdict, cells, shifts))
    return [*names, *JUDGINGS], _holm_rows(rows)


def _holm_rows(rows: list[SensitivityRow]) -> list[SensitivityRow]:
    """`rows` with `holm` over every verdict the table judges (the defaults' and each
    setting's own, not the `UNCHANGED` repeats)."""
    cells = [(i, None) for i in range(len(rows))]
    cells += [
        (i, s) for i, r in enumerate(rows) for s, c in r.settings.items() if isinstance(c, Verdict)
    ]
    verdicts = [rows[i].default if s is None else rows[i].settings[s] for i, s in cells]
    corrected = dict(zip(cells, holm(verdicts), strict=True))
    return [
        r._replace(
            default=corrected[i, None],
            settings={s: corrected.get((i, s), c) for s, c in r.settings.items()},
        )
        for i, r in enumerate(rows)
    ]


def _cell(verdict: Verdict, shift: tuple[float, float] | None = None) -> str:
    if np.isnan(verdict.mean):
        return verdict.verdict
    text = f"{verdict.verdict} ({verdict.mean:+.2f} ± {verdict.se:.2f}"
    text += f"; Δ {shift[0]:+.2f} ± {shift[1]:.2f})" if shift else ")"
    return text if verdict.holm in ("", verdict.verdict) else f"{text}; Holm: {verdict.holm}"


def format_sensitivity(names: list[str], rows: list[SensitivityRow]) -> str:
    """A Markdown table: experiment, finding, the verdict under the defaults and under each
    setting, with the deciding paired difference ± SE and, where Holm's rule over the table
    turns it, the corrected verdict (or `ELSEWHERE`, `UNCHANGED`, `NOT_RUN`)."""
    table = [["experiment", "finding", "defaults", *names], ["---"] * (3 + len(names))]
    for row in rows:
        cells = [
            c if isinstance(c, str) else _cell(c, row.shifts.get(s))
            for s, c in row.settings.items()
        ]
        table.append([row.experiment, row.finding, _cell(row.default), *cells])
    return "\n".join("| " + " | ".join(cells) + " |" for cells in table)


def sensitivity_records(names: list[str], rows: list[SensitivityRow]) -> list[dict]:
    """The table as flat records (`SENSITIVITY_COLUMNS`), one per finding and setting judged
    ("defaults" for the defaults; a setting that changes none of the finding's agents is
    recorded with the defaults' verdict and `changed` False; one not run is left out), with
    the row's `shifts` as `shift` and `shift_se` (NaN where none)."""
    none = {"shift": np.nan, "shift_se": np.nan}
    records = []
    for row in rows:
        records.append({"setting": "defaults", "changed": False} | row.default._asdict() | none)
        for setting, cell in row.settings.items():
            if cell in (NOT_RUN, ELSEWHERE):
                continue
            verdict, changed = (row.default, False) if cell == UNCHANGED else (cell, True)
            shift = dict(zip(none, row.shifts.get(setting, none.values()), strict=True))
            records.append({"setting": setting, "changed": changed} | verdict._asdict() | shift)
    return records
