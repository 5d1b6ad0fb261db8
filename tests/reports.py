"""Running a validation report end to end, `--quick`, for its test (used by tests only)."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run_quick_report(module, out, seed):
    """Runs `python -m module --quick` into `out` and returns its `report.json`, after checking
    that it exited 0, printed its progress and wrote every figure it lists as a real PNG."""
    run = subprocess.run(
        # -W error: the report must run without warnings, as the tests do.
        [sys.executable, "-W", "error", "-m", module, "--quick"]
        + ["--out", str(out), "--seed", str(seed)],
        cwd=ROOT,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-4000:]
    assert "report in" in run.stdout  # progress is printed
    report = json.loads((Path(out) / "report.json").read_text())  # strict JSON: no NaN
    for name in report["figures"]:
        data = (Path(out) / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000, name
    assert report["config"]["quick"] is True and report["config"]["seed"] == seed
    return report
