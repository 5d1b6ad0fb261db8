"""The posterior validation report (`validation/validate_posterior.py`) end to end, `--quick`."""

from scipy.stats import norm

from ppl_imitation.inference.validation_metrics import Tail, threshold
from tests.reports import run_quick_report


def test_quick_report_is_written_and_well_formed(tmp_path):
    report = run_quick_report("validation.validate_posterior", tmp_path / "validation", seed=1)
    assert set(report["figures"]) == {
        "oracle_errors.png",
        "sbc_closed_form.png",
        "sbc_nuts.png",
        "sampled_weights.png",
        "yardstick.png",
        "nuts_tail.png",
    }

    # The yardstick under NUTS, measured on independent replicates of the report's NUTS runs:
    # errors of unit spread (a replicate of a right sampler), and every threshold from that
    # tail: at least the normal's Bonferroni bound and 4 MCSE.
    tail = report["nuts_tail"]
    assert tail["replicates"] == 3 and tail["num_errors"] > 1000
    assert 0.85 < tail["sd"] < 1.15 and abs(tail["mean"]) < 0.1
    assert {t["cut"] for t in tail["tails"]} == {2.0, 3.0, 4.0, 5.0}
    fit = Tail(**tail["fit"])
    for record in report["oracle"]:
        n = sum(record["num_entries"].values())
        assert record["threshold"] == threshold(n, fit)
        assert record["threshold"] >= max(4.0, norm.isf(0.05 / (2 * n)))

    assert len(report["oracle"]) >= 1
    for record in report["oracle"]:
        assert {"mean", "var", "freq"} <= set(record["errors"])
        assert record["max_error"] == max(record["errors"].values())
        for q, signed in record["signed_errors"].items():  # signed errors, |max| reported
            assert signed["max_abs"] == max(-signed["min"], signed["max"]) == record["errors"][q]
        # The report's claims: NUTS within the threshold of the run (the Bonferroni bound
        # under the measured tail), diagnostics within the limits of tests/inference/test_model.py.
        assert record["max_error"] < record["threshold"], record["errors"]
        diagnostics = record["diagnostics"]
        assert diagnostics["max_rhat"] < 1.01 and diagnostics["min_ess_bulk"] > 400
        assert diagnostics["num_divergences"] == 0
        assert record["within_threshold"] and record["diagnostics_within_limits"]
    assert report["all_within_threshold"] and report["all_diagnostics_within_limits"]

    # SBC: ArviZ's uniformity test (pot_c) passes at the report's family-wise level.
    for label in ("closed form", "NUTS"):
        sbc = report["sbc"][label]
        assert sbc["num_datasets"] >= 10
        assert set(sbc["quantities"]) == {"D[0, 0]", "D[1, 2]", "D[2, 3]", "π_m"}
        for name, summary in sbc["quantities"].items():
            assert summary["p_value"] >= 0.05 / 8 and summary["calibrated"], (label, name)

    # The yardstick on exact independent draws: normal tails with the exact sd and skewness
    # (the report's); the sample sd of the squares gives the variance a heavy left tail
    # (more than twice the normal's P(z < -3); the quick report's draws are too few for its
    # tail test to reject the normal at its tolerance every time, so that test is made on
    # 20,000 replicates in tests/inference/test_validation_metrics.py).
    yardstick = report["yardstick"]["errors"]
    assert yardstick["mean, exact+skew"]["normal_tails"]
    assert yardstick["var, exact+skew"]["normal_tails"]
    tails = {t["cut"]: t for t in yardstick["var, sample"]["tails"]}
    assert tails[3.0]["below"] > 2 * tails[3.0]["normal"]

    weights = report["sampled_weights"]
    shape = (len(weights["mentor_steps"]), len(weights["sample_sizes"]))
    for name in ("tv_error", "log_likelihood_bias"):
        assert (len(weights[name]), len(weights[name][0])) == shape
    tv = weights["tv_error"]
    assert all(0 <= v <= 1 for row in tv for v in row)
    # Eq. 5 converges: the error at the largest K is below the error at K = 1.
    assert all(row[-1] < row[0] for row in tv)
