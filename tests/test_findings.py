"""The paper's findings as tests of a results dataset (`ppl_imitation.findings`).

On synthetic datasets (`results.make_dataset`) built so that every comparison of a finding
holds, is reversed, or has no difference at all, each finding gives `agrees`, `differs` and
`cannot tell` (no finding can only say "agrees"); the verdict rule on hand-made paired
differences; the `findings` command.
"""

import csv

import numpy as np
import pytest

from ppl_imitation import cli, findings, results

RUNS, STEPS = 20, 400
ALL_FINDINGS = [f for group in findings.FINDINGS.values() for f in group]


def _dataset(experiment, rates, seed=0):
    """Rewards `rate + N(0, 1)` per step, for each agent of `rates` (one stream each)."""
    rng = np.random.default_rng(seed)
    rewards = {a: r + rng.normal(size=(RUNS, STEPS)) for a, r in rates.items()}
    return results.make_dataset(
        rewards, experiment=experiment, domain=experiment, seed=0, config={}
    )


def _agents(finding):
    return sorted({x for c in finding.comparisons for x in (c.a, c.b)})


def _rates(finding, agree):
    """Reward rates per step under which every comparison holds (`agree`) or is reversed.

    `a > b`: `a` gets one more than the largest rate below it (the chains of wins); `a` about
    as well as `b` (margin): `a` gets `b`'s rate when agreeing, half of it otherwise."""
    rates = dict.fromkeys(_agents(finding), 1.0)
    for _ in range(len(rates)):  # longest chains: at most one pass per agent
        for c in finding.comparisons:
            if c.margin is None:
                rates[c.a] = max(rates[c.a], rates[c.b] + 1.0)
    if not agree:
        top = max(rates.values())
        rates = {a: top + 1.0 - r for a, r in rates.items()}
    for c in finding.comparisons:
        if c.margin is not None:
            rates[c.b] = 10.0
            rates[c.a] = 10.0 if agree else 5.0
    return rates


@pytest.mark.parametrize("finding", ALL_FINDINGS, ids=lambda f: f"{f.experiment}: {f.name}")
@pytest.mark.parametrize("agree", [True, False])
def test_each_finding_agrees_and_differs(finding, agree):
    ds = _dataset(finding.experiment, _rates(finding, agree))
    verdict = finding.verdict(ds)
    assert verdict.verdict == (findings.AGREES if agree else findings.DIFFERS), verdict
    assert verdict.runs == RUNS and np.isfinite(verdict.mean) and verdict.se > 0


@pytest.mark.parametrize("finding", ALL_FINDINGS, ids=lambda f: f"{f.experiment}: {f.name}")
def test_each_finding_cannot_tell_without_a_difference(finding):
    """Every agent with the same rewards: paired differences are 0, no claimed sign holds.
    Claims of equality with the Oracle (margin) agree then; made to straddle their margin
    (a mean at the bound), they cannot tell."""
    rng = np.random.default_rng(1)
    same = rng.normal(size=(RUNS, STEPS)) + 1.0
    rewards = {a: same for a in _agents(finding)}
    ds = results.make_dataset(
        rewards, experiment=finding.experiment, domain=finding.experiment, seed=0, config={}
    )
    margin = all(c.margin is not None for c in finding.comparisons)
    expected = findings.AGREES if margin else findings.CANNOT_TELL
    assert finding.verdict(ds).verdict == expected
    if margin:  # Oracle 10 per step; the others 9 ± 0.5 by run: a mean exactly at the bound
        offsets = np.where(np.arange(RUNS) % 2, 0.5, -0.5)[:, None]
        rewards = {a: np.full((RUNS, STEPS), 10.0 * (1 - c.margin)) + offsets
                   for c in finding.comparisons for a in (c.a,)}  # fmt: skip
        rewards["Oracle"] = np.full((RUNS, STEPS), 10.0)
        straddling = results.make_dataset(
            rewards, experiment=finding.experiment, domain=finding.experiment, seed=0, config={}
        )
        assert finding.verdict(straddling).verdict == findings.CANNOT_TELL


def test_missing_agents_cannot_tell():
    finding = findings.FINDINGS["flagworld"][0]
    ds = _dataset("flagworld", {"Oracle": 1.0, "BEBI": 2.0})
    verdict = finding.verdict(ds)
    assert verdict.verdict == findings.CANNOT_TELL and "EGBI" in verdict.statistic


def _paired(experiment, differences):
    """Two agents `A`, `B` whose total rewards differ by `differences [runs]` (`A - B`)."""
    d = np.asarray(differences, float)
    base = np.zeros((d.size, STEPS))
    a = base.copy()
    a[:, 0] = d  # only the total matters here
    return results.make_dataset(
        {"A": a, "B": base}, experiment=experiment, domain=experiment, seed=0, config={}
    )


