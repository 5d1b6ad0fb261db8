"""The NUTS replicate study (`validation/replicate_study.py`) end to end, `--quick` (slow: about
3 minutes of NUTS). Its claims at the small sizes, with tolerances from the replicates' own
standard errors: the transform's log-Jacobian is `slogdet` of its Jacobian to float64 rounding;
one row without data gives unbiased estimates (within 4 SE of the replicate mean) whose spread
matches the reported MCSE (10 replicates: the ratio of two sds, within 0.5 to 1.6); and the
joint run's errors have unit spread."""

import pytest

from tests.reports import run_quick_report

pytestmark = pytest.mark.slow


def test_quick_replicate_study(tmp_path):
    report = run_quick_report("validation.replicate_study", tmp_path / "study", seed=0)
    assert set(report["figures"]) == {"rows.png", "joint_tail.png"}
    assert report["jacobian"]["max_error"] < 1e-10
    assert report["jacobian"]["full_support_max_error"] < 1e-10
    for label in ("project", "control"):
        for T in ("3", "9", "25"):
            for q, row in report["rows"][label][T].items():
                assert abs(row["bias_se"]) < 4, (label, T, q)
                assert 0.5 < row["spread_over_mcse"] < 1.6, (label, T, q)
    joint = report["joint"]
    assert 0.85 < joint["sd"] < 1.15 and joint["num_errors"] > 1000
