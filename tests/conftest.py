"""Shared test configuration: CPU only, and a compile cache shared by the test workers; the
fixtures that test files of several modules use.

The persistent compile cache (`.jax_cache/`, ignored by git) lets the two pytest-xdist
workers, and the subprocesses some tests start, reuse each other's compiled programs; it does
not change any result.
"""

import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")


@pytest.fixture
def no_compute(monkeypatch):
    """`harness.run_many` as rewards 0 (nothing compiled or run); returns the `shard` of each
    call."""
    from ppl_imitation.learning import harness

    seen = []

    def fake_run_many(key, agent, learner, mentor, *, num_runs, num_steps, runs, shard, **_):
        seen.append(shard)
        return np.zeros((len(runs), num_steps), np.float32)

    monkeypatch.setattr(harness, "run_many", fake_run_many)
    return seen


def popen_interruptible(command, **kwargs) -> subprocess.Popen:
    """`subprocess.Popen(command, **kwargs)` with SIGINT at its default in the child, as a
    command started from a terminal has it. An ignored SIGINT is inherited (Python then
    installs no KeyboardInterrupt handler, as in a background job), and a test process can
    have it ignored (pytest-xdist workers, or code a test ran in this process)."""
    previous = signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        return subprocess.Popen(command, **kwargs)
    finally:
        signal.signal(signal.SIGINT, previous)
