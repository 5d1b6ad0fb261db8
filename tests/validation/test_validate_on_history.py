"""The oracle on real histories (`validation/validate_on_history.py`) end to end, `--quick`.

BEBI runs on FlagWorld (120 steps): the paper's agent (NUTS at steps 60 and 120), BEBI with ⊥
watching the diagonal mentor, and BEBI watching two mentors (step 120). NUTS on 6 states of
each history must match the closed form within the threshold of each run: the Bonferroni
bound of a 5% family-wise test over the run's entries under the tail measured on NUTS
replicates of each case's last check, at least the normal's and 4 MCSE
(`validation_metrics.threshold`), with the diagnostic limits of `tests/inference/test_model.py`
(R-hat < 1.01, bulk ESS > 400 of 2,000 draws, no divergences). The report's history checks
(counts, replay) raise inside the script, so a zero exit status means they passed.

A slow test (`make test-slow`): about 4 minutes in a fresh process on this project's 2-core
machine (three BEBI programs, then NUTS for the tail and the checks), the longest of
`make test` before it moved."""

import math

import pytest

from ppl_imitation.inference.validation_metrics import Tail, threshold
from tests.reports import run_quick_report

MAX_MCSE = 4.0


@pytest.mark.slow
def test_quick_report_on_a_bebi_history(tmp_path):
    report = run_quick_report("validation.validate_on_history", tmp_path / "on_history", seed=0)
    assert set(report["figures"]) == {"oracle_errors.png", "agent_weights.png", "nuts_tail.png"}
    tail = report["nuts_tail"]
    assert tail["replicates"] == 2 and tail["num_errors"] > 1000
    assert 0.85 < tail["sd"] < 1.15 and abs(tail["mean"]) < 0.1
    fit = Tail(**tail["fit"])

    histories = report["histories"]
    assert list(histories) == [
        "flagworld BEBI",
        "flagworld-diagonal BEBI-none",
        "flagworld-two-mentors BEBI",
    ]
    history = histories["flagworld BEBI"]
    assert history["steps"] == [60, 120] and history["num_mentors"] == 1
    assert history["observer_transitions"][0] < history["observer_transitions"][1] <= 120
    assert histories["flagworld-diagonal BEBI-none"]["none_of_the_above"]
    assert histories["flagworld-two-mentors BEBI"]["num_mentors"] == 2

    assert [(r["case"], r["step"]) for r in report["oracle"]] == [
        ("flagworld BEBI", 60),
        ("flagworld BEBI", 120),
        ("flagworld-diagonal BEBI-none", 120),
        ("flagworld-two-mentors BEBI", 120),
    ]
    quantities = {
        "flagworld BEBI": {"mean", "var", "freq"},
        # ⊥ (docs/model.md §1.3): the mentor's ⊥ rows are compared too.
        "flagworld-diagonal BEBI-none": {"mean", "var", "freq", "mean_none", "var_none"},
        # Two mentors (docs/model.md §1.4): each mentor's marginal and the joint assignment.
        "flagworld-two-mentors BEBI": {"mean", "var", "freq", "joint_freq"},
    }
    for record in report["oracle"]:
        assert set(record["errors"]) == quantities[record["case"]]
        assert all(math.isfinite(v) and v >= 0 for v in record["errors"].values())
        assert all(record["num_entries"][q] > 0 for q in record["errors"])
        for q, signed in record["signed_errors"].items():  # signed, the largest |error| kept
            assert signed["min"] <= signed["mean"] <= signed["max"]
            assert signed["max_abs"] == max(-signed["min"], signed["max"]) == record["errors"][q]
        # NUTS on the agent's history matches the closed form (fixed keys; the threshold
        # is the Bonferroni bound over the run's entries under the measured tail).
        assert record["threshold"] == threshold(sum(record["num_entries"].values()), fit)
        assert record["threshold"] >= MAX_MCSE
        assert record["max_error"] < record["threshold"], record["errors"]
        assert record["within_threshold"]
        # The diagnostic limits of tests/inference/test_model.py (2 chains x 1,000 draws there and
        # here).
        diagnostics = record["diagnostics"]
        assert (
            report["config"]["nuts"]["num_chains"] * report["config"]["nuts"]["num_samples"] == 2000
        )
        assert diagnostics["max_rhat"] < 1.01 and diagnostics["min_ess_bulk"] > 400
        assert diagnostics["num_divergences"] == 0
        assert record["diagnostics_within_limits"]
        # The states checked have mentor data NUTS can mix on, or observer data only.
        assert 2 <= len(record["states"]) <= report["config"]["max_states"]
        assert set(record["state_categories"]) <= {"overlapping", "decided", "observer_only"}
        assert "overlapping" in record["state_categories"]
        weights = record["agent_weights"]
        # The agent's exact path is the closed form; its sampled weights are a real estimate
        # (two mentors: the agent's joint posterior is exact).
        assert weights["exact_path_max_abs"] < 1e-5
        if record["case"] == "flagworld-two-mentors BEBI":
            assert weights["max_tv"] < 1e-5
        else:
            assert 0 < weights["mean_tv"] <= weights["max_tv"] <= 1
    assert report["all_within_threshold"]
