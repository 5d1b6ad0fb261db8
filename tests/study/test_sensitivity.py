"""The sensitivity table (`ppl_imitation.study.sensitivity`): `sensitivity.sensitivity` judges each
finding on the defaults' results with the agents a setting (`experiments.Setting`) changes
replaced by their run under it, so that a setting that reverses a comparison turns its verdict
(and one that changes none of a finding's agents leaves it as it was); the judgings (a margin,
or where "early" ends, made otherwise) change only what they name; the table's cells, records
and command.

The synthetic results and Holm's rule written out plainly are those of
`tests/study/test_findings.py`.
"""

import csv

import numpy as np
import pytest

from ppl_imitation.study import cli, findings, results, sensitivity
from tests.study.test_findings import NOISE, RUNS, STEPS, _curve, _holm, _make
from tests.study.test_findings_protocol import _verdict


def _dataset(rates, *, setting="", seed=0, runs=RUNS):
    """Rewards `rate + N(0, 1)` per step for each agent of `rates` (a stream each), as
    results of FlagWorld under `setting`."""
    rng = np.random.default_rng(seed)
    rewards = {a: r + rng.normal(size=(runs, STEPS)) for a, r in rates.items()}
    return results.make_dataset(
        rewards, experiment="flagworld", domain="flagworld", seed=0, config={"setting": setting}
    )


BASE = {"Oracle": 5.0, "BE": 3.0, "EGBS": 1.0, "EGPS": 1.0, "BEBI": 4.0, "EGBI": 3.0, "EGNBI": 2.0}


def test_sensitivity_replaces_the_settings_agents():
    base = _dataset(BASE | {"PSRL": 2.0, "PSBI": 2.5})
    # Under the prior, BE falls below EGBS and EGPS; the imitators were not run under it.
    changed = _dataset({"BE": 0.5, "EGBS": 1.0, "EGPS": 1.0}, setting="prior-0.1", seed=1)
    redraw = _dataset({"PSRL": 3.5, "PSBI": 3.0}, setting="redraw-50", seed=2)
    combined = sensitivity.combine_setting(base, changed)
    assert [str(a) for a in combined["agent"].values] == [str(a) for a in base["agent"].values]
    for agent, source in (("BE", changed), ("BEBI", base)):
        np.testing.assert_array_equal(
            combined["reward"].sel(agent=agent), source["reward"].sel(agent=agent)
        )
    names, rows = sensitivity.sensitivity([redraw, changed, base])
    assert names == ["prior-0.1", "redraw-50", *sensitivity.JUDGINGS]  # in the registry order
    by_name = {r.finding: r for r in rows}
    paper = [f.name for f in findings.FINDINGS["flagworld"] if f.paper]
    assert [r.finding for r in rows] == paper + ["PSBI beats PSRL", "BE beats PSRL"]
    be = by_name["BE beats EGBS and EGPS"]
    assert be.default.verdict == findings.AGREES
    assert be.settings["prior-0.1"].verdict == findings.DIFFERS
    assert be.settings["redraw-50"] == sensitivity.UNCHANGED
    # The prior changes BEBI, EGBI and EGNBI, which were not run under it: no verdict.
    assert by_name["BEBI converges fastest"].settings["prior-0.1"] == sensitivity.NOT_RUN
    # Nor PSRL: BE under the prior against PSRL under the defaults would compare two settings.
    ps = by_name["BE beats PSRL"]
    assert ps.settings["prior-0.1"] == sensitivity.NOT_RUN
    assert ps.default.verdict == findings.AGREES
    assert ps.settings["redraw-50"].verdict == findings.DIFFERS
    assert by_name["PSBI beats PSRL"].settings["redraw-50"].verdict == findings.DIFFERS
    table = sensitivity.format_sensitivity(names, rows)
    assert "| flagworld | BE beats EGBS and EGPS | agrees (" in table
    assert "| differs (" in table and "| unchanged |" in table and "| not run |" in table
    records = sensitivity.sensitivity_records(names, rows)
    assert len(records) == len(rows) + sum(
        c not in (sensitivity.NOT_RUN, sensitivity.ELSEWHERE)
        for r in rows
        for c in r.settings.values()
    )
    # A setting of other experiments only: not applicable to this one.
    loop = results.make_dataset(
        {"Oracle": np.ones((4, 40)), "BEBI": np.ones((4, 40))},
        experiment="loop", domain="loop", seed=0, config={},
    )  # fmt: skip
    names, rows = sensitivity.sensitivity([loop, base, redraw])
    assert {r.settings["redraw-50"] for r in rows if r.experiment == "loop"} == {
        sensitivity.ELSEWHERE
    }


