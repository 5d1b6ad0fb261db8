"""The registry of the paper's findings (`ppl_imitation.study.findings`) against
docs/protocol.md §4.7, written out here (`PROTOCOL`); `evaluate_all`; the table and the
`findings` command. The synthetic results are those of `tests/study/test_findings.py`.
"""

import csv

import numpy as np
import pytest

from ppl_imitation.learning.agents import AGENT_NAMES
from ppl_imitation.study import cli, findings, results
from ppl_imitation.study.experiments import EXPERIMENTS, PAPER_EXPERIMENTS
from tests.study.test_findings import RUNS, STEPS, _factors, _make, _synthetic

O = findings.EPSILON_ORACLE
_IMITATOR_PAIRS = [("BEBI", "EGBI"), ("BEBI", "EGNBI"), ("EGBI", "EGNBI")]
_POSTERIOR_SAMPLING = [
    ("PSBI beats PSRL", findings.BEATS, "total", [("PSBI", "PSRL")]),
    ("BE beats PSRL", findings.BEATS, "total", [("BE", "PSRL")]),
]
# docs/protocol.md §4.7, written out: each finding's name, test, measure and (a, b) pairs, in
# the registry's order; the findings beyond the paper (`paper=False`) are the last two.
PROTOCOL = {
    **{
        e: [
            ("imitators as good as the Oracle", findings.AT_LEAST, "final",
             [("BEBI", O), ("EGBI", O), ("EGNBI", O)]),
            ("imitators not separated", findings.REACHES, "total", _IMITATOR_PAIRS),
        ]
        for e in ("loop", "chain")
    },
    "flagworld": [
        ("BEBI converges fastest", findings.BEATS, "total", [("BEBI", "EGBI"), ("BEBI", "EGNBI")]),
        ("EGBI second", findings.BEATS, "total", [("EGBI", "EGNBI")]),
        ("EGNBI ahead early", findings.BEATS, "early",
         [("EGNBI", "BE"), ("EGNBI", "EGBS"), ("EGNBI", "EGPS")]),
        ("EGNBI misses the optimum", findings.MISSES, "final", [("EGNBI", O)]),
        ("BEBI reaches the optimum", findings.REACHES, "final", [("BEBI", O)]),
        ("BE beats EGBS and EGPS", findings.BEATS, "total", [("BE", "EGBS"), ("BE", "EGPS")]),
        ("BE below the Bayesian imitators", findings.BEATS, "total",
         [("BEBI", "BE"), ("EGBI", "BE")]),
        *_POSTERIOR_SAMPLING,
    ],
    "flagworld-moved-goal": [
        ("imitation helps", findings.BEATS, "total", [("BEBI", "BE"), ("EGBI", "EGBS")]),
    ],
    "tutoring": [
        ("BEBI and EGBI beat EGNBI", findings.BEATS, "total",
         [("BEBI", "EGNBI"), ("EGBI", "EGNBI")]),
        ("EGNBI sub-optimal", findings.MISSES, "final", [("EGNBI", O)]),
        ("BE sub-optimal", findings.MISSES, "final", [("BE", O)]),
        ("BEBI beats BE", findings.BEATS, "total", [("BEBI", "BE")]),
        ("imitators learn quickly", findings.AT_LEAST, "early window",
         [("BEBI", O), ("EGBI", O), ("EGNBI", O)]),
        *_POSTERIOR_SAMPLING,
    ],
    "nosouth": [
        ("imitators ahead early", findings.BEATS, "early",
         [(a, b) for a in ("BEBI", "EGBI", "EGNBI") for b in ("BE", "EGBS", "EGPS")]),
        ("BEBI ahead the most", findings.BEATS, "early", [("BEBI", "EGBI"), ("BEBI", "EGNBI")]),
    ],
}  # fmt: skip


def test_the_registry_is_the_protocols_findings():
    """Every finding's comparisons as docs/protocol.md §4.7 states them: margins of 10% for
    the optimality and separation claims, none for "beats", "early" a quarter."""
    assert (findings.LEVEL, findings.MARGIN, findings.EARLY) == (0.05, 0.1, 0.25)
    assert list(findings.FINDINGS) == list(PROTOCOL)
    for experiment, expected in PROTOCOL.items():
        registered = findings.FINDINGS[experiment]
        assert [f.name for f in registered] == [name for name, *_ in expected]
        for finding, (name, test, what, pairs) in zip(registered, expected, strict=True):
            margin = 0.0 if test == findings.BEATS else 0.1
            assert finding.experiment == experiment
            assert finding.paper == (name not in ("PSBI beats PSRL", "BE beats PSRL")), name
            assert finding.comparisons == tuple(
                findings.Comparison(a, b, what, test, margin, 0.25) for a, b in pairs
            ), name