@pytest.mark.parametrize(
    "differences, expected",
    [
        ([1.0, 2.0, 3.0, 4.0], findings.AGREES),  # mean 2.5, SE 0.645: t 3.87 > 3.18
        ([-1.0, -2.0, -3.0, -4.0], findings.DIFFERS),
        ([1.0, -1.0, 3.0, 1.0], findings.CANNOT_TELL),  # mean 1, SE 0.816: t 1.22
        ([2.0, 0.0, 4.0, 2.0], findings.CANNOT_TELL),  # t 2.45: > 1.96, < t(3) 3.18
        ([1.5, 1.5, 1.5, 1.5], findings.AGREES),  # SE 0
    ],
)
def test_verdict_rule_on_paired_differences(differences, expected):
    finding = findings.Finding(
        "x", "A beats B", "A beats B.", (findings.Comparison("A", "B", "total"),)
    )
    verdict = finding.verdict(_paired("x", differences))
    assert verdict.verdict == expected
    d = np.asarray(differences)
    assert verdict.mean == pytest.approx(d.mean(), abs=1e-5)
    assert verdict.se == pytest.approx(d.std(ddof=1) / 2, abs=1e-5)
    assert "A − B total" in verdict.statistic


def test_measures():
    """total: the sum; early: the first quarter; final: the last window."""
    reward = np.zeros((2, STEPS))
    reward[:, 10] = 1.0  # early
    reward[:, -1] = 2.0  # in the last window
    ds = results.make_dataset({"A": reward}, experiment="x", domain="x", seed=0, config={})
    np.testing.assert_allclose(findings.measure(ds, "A", "total"), 3.0)
    np.testing.assert_allclose(findings.measure(ds, "A", "early"), 1.0)
    np.testing.assert_allclose(findings.measure(ds, "A", "final"), 2.0)
    with pytest.raises(ValueError, match="measure"):
        findings.measure(ds, "A", "area")


def test_every_paper_experiment_has_findings():
    assert set(findings.FINDINGS) == {
        "loop",
        "chain",
        "flagworld",
        "flagworld-moved-goal",
        "tutoring",
        "nosouth",
    }


def test_findings_command(tmp_path, capsys):
    finding = findings.FINDINGS["tutoring"][0]
    path = tmp_path / "results.nc"
    _dataset("tutoring", _rates(finding, True)).to_netcdf(path, engine="h5netcdf")
    out = tmp_path / "out" / "findings.csv"
    assert cli.main(["findings", str(path), "--csv", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "BEBI and EGBI beat EGNBI" in printed and "agrees" in printed
    with out.open() as file:
        rows = list(csv.DictReader(file))
    paper = [f.name for f in findings.FINDINGS["tutoring"] if f.paper]
    assert [r["finding"] for r in rows] == paper  # beyond the paper: only where they were run
    assert rows[0]["verdict"] == "agrees" and list(rows[0]) == list(findings.CSV_COLUMNS)
    # The other findings' agents (the Oracle) are missing: they cannot tell.
    assert {r["verdict"] for r in rows[1:]} == {"cannot tell"}


def test_findings_command_errors(tmp_path, capsys):
    assert cli.main(["findings", str(tmp_path / "missing.nc")]) == 2
    assert "results: no file" in capsys.readouterr().err
    path = tmp_path / "results.nc"
    _dataset("flagworld-ablation-prior", {"Oracle": 1.0}).to_netcdf(path, engine="h5netcdf")
    out = tmp_path / "findings.csv"
    assert cli.main(["findings", str(path), "--csv", str(out)]) == 2
    assert "no paper findings" in capsys.readouterr().err and not out.exists()
    text = tmp_path / "notes.nc"
    text.write_text("not netCDF")
    assert cli.main(["findings", str(text), "--csv", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a readable netCDF file" in err[0] and not out.exists()


@pytest.mark.parametrize("command", ["findings", "sensitivity"])
def test_a_csv_only_with_csv_path_checked_first(command, tmp_path, monkeypatch, capsys):
    """Without `--csv` nothing is written (not even under the current folder); with it the
    CSV has the mode `open` gives (as other outputs); a path that cannot be written is one
    line naming it, exit 2, before any table is printed."""
    path = tmp_path / "results.nc"
    ds = _dataset("tutoring", _rates(findings.FINDINGS["tutoring"][0], True))
    ds.to_netcdf(path, engine="h5netcdf")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert cli.main([command, str(path)]) == 0
    assert "BEBI and EGBI beat EGNBI" in capsys.readouterr().out
    assert list(work.iterdir()) == []
    out = tmp_path / "new" / "table.csv"
    assert cli.main([command, str(path), "--csv", str(out)]) == 0
    assert f"csv: {out}" in capsys.readouterr().out
    (tmp_path / "new" / "plain.txt").write_text("")  # what `open` gives, as other outputs
    assert out.stat().st_mode == (tmp_path / "new" / "plain.txt").stat().st_mode
    (tmp_path / "a-file").write_text("")
    for bad in ("/proc/x.csv", str(tmp_path / "a-file" / "x.csv"), str(tmp_path)):
        assert cli.main([command, str(path), "--csv", bad]) == 2
        captured = capsys.readouterr()
        err = captured.err.strip().splitlines()
        assert captured.out == "" and len(err) == 1, captured
        assert err[0].startswith(f"ppl-imitation: error: csv: {bad!r}")