def test_sensitivity_merges_agents_run_apart_shifts_where_verdicts_move_holm_over_all():
    """Results of one experiment and setting in parts (agents run apart) are merged first, so
    the table is the one of the whole results; a cell has a shift exactly where its verdict
    differs from the defaults'; Holm runs over the defaults' verdicts and every cell judged
    (plain Holm here), not over the strings of cells not judged."""
    base = _dataset(BASE | {"PSRL": 2.0, "PSBI": 2.5})
    changed = _dataset({"BE": 0.5, "EGBS": 1.0, "EGPS": 1.0}, setting="prior-0.1", seed=1)
    whole = sensitivity.sensitivity([base, changed])
    agents = [str(a) for a in base["agent"].values]
    parts = [base.sel(agent=agents[:3]), base.sel(agent=agents[3:])]
    assert sensitivity.sensitivity([*parts, changed]) == whole
    names, rows = whole
    judged = [(r, c) for r in rows for c in r.settings.values() if isinstance(c, findings.Verdict)]
    for row in rows:
        verdict = row.default.verdict
        moved = {
            s
            for s, c in row.settings.items()
            if isinstance(c, findings.Verdict) and c.verdict != verdict
        }
        assert set(row.shifts) == moved, row.finding
    assert any(c.verdict == r.default.verdict and c.index >= 0 for r, c in judged)
    assert any(c.verdict != r.default.verdict for r, c in judged)
    verdicts = [r.default for r in rows] + [c for _, c in judged]
    kept = _holm([v.p for v in verdicts])
    assert [v.holm for v in verdicts] == [
        v.verdict if i in kept else findings.CANNOT_TELL for i, v in enumerate(verdicts)
    ]
    assert {v.holm for v in verdicts} > {findings.CANNOT_TELL}  # some kept, some not