def test_the_registrys_builders():
    """The helpers the registry is built with (at import, so called here for each to count)."""
    c = findings.Comparison
    assert findings._beats("A", ("B", "C"), "early") == (
        c("A", "B", "early", findings.BEATS, 0.0, 0.25),
        c("A", "C", "early", findings.BEATS, 0.0, 0.25),
    )
    assert findings._against_oracle(("A", "B"), "final", findings.MISSES) == (
        c("A", O, "final", findings.MISSES, 0.1, 0.25),
        c("B", O, "final", findings.MISSES, 0.1, 0.25),
    )
    assert findings._not_separated(("A", "B", "C"), "total") == (
        c("A", "B", "total", findings.REACHES, 0.1, 0.25),
        c("A", "C", "total", findings.REACHES, 0.1, 0.25),
        c("B", "C", "total", findings.REACHES, 0.1, 0.25),
    )


def test_every_paper_experiment_has_findings():
    """Every paper experiment has findings (which ones: `PROTOCOL`); every finding is one of
    a registered experiment, filed under it, about agents that experiment can run (registry
    agents and its variants), with a paper finding's agents among those it runs by default."""
    assert set(PAPER_EXPERIMENTS) <= set(findings.FINDINGS) <= set(EXPERIMENTS)
    for name, group in findings.FINDINGS.items():
        experiment = EXPERIMENTS[name]
        for finding in group:
            assert finding.experiment == name and finding.comparisons, finding.name
            assert finding.agents <= set(AGENT_NAMES) | set(experiment.variants), finding.name
            assert not finding.paper or finding.agents <= set(experiment.agents), finding.name
            assert {c.measure for c in finding.comparisons} <= set(findings.MEASURES)


def test_evaluate_all_judges_beyond_the_paper_only_with_its_agents():
    """Tutoring results of PSBI and PSRL alone: every paper finding (none can tell) and "PSBI
    beats PSRL", whose agents are all there, not "BE beats PSRL"."""
    rng = np.random.default_rng(8)
    rewards = {a: rng.normal(size=(RUNS, STEPS)) for a in ("PSBI", "PSRL")}
    verdicts = findings.evaluate_all(_make("tutoring", rewards))
    paper = [f.name for f in findings.FINDINGS["tutoring"] if f.paper]
    assert [v.finding for v in verdicts] == [*paper, "PSBI beats PSRL"]
    assert {v.verdict for v in verdicts[:-1]} == {findings.CANNOT_TELL}
    assert np.isfinite(verdicts[-1].mean)
    assert findings.evaluate_all(_make("flagworld-ablation-prior", rewards)) == []


def _verdict(verdict, mean, se, p, holm, **fields):
    fields = {"experiment": "flagworld", "finding": "f", "claim": "", "statistic": ""} | fields
    return findings.Verdict(
        verdict=verdict, mean=mean, se=se, runs=20, p=p, holm=holm, index=0, **fields
    )


def test_format_table():
    """Columns padded to their widest cell, two spaces apart, the statistic last unpadded,
    a rule as long as the longest line under the header."""
    verdicts = [
        _verdict(findings.AGREES, 1.0, 0.5, 0.01, findings.AGREES, experiment="loop",
                 finding="imitators not separated", statistic="S one"),
        _verdict(findings.DIFFERS, -1.0, 0.5, 0.04, findings.CANNOT_TELL,
                 finding="BE beats EGBS and EGPS", statistic="S two"),
    ]  # fmt: skip
    assert findings.format_table(verdicts).split("\n") == [
        "experiment  finding                  verdict  Holm         statistic",
        "-" * 68,
        "loop        imitators not separated  agrees   agrees       S one",
        "flagworld   BE beats EGBS and EGPS   differs  cannot tell  S two",
    ]


def test_findings_command(tmp_path, capsys):
    finding = findings.FINDINGS["tutoring"][0]
    path = tmp_path / "results.nc"
    ds = _synthetic(finding, *_factors(finding, findings.AGREES))
    ds.to_netcdf(path, engine="h5netcdf")
    out = tmp_path / "out" / "findings.csv"
    assert cli.main(["findings", str(path), "--csv", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "BEBI and EGBI beat EGNBI" in printed and "agrees" in printed
    with out.open() as file:
        rows = list(csv.DictReader(file))
    paper = [f.name for f in findings.FINDINGS["tutoring"] if f.paper]
    assert [r["finding"] for r in rows] == paper  # beyond the paper: only where they were run
    assert rows[0]["verdict"] == "agrees" and list(rows[0]) == list(findings.FINDINGS_COLUMNS)
    # The command's table is the API's, with Holm over it; BE's findings cannot tell.
    api = findings.holm(findings.evaluate_all(results.load(path)))
    assert [(r["verdict"], r["holm"]) for r in rows] == [(v.verdict, v.holm) for v in api]
    assert {r["verdict"] for r in rows if "BE " in r["claim"]} == {"cannot tell"}


def test_findings_command_errors(tmp_path, capsys):
    assert cli.main(["findings", str(tmp_path / "missing.nc")]) == 2
    assert "results: no file" in capsys.readouterr().err
    path = tmp_path / "results.nc"
    ablation = results.make_dataset(
        {"Oracle": np.ones((RUNS, STEPS))}, experiment="flagworld-ablation-prior",
        domain="flagworld", seed=0, config={},
    )  # fmt: skip
    ablation.to_netcdf(path, engine="h5netcdf")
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
    finding = findings.FINDINGS["tutoring"][0]
    ds = _synthetic(finding, *_factors(finding, findings.AGREES))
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
