"""The posterior validation report (`validation/validate_posterior.py`) end to end, `--quick`."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_quick_report_is_written_and_well_formed(tmp_path):
    out = tmp_path / "validation"
    run = subprocess.run(
        # -W error: the report must run without warnings, as the tests do.
        [sys.executable, "-W", "error", "-m", "validation.validate_posterior", "--quick"]
        + ["--out", str(out), "--seed", "1"],
        cwd=ROOT,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-4000:]
    assert "report in" in run.stdout  # progress is printed

    report = json.loads((out / "report.json").read_text())  # strict JSON: no NaN
    for name in report["figures"]:
        data = (out / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000, name
    assert set(report["figures"]) == {
        "oracle_errors.png",
        "sbc_ecdf_pit.png",
        "sampled_weights.png",
    }

    assert report["config"]["quick"] is True and report["config"]["seed"] == 1
    assert len(report["oracle"]) >= 1
    for record in report["oracle"]:
        assert {"mean", "var", "freq"} <= set(record["errors"])
        assert all(math.isfinite(v) and v >= 0 for v in record["errors"].values())
        assert record["max_error"] == max(record["errors"].values())
        diagnostics = record["diagnostics"]
        assert diagnostics["max_rhat"] >= 1 - 1e-3 and diagnostics["min_ess_bulk"] > 0
        assert diagnostics["num_divergences"] >= 0
    assert report["max_error_mcse"] == max(r["max_error"] for r in report["oracle"])

    for label in ("closed form", "NUTS"):
        sbc = report["sbc"][label]
        assert sbc["num_datasets"] >= 20
        assert set(sbc["quantities"]) == {"D[0, 0]", "D[1, 2]", "D[2, 3]", "π_m"}
        for summary in sbc["quantities"].values():
            assert isinstance(summary["inside_band"], bool)
            assert 0 <= summary["max_ecdf_difference"] <= 1

    weights = report["sampled_weights"]
    shape = (len(weights["mentor_steps"]), len(weights["sample_sizes"]))
    for name in ("tv_error", "log_likelihood_bias"):
        assert (len(weights[name]), len(weights[name][0])) == shape
    tv = weights["tv_error"]
    assert all(0 <= v <= 1 for row in tv for v in row)
    # Eq. 5 converges: the error at the largest K is below the error at K = 1.
    assert all(row[-1] < row[0] for row in tv)