def test_sensitivity_errors():
    base = _dataset(BASE)
    with pytest.raises(ValueError, match="needs that experiment's results under the defaults"):
        sensitivity.sensitivity([_dataset({"BE": 1.0}, setting="prior-0.1")])
    with pytest.raises(ValueError, match="holds other runs"):
        sensitivity.combine_setting(base, _dataset({"BE": 1.0}, setting="prior-0.1", runs=RUNS - 1))
    changed = _dataset({"BE": 1.0}, setting="prior-0.1")
    for defaults, setting, names in (
        (base, base, "'none' and 'none'"),
        (changed, changed, "'prior-0.1' and 'prior-0.1'"),
    ):
        with pytest.raises(ValueError) as error:
            sensitivity.combine_setting(defaults, setting)
        assert str(error.value) == (
            f"results: expected the defaults' results and a setting's, got settings {names}"
        )
    for what, value in (
        ("experiment", "tutoring"), ("domain", "tutoring"), ("seed", 1), ("window", 100),
        ("commit", "0" * 40), ("versions", '{"jax": "0.1"}'),
    ):  # fmt: skip
        other = changed.assign_attrs({what: value})  # not the same bits for the others
        with pytest.raises(ValueError, match=f"results: {what} differs between the defaults"):
            sensitivity.combine_setting(base, other)
    # A file without the attribute (commit is not required to load) is refused the same way.
    missing = changed.copy()
    missing.attrs = {k: v for k, v in changed.attrs.items() if k != "commit"}
    with pytest.raises(ValueError) as error:
        sensitivity.combine_setting(base, missing)
    assert str(error.value).startswith("results: commit differs between the defaults")
    assert str(error.value).endswith(" vs None)")
    shorter = _dataset({"BE": 1.0}, setting="prior-0.1").isel(step=slice(0, STEPS // 2))
    with pytest.raises(ValueError) as error:
        sensitivity.combine_setting(base, shorter)
    assert str(error.value) == "results: setting 'prior-0.1' holds another number of steps"
    with pytest.raises(ValueError, match="setting: unknown name"):
        sensitivity.sensitivity([base, _dataset({"BE": 1.0}, setting="prior-7")])


def test_sensitivity_command(tmp_path, capsys):
    paths = []
    for i, ds in enumerate(
        [_dataset(BASE), _dataset({"EGBS": 9.0, "EGPS": 1.0}, setting="epsilon-0.1")]
    ):
        paths.append(tmp_path / f"{i}.nc")
        ds.to_netcdf(paths[-1], engine="h5netcdf")
    out = tmp_path / "sensitivity.csv"
    assert cli.main(["sensitivity", *map(str, paths), "--csv", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| experiment | finding | defaults | epsilon-0.1 |" in printed
    with out.open() as file:
        rows = list(csv.DictReader(file))
    assert list(rows[0]) == list(sensitivity.SENSITIVITY_COLUMNS)
    be = [r for r in rows if r["finding"] == "BE beats EGBS and EGPS"]
    assert [(r["setting"], r["verdict"], r["changed"]) for r in be] == [
        ("defaults", "agrees", "False"),
        ("epsilon-0.1", "differs", "True"),
        *((name, "agrees", "False") for name in sensitivity.JUDGINGS),  # no margin, no "early"
    ]
    # The verdict moved: the paired change of the deciding BE − EGBS total, here EGBS's own.
    base, changed = (results.load(path) for path in paths)
    d = (base["reward"].sel(agent="EGBS") - changed["reward"].sel(agent="EGBS")).sum("step")
    assert float(be[1]["shift"]) == pytest.approx(float(d.mean()), rel=1e-4)
    assert float(be[1]["shift_se"]) == pytest.approx(float(d.std(ddof=1)) / RUNS**0.5, rel=1e-4)
    assert be[0]["shift"] == "nan" and "; Δ " in printed
    assert cli.main(["sensitivity", str(tmp_path / "none.nc"), "--csv", str(out)]) == 2


def test_sensitivity_table_rows_have_the_headers_cells():
    """A Markdown table whatever the settings (none: the defaults and the judgings only)."""
    base = _dataset(BASE | {"PSRL": 2.0, "PSBI": 2.5})
    redraw = _dataset({"PSRL": 3.5, "PSBI": 3.0}, setting="redraw-50", seed=2)
    judgings = len(sensitivity.JUDGINGS)
    for datasets, columns in (([base], 3 + judgings), ([base, redraw], 4 + judgings)):
        lines = sensitivity.format_sensitivity(*sensitivity.sensitivity(datasets)).splitlines()
        cells = [line.split("|") for line in lines]
        assert all(c[0] == c[-1] == "" for c in cells)  # starts and ends with `|`
        assert {len(c) - 2 for c in cells} == {columns}
        assert {c.strip() for c in cells[1][1:-1]} == {"---"}


def test_setting_of():
    ds = _make("flagworld", {"BE": np.zeros((2, STEPS))})
    assert sensitivity.setting_of(ds) == ""  # the defaults
    assert sensitivity.setting_of(ds.assign_attrs(config='{"setting": "prior-0.1"}')) == "prior-0.1"


def test_sensitivity_cells_and_records():
    """A cell: the verdict with its deciding mean ± SE, the paired shift where the verdict
    moved, Holm's verdict where it differs (not where Holm was not run, ""); a verdict
    without a statistic alone; the strings of cells not judged as they are. The records: one
    per setting judged, the defaults' verdict for an unchanged one, none for one not run."""
    default = _verdict(findings.AGREES, 1.5, 0.25, 0.001, findings.AGREES)
    moved = _verdict(findings.DIFFERS, -2.0, 0.5, 0.01, findings.CANNOT_TELL)
    none = findings.Verdict("flagworld", "f", "", findings.CANNOT_TELL, "no SE", np.nan, np.nan, 1)
    same = _verdict(findings.AGREES, 0.75, 0.1, 0.02, "")
    settings = {"s1": moved, "s2": sensitivity.UNCHANGED, "s3": none, "s4": same,
                "s5": sensitivity.NOT_RUN, "s6": sensitivity.ELSEWHERE}  # fmt: skip
    row = sensitivity.SensitivityRow("flagworld", "f", default, settings, {"s1": (-3.5, 0.4)})
    names = list(settings)
    assert sensitivity.format_sensitivity(names, [row]).split("\n") == [
        "| experiment | finding | defaults | s1 | s2 | s3 | s4 | s5 | s6 |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        "| flagworld | f | agrees (+1.50 ± 0.25) | differs (-2.00 ± 0.50; Δ -3.50 ± 0.40); "
        "Holm: cannot tell | unchanged | cannot tell | agrees (+0.75 ± 0.10) | not run | n/a |",
    ]
    records = sensitivity.sensitivity_records(names, [row])
    assert [(r["setting"], r["changed"], r["verdict"], r["holm"]) for r in records] == [
        ("defaults", False, findings.AGREES, findings.AGREES),
        ("s1", True, findings.DIFFERS, findings.CANNOT_TELL),
        ("s2", False, findings.AGREES, findings.AGREES),
        ("s3", True, findings.CANNOT_TELL, ""),
        ("s4", True, findings.AGREES, ""),
    ]
    assert (records[1]["shift"], records[1]["shift_se"]) == (-3.5, 0.4)
    assert all(np.isnan([r["shift"], r["shift_se"]]).all() for r in records[:1] + records[2:])
    assert all(set(sensitivity.SENSITIVITY_COLUMNS) <= set(r) for r in records)


def test_judgings_change_only_margins_and_early():
    """A judging (a margin or where "early" ends, made otherwise on the same results) changes
    only what it names; EGNBI at 93% of its ε-Oracle is within a 10% margin of it (differs
    from "misses") and beyond a 5% one (agrees)."""
    misses = next(f for f in findings.FINDINGS["flagworld"] if f.name == "EGNBI misses the optimum")
    early = next(f for f in findings.FINDINGS["flagworld"] if f.name == "EGNBI ahead early")
    tight, half = sensitivity.JUDGINGS["margin-0.05"], sensitivity.JUDGINGS["early-0.5"]
    assert tight.applies(misses) and not tight.applies(early)
    assert half.applies(early) and not half.applies(misses)
    quickly = next(f for f in findings.FINDINGS["tutoring"] if f.name == "imitators learn quickly")
    assert half.applies(quickly) and tight.applies(quickly)  # "early window", a margin
    assert {c.early for c in half.apply(quickly).comparisons} == {0.5}
    beats = next(f for f in findings.FINDINGS["tutoring"] if f.name == "BEBI beats BE")
    assert not any(j.applies(beats) for j in sensitivity.JUDGINGS.values())
    assert {c.margin for c in tight.apply(misses).comparisons} == {0.05}
    assert {c.early for c in half.apply(early).comparisons} == {0.5}
    assert tight.apply(early) == early
    rng = np.random.default_rng(4)
    egnbi = 0.93 * _curve("flagworld", "EGNBI") + NOISE * rng.normal(size=(RUNS, STEPS))
    ds = _make("flagworld", {"EGNBI": egnbi})
    assert misses.verdict(ds).verdict == findings.DIFFERS
    assert tight.apply(misses).verdict(ds).verdict == findings.AGREES
